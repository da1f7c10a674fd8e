"""The exercises of notebook 03, demonstrations: each a judge registered with its hints."""
from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from esd_lib.agent.demonstrations import make_demonstrations, room_demonstrations
from esd_lib.agent.navigation import nav_graph, start_viewpoints
from esd_lib.app.exercises_registry import as_float, exercise


def turning_share(demos) -> float:
    """Share of demonstrations that turn before their last move."""
    return float(np.mean([any(a % 8 for a in demos.trajectory(i)[1][:-2]) for i in range(len(demos))]))


@exercise("03.1", "the share of keep-heading demonstrations that turn before their last move",
          "make_demonstrations(worlds, dataclasses.replace(config.demos, expert='keep-heading')); an action a "
          "turns when a % 8 != 0")
def _03_1(answer, worlds, demos):
    keep = turning_share(make_demonstrations(worlds, dataclasses.replace(demos, expert="keep-heading")))
    face = turning_share(make_demonstrations(worlds, dataclasses.replace(demos, expert="face-motion")))
    if abs(as_float(answer) - keep) < 1e-6:
        return True, f"keep-heading: {keep:.0%} turn before their last move (face-motion: {face:.0%})"
    return False, f"{as_float(answer):.3f} is not the keep-heading share"


@exercise("03.2", "the band size of every train room with gamma = 0.8",
          "w.targets(0.8) per world (the band [gamma s_max, s_max])")
def _03_2(answer, worlds, gamma=0.8):
    sizes = [len(w.targets(gamma)) for w in worlds]
    now = [len(w.targets()) for w in worlds]
    if [int(x) for x in answer] == sizes:
        return True, f"gamma={gamma}: {np.mean(sizes):.1f} viewpoints per room against {np.mean(now):.1f} at 0.95"
    return False, "not the band sizes at gamma 0.8, world by world"


@exercise("03.3", "the two positions (p, q) farthest apart in the first room",
          "apart means the number of moves between them on the room's navigation graph, not metres: furniture "
          "makes some neighbours in space far apart in moves",
          "nav_graph(world.room).distances (esd_lib.agent.navigation) is the (P, P) table of shortest-path lengths "
          "in moves; find the pair where it is largest",
          "np.unravel_index(graph.distances.argmax(), graph.distances.shape)")
def _03_3(answer, world):
    d = nav_graph(world.room).distances
    p, q = (int(x) for x in answer)
    if d[p, q] == d.max():
        return True, f"positions {p} and {q} are {int(d.max())} moves apart, the room's largest distance"
    return False, f"positions {p} and {q} are {int(d[p, q])} moves apart; the largest distance is {int(d.max())}"


def room_rng(seed: int, room_id: str) -> np.random.Generator:
    """The generator a room's demonstrations are drawn with (seeded by (seed, room id))."""
    return np.random.default_rng([seed, zlib.crc32(room_id.encode())])


def farthest_demonstrations(world, config) -> list[tuple[int, list[int], list[int]]]:
    """The answer key of exercise 03.4: ``config.per_room`` (target, views, actions) of one world
    drawn with a rule the library does not have, "farthest" (the hardest demonstrations).

    The generator of :func:`~esd_lib.agent.demonstrations.room_demonstrations` (seeded by (seed,
    room id)); per demonstration a start uniformly among the room's training starts (as with
    ``demos.target=nearest``), then a target uniformly among the band viewpoints *farthest* from it
    in steps, the expert's shortest actions (``config.expert``, ending with STOP) and the viewpoint
    before each action. ``config.target`` and ``config.max_len`` play no part."""
    rng = room_rng(config.seed, world.room_id)
    graph = nav_graph(world.room)
    band = world.targets(config.gamma)
    starts = start_viewpoints(world.room, "train")
    out = []
    for _ in range(config.per_room):
        start = int(rng.choice(starts))
        d = graph.viewpoint_distance(np.full(len(band), start), band)
        target = int(rng.choice(band[d == d.max()]))
        actions = [int(a) for a in graph.shortest_actions(start, target, config.expert)]
        views = [start]
        for a in actions[:-1]:
            views.append(int(world.transitions[views[-1], a]))
        out.append((target, views, actions))
    return out


def first_difference(mine, key, world, config) -> str | None:
    """Where a draw first departs from the answer key, in words (None: nowhere)."""
    graph = nav_graph(world.room)
    for i, ((t, v, a), (kt, kv, ka)) in enumerate(zip(mine, key)):
        if v[:1] != kv[:1]:
            yours = f"v{v[0]}" if v else "no viewpoint"
            return (f"demonstration {i} starts at {yours}, the key's at v{kv[0]} (the start is drawn first, "
                    f"uniformly among the room's training starts, by the room's generator)")
        if t != kt:
            near, far = int(graph.viewpoint_distance(kv[0], t)), int(graph.viewpoint_distance(kv[0], kt))
            return (f"demonstration {i}: your target v{t} is {near} step{'s' * (near != 1)} from the start "
                    f"v{kv[0]}, the farthest band viewpoints are {far} steps away (the key draws v{kt})")
        if a != ka or v != kv:
            k = next((j for j, (x, y) in enumerate(zip(a + [None], ka + [None])) if x != y), len(ka))
            what = "actions" if a != ka else "views"
            return (f"demonstration {i} (v{kv[0]} -> v{kt}): the {what} differ at step {k} (the key walks the "
                    f"expert's shortest actions, expert={config.expert!r}, and records the view before each)")
    if len(mine) != len(key):
        return f"your draw gave {len(mine)} demonstrations, config.per_room is {len(key)}"
    return None


@exercise("03.4", "the 'farthest' draw: draw(world, config) -> [(target, views, actions), ...], a start "
          "uniformly among the training starts, then a target uniformly among the band viewpoints farthest from it",
          "the written-out draw's nearest branch is most of it: the same generator, the start drawn first, "
          "then the expert's path; only which band viewpoints the target is drawn among changes, and the other "
          "branch goes",
          "the nearest branch's d is every band viewpoint's distance in steps from the start: the target is "
          "drawn uniformly among the band viewpoints where d is largest, not smallest",
          "target = int(rng.choice(band[d == d.max()])) with d = graph.viewpoint_distance(np.full(len(band), "
          "start), band), after start = int(rng.choice(starts)), whatever config.target says; then "
          "graph.shortest_actions(start, target, config.expert) and the views before each action from "
          "world.transitions, as in the written-out draw")
def _03_4(answer, world, demos):
    key = farthest_demonstrations(world, demos)
    mine = [(int(t), [int(x) for x in v], [int(x) for x in a]) for t, v, a in answer(world, demos)]
    where = first_difference(mine, key, world, demos)
    if where is not None:
        return False, f"not the farthest draw on {world.room_id}: {where}"
    near = room_demonstrations(world, dataclasses.replace(demos, target="nearest"))
    moves, near_moves = np.mean([len(a) - 1 for _, _, a in key]), np.mean([len(a) - 1 for _, _, a in near])
    return True, (f"the farthest draw on {world.room_id}: {len(key)} demonstrations of {moves:.1f} moves on "
                  f"average before STOP, against {near_moves:.1f} for the nearest draw (demos.target=nearest)")
