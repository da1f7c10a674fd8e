# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 03 · Demonstrations: shortest paths to the best viewpoints
#
# room → viewpoints → renders → descriptions and detections → scores → **demonstrations** → policy → episodes → metrics → table
#
# The paper trains its navigation model by imitating an expert who knows the map. For a room
# discretised into viewpoints $\mathcal S_D$, the best viewpoint is
#
# $$(x^*, z^*, \phi^*) = \arg\max_{(x, z, \phi) \in \mathcal S_D} \mathrm{score}(x, z, \phi), \qquad s_{max} = \mathrm{score}(x^*, z^*, \phi^*).$$
#
# In the paper a target is sampled among the viewpoints whose score lies in
# $[\gamma\, s_{max}, s_{max}]$ with $\gamma = 0.95$ (several near-best targets prevent
# over-fitting to one view), a start is sampled at random, and the demonstration is the shortest
# path between them (`demos.target=random`, the paper preset's draw). The kit also offers a second
# draw, `demos.target=nearest`: a random start, then the band viewpoint nearest to it; the quick
# preset uses it because it wins on the train rooms' selection starts (notebook 04's study). Either
# way the path is a shortest one, computed for all pairs of grid points at once by Floyd–Warshall. An action moves first (one of 8 directions
# relative to the heading, or not at all) and then turns by $k \cdot 45^\circ$: one step can both move
# and turn, so reaching a viewpoint costs the position distance $d$ (plus one step when $d = 0$ and the
# heading is wrong), and every demonstration ends with STOP (no move, no turn).

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from esd_lib.agent.actions import NUM_ACTIONS
from esd_lib.agent.demonstrations import check_demonstrations, load_demonstrations
from esd_lib.agent.navigation import nav_graph, rollout
from esd_lib.app.instructions import describe_action
from esd_lib.app.plots import best_per_position, clipped_scale, plot_room_map, use_style, wrap
from esd_lib.config import load_config
from esd_lib.pipeline import load_worlds, run_folder

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
train_worlds = load_worlds(config, "train")
print(f"{len(train_worlds)} train rooms, {sum(w.num_viewpoints for w in train_worlds)} viewpoints, "
      f"{NUM_ACTIONS} actions")

# %% [markdown]
# ## The all-pairs table
#
# `NavGraph.from_room(room).distances` is the (P, P) matrix of fewest moves between reachable
# positions from `scipy.sparse.csgraph.floyd_warshall`, on the 8-neighbour move graph (a diagonal
# step only when both orthogonal neighbours are free, so the agent never cuts a furniture corner).

# %%
world = train_worlds[0]
graph = nav_graph(world.room)
fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 4.4))
im = a0.imshow(graph.distances, cmap="magma")
plt.colorbar(im, ax=a0, label="fewest moves between the two positions")
a0.set(xlabel="to position", ylabel="from position")
a0.set_title(wrap(f"Floyd-Warshall distances, {world.room_id} "
                  f"({graph.num_positions} positions)", 44))
p0 = int(np.argmin(np.linalg.norm(world.room.reachable_positions()
                                  - world.room.reachable_positions().mean(0), axis=1)))
plot_room_map(world.room, ax=a1, values=graph.distances[p0], cmap="magma_r", label_objects=False,
              colorbar_label=f"steps from position {p0}")
fig.tight_layout()
assert np.isfinite(graph.distances).all(), "the reachable area is connected"

# %% [markdown]
# ## Fewest moves, written out
#
# Every move costs one step, so the distances are what a breadth-first search finds: positions
# one move away from the source, then those one move further, and so on. `neighbours[p, d]` is the
# position one step from `p` in direction `d` (-1 where that move is blocked). The search must give
# the Floyd-Warshall row of the map above.

# %%
def bfs_steps(neighbours, source):
    """Fewest moves (P,) from position ``source`` to every position (inf where unreachable)."""
    steps = np.full(len(neighbours), np.inf)
    steps[source], frontier = 0, [source]
    while frontier:
        reached = []
        for p in frontier:
            for q in neighbours[p]:
                if q >= 0 and steps[q] == np.inf:
                    steps[q] = steps[p] + 1
                    reached.append(q)
        frontier = reached
    return steps


mine = bfs_steps(graph.neighbours, p0)
assert np.array_equal(mine, graph.distances[p0]), "breadth-first search and Floyd-Warshall disagree"
# Hand check: a neighbour is one move away, and a shortest path is that many moves long.
q = int(graph.neighbours[p0][graph.neighbours[p0] >= 0][0])
far = int(np.argmax(mine))
assert mine[q] == 1 and len(graph.path(p0, far)) - 1 == mine[far]
print(f"from position {p0}: {int((mine == 1).sum())} positions one move away, "
      f"the farthest {int(mine[far])} moves")

# %% [markdown]
# ## Target candidates within $0.95\, s_{max}$, written out
#
# The band is one comparison; the library's `targets` must give the same viewpoints. Orange rings:
# positions with at least one heading in the band; the star is the best viewpoint.

# %%
def target_band(score, gamma):
    return np.flatnonzero(score >= gamma * score.max())


gamma = config.demos.gamma
shown = train_worlds[::max(1, len(train_worlds) // 4)][:4]
# most positions have a heading near s_max: a colour scale clipped to the data shows the differences
lo, hi = clipped_scale([best_per_position(w.score) / w.s_max for w in shown])
fig, axes = plt.subplots(-(-len(shown) // 2), 2, figsize=(8.5, 4.3 * -(-len(shown) // 2)),
                         squeeze=False)
for ax in axes.flat[len(shown):]:
    ax.axis("off")
for ax, w in zip(axes.flat, shown):
    band = target_band(w.score, gamma)
    assert np.array_equal(band, w.targets(gamma))
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score) / w.s_max, vmin=lo, vmax=hi,
                  extend="min", targets=w.viewpoint(band)[:, :2], best=w.viewpoint(w.best),
                  label_objects=False, colorbar_label="best heading's score / s_max",
                  legend=ax is axes[0, 0])
    ax.set_title(wrap(f"{w.room_id}: {len(band)} of {w.num_viewpoints} viewpoints in the band", 40))
fig.tight_layout()
sizes = [len(w.targets(gamma)) for w in train_worlds]
print(f"band size per train room: min {min(sizes)}, median {int(np.median(sizes))}, "
      f"max {max(sizes)} viewpoints")

# %% [markdown]
# ## Two experts on one map
#
# Shortest paths tie: many position paths have the same length, and a move can be taken at any
# heading. The kit's default expert (`face-motion`) turns toward its next move as it walks, so
# every view it records shows where it goes next, and turns to the target's heading on its last
# move; the other expert (`keep-heading`) keeps its start heading and walks sideways or
# backwards until the last move. Red arrows follow the motion, the short dark ticks the heading.

# %%
w = train_worlds[0]
graph = nav_graph(w.room)
rng = np.random.default_rng(3)
far = [int(v) for v in rng.permutation(w.num_viewpoints)
       if graph.viewpoint_distance(int(v), w.best) >= 5][:1]
start = far[0] if far else 0
lo, hi = clipped_scale(best_per_position(w.score) / w.s_max)
fig, axes = plt.subplots(1, 2, figsize=(10, 5.4))
for ax, expert in zip(axes, ("face-motion", "keep-heading")):
    actions = graph.shortest_actions(start, w.best, expert)
    path = rollout(w.room, start, actions)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score) / w.s_max, vmin=lo, vmax=hi,
                  extend="min", trajectory=w.viewpoint(path), target=w.viewpoint(w.best),
                  label_objects=False, colorbar_label="best heading's score / s_max",
                  legend=expert == "face-motion")
    ax.set_title(f"{expert}: {len(actions) - 1} move{'s' * (len(actions) != 2)} + STOP")
    print(f"{expert:12s}:", "; ".join(describe_action(a) for a in actions))
fig.tight_layout()

# %% [markdown]
# ## Sampled demonstrations
#
# Demonstrations are seeded per room and cached, so every run of the series trains on the same
# ones (here with this run's draw, `demos.target` above). A start is any viewpoint but the held-out selection positions (notebook 04 selects
# checkpoints there). Each demonstration is checked step by step: every action is available, and
# it stops at a target (the ringed cross).

# %%
demos = load_demonstrations(train_worlds, config.demos)
check_demonstrations(demos, train_worlds, config.demos.gamma)
turning = np.mean([any(a % 8 for a in demos.trajectory(i)[1][:-2]) for i in range(len(demos))])
print(f"{len(demos)} demonstrations ({config.demos.expert} expert), {demos.lengths.sum()} steps, "
      f"mean length {demos.lengths.mean():.2f} (max {demos.lengths.max()}), "
      f"{len(demos) // len(train_worlds)} per room; {turning:.0%} turn before their last move")
w = train_worlds[0]
lo, hi = clipped_scale(best_per_position(w.score) / w.s_max)
fig, axes = plt.subplots(2, 2, figsize=(8.5, 8.8))  # three maps and the length histogram
axes = axes.ravel()
in_room = np.nonzero(demos.world_index == 0)[0]
by_length = in_room[np.argsort(demos.lengths[in_room], kind="stable")]
# the longest, a median one, the shortest
for ax, i in zip(axes, by_length[[-1, len(by_length) // 2, 0]]):
    views, acts = demos.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score) / w.s_max, vmin=lo, vmax=hi,
                  extend="min", trajectory=w.viewpoint(views), target=w.viewpoint(demos.target[i]),
                  label_objects=False, colorbar_label="best heading's score / s_max",
                  legend=ax is axes[0])
    ax.set_title(f"demonstration {i}: {len(acts) - 1} move{'s' * (len(acts) != 2)} + STOP")
    print(f"demonstration {i}:", "; ".join(describe_action(a) for a in acts))
axes[3].hist(demos.lengths, bins=np.arange(demos.lengths.max() + 2) - 0.5)
axes[3].set(xlabel="steps (STOP included)", ylabel="demonstrations",
            title="all demonstrations' lengths")
fig.tight_layout();

# %% [markdown]
# ## The draw, written out
#
# For each demonstration of a room (its own generator, seeded by the run's seed and the room id):
# with `demos.target=nearest` a start $v_0$ uniformly among the room's training starts, then a target
# uniformly among the band viewpoints $\{v : s(v) \ge \gamma\, s_{max}\}$ nearest to it; with
# `demos.target=random` (the paper's) a target uniformly in the band, then a start uniformly among the
# training starts within reach ($d(v_0, v^*) + 1 \le$ `max_len`, the $+1$ being the STOP). The
# expert's shortest actions follow, and the viewpoint before each action is read from the transition
# table. Both draws must give `room_demonstrations`' demonstrations exactly (a few of the first room).

# %%
import zlib

from esd_lib.agent.demonstrations import room_demonstrations
from esd_lib.agent.navigation import start_viewpoints


def draw_demonstrations(world, demo_config):
    rng = np.random.default_rng([demo_config.seed, zlib.crc32(world.room_id.encode())])
    graph = nav_graph(world.room)
    band = world.targets(demo_config.gamma)
    starts = start_viewpoints(world.room, "train")  # never the held-out selection starts
    out = []
    for _ in range(demo_config.per_room):
        if demo_config.target == "nearest":
            start = int(rng.choice(starts))
            d = graph.viewpoint_distance(np.full(len(band), start), band)
            target = int(rng.choice(band[d == d.min()]))
        else:
            target = int(rng.choice(band))
            start = int(rng.choice(starts[graph.viewpoint_distance(starts, target) + 1
                                          <= demo_config.max_len]))
        actions = graph.shortest_actions(start, target, demo_config.expert)
        views = [start]
        for a in actions[:-1]:
            views.append(int(world.transitions[views[-1], a]))
        out.append((target, views, actions))
    return out


for target in ("nearest", "random"):
    few = dataclasses.replace(config.demos, target=target, per_room=min(4, config.demos.per_room))
    mine, kit = draw_demonstrations(train_worlds[0], few), room_demonstrations(train_worlds[0], few)
    assert ([(t, v, list(a)) for t, v, a in mine]
            == [(t, list(v), list(a)) for t, v, a in kit]), target
    print(f"target={target:7s}: "
          + "; ".join(f"v{v[0]} -> v{t} in {len(a) - 1} moves" for t, v, a in mine)
          + " (the same as room_demonstrations)")

# %% [markdown]
# ## The two target draws
#
# The paper's draw picks the target first, so a start is anywhere within reach of it: its
# demonstrations are long. The nearest-band draw picks the start first and walks to the closest
# band viewpoint: its demonstrations are short, and so are the episodes of a policy that imitates
# them. Both are drawn here for the same train rooms (and cached), the one this run uses marked.

# %%
draws = {target: load_demonstrations(train_worlds, dataclasses.replace(config.demos, target=target))
         for target in ("random", "nearest")}
fig, ax = plt.subplots(figsize=(6, 3))
bins = np.arange(max(d.lengths.max() for d in draws.values()) + 2) - 0.5
for (target, d), colour in zip(draws.items(), ("#cb181d", "#2171b5")):
    used = " (this run)" if target == config.demos.target else ""
    moves = d.lengths - 1
    print(f"target={target:7s}{used}: {len(d)} demonstrations, "
          f"mean {moves.mean():.2f} moves before STOP "
          f"(median {np.median(moves):.0f}, max {moves.max()}), {d.lengths.sum()} steps in all")
    ax.hist(d.lengths, bins=bins, histtype="step", lw=2, color=colour,
            label=f"target={target}{used}")
ax.set_xlabel("steps per demonstration (STOP included)")
ax.set_ylabel("demonstrations")
ax.legend()
# the paper's draw walks farther
assert draws["random"].lengths.mean() > draws["nearest"].lengths.mean()

# %% [markdown]
# ## Takeaway
#
# A demonstration is a shortest path from a start to a viewpoint of the target band; the
# all-pairs table makes every one of them a lookup. Which of the tied shortest paths the expert
# walks decides what its views show, and so what a policy can learn from them.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/03_demonstrations.py`.
#
# **1.** The other expert (`demos.expert=keep-heading`): what share of its demonstrations in the
# train rooms turn before their last move (against the share printed above)?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # a float in [0, 1]
check("03.1", answer, worlds=train_worlds, demos=config.demos)

# %% [markdown]
# **2.** Lower the band to $\gamma = 0.8$: give every train room's band size (`w.targets(0.8)`). How
# much larger do the bands get?

# %%
answer = None  # a list of ints, one per train room
check("03.2", answer, worlds=train_worlds)

# %% [markdown]
# **3.** Find, in the distance matrix above, the two positions farthest apart in the first room.

# %%
answer = None  # a pair (p, q) of position indices
check("03.3", answer, world=train_worlds[0])

# %% [markdown]
# **4.** The hardest demonstrations: write a draw the library does not have, "farthest",
# `draw(world, config) -> [(target, views, actions), ...]`. With the room's generator (seeded as in
# the written-out draw above), each demonstration draws a start uniformly among the room's training
# starts, as `nearest` does, then a target uniformly among the band viewpoints *farthest* from it in
# steps; the expert's shortest actions (`config.expert`) and the view before each action follow, and
# `config.target` plays no part. The check compares your draw with its own on the first room and
# says where they first differ. How much longer are these demonstrations than the nearest ones?

# %%
answer = None  # a function draw(world, config): the "farthest" draw
check("03.4", answer, world=train_worlds[0], demos=dataclasses.replace(config.demos, per_room=4))
