"""The paper's demonstrations: shortest paths from random starts to high-scoring targets.

worlds -> **demonstrations** -> imitation learning. For each training room and each
demonstration: a target is drawn uniformly among the viewpoints scoring in
[gamma * s_max, s_max] (gamma = 0.95), a start uniformly among the room's training starts (all
viewpoints but the held-out "select" positions, see :mod:`esd_lib.agent.navigation`), and the expert
path is a shortest path of the Floyd-Warshall table ending with STOP; ``DemoConfig.expert``
picks among the tied ones (:meth:`~esd_lib.agent.navigation.NavGraph.shortest_actions`).
Each step is a pair (viewpoint v_t, expert action a_t); the last pair is (target, STOP).

Stored flat (no pickle): per step ``viewpoints`` / ``actions``, per trajectory ``world_index``
and ``target``, and ``offsets`` (N + 1,) so trajectory i is steps offsets[i]:offsets[i+1].
Each room draws from its own generator seeded by (seed, room id), so adding a room leaves the
demonstrations of the others unchanged.
"""
from __future__ import annotations

import dataclasses
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esd_lib.agent.navigation import nav_graph, start_viewpoints
from esd_lib.agent.world import RoomWorld
from esd_lib.config import DemoConfig
from esd_lib.core.cache import arrays_sha256, cache_root, content_key, get_or_build, key_hash

DEMOS_FORMAT = 2  # 2: the expert setting


@dataclass
class Demonstrations:
    """Flat demonstration trajectories over a list of worlds (see the module docstring).

    Attributes:
        room_ids: (W,) str, the worlds the indices refer to.
        world_index: int64 (N,) world of each trajectory.
        target: int64 (N,) target viewpoint of each trajectory.
        offsets: int64 (N + 1,) step ranges.
        viewpoints, actions: int64 (S,) per step, S = offsets[-1].
    """

    room_ids: np.ndarray
    world_index: np.ndarray
    target: np.ndarray
    offsets: np.ndarray
    viewpoints: np.ndarray
    actions: np.ndarray

    def __len__(self) -> int:
        return len(self.world_index)

    @property
    def lengths(self) -> np.ndarray:
        """int64 (N,) steps per trajectory, STOP included."""
        return np.diff(self.offsets)

    @property
    def num_steps(self) -> int:
        return int(self.offsets[-1])

    def trajectory(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(viewpoints, actions) of trajectory i, each (len,)."""
        lo, hi = self.offsets[i], self.offsets[i + 1]
        return self.viewpoints[lo:hi], self.actions[lo:hi]

    def subset(self, indices) -> "Demonstrations":
        """The trajectories ``indices`` (in that order), same worlds."""
        indices = np.asarray(indices, dtype=np.int64)
        lengths = self.lengths[indices]
        steps = np.concatenate([np.arange(self.offsets[i], self.offsets[i + 1]) for i in indices]) \
            if len(indices) else np.zeros(0, dtype=np.int64)
        return Demonstrations(self.room_ids, self.world_index[indices], self.target[indices],
                              np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
                              self.viewpoints[steps], self.actions[steps])

    def split(self, fraction: float, seed: int = 0) -> tuple["Demonstrations", "Demonstrations"]:
        """(kept, held out): a seeded random ``fraction`` of the trajectories held out."""
        order = np.random.default_rng(seed).permutation(len(self))
        n_out = int(round(fraction * len(self)))
        return self.subset(np.sort(order[n_out:])), self.subset(np.sort(order[:n_out]))

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)}


def _room_rng(seed: int, room_id: str) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(room_id.encode())])


def room_demonstrations(world: RoomWorld, config: DemoConfig) -> list[tuple[int, list[int], list[int]]]:
    """``config.per_room`` (target, viewpoints, actions) of one world, seeded by (seed, room id)."""
    rng = _room_rng(config.seed, world.room_id)
    graph = nav_graph(world.room)
    targets = world.targets(config.gamma)
    starts = start_viewpoints(world.room, "train")  # the held-out "select" starts are never demonstrated
    out = []
    for _ in range(config.per_room):
        if config.target == "nearest":  # a random start, then the band viewpoint closest to it
            start = int(rng.choice(starts))
            d = graph.viewpoint_distance(np.full(len(targets), start), targets)
            target = int(rng.choice(targets[d == d.min()]))
        else:  # the paper: a random band viewpoint, then a random start within reach of it
            target = int(rng.choice(targets))
            near = starts[graph.viewpoint_distance(starts, target) + 1 <= config.max_len]  # +1: the STOP
            start = int(rng.choice(near))
        actions = graph.shortest_actions(start, target, config.expert)
        views = [start]
        for a in actions[:-1]:  # the viewpoint at which each action is taken
            views.append(int(world.transitions[views[-1], a]))
        out.append((target, views, actions))
    return out


def make_demonstrations(worlds: list[RoomWorld], config: DemoConfig = DemoConfig()) -> Demonstrations:
    """Demonstrations for every world (trajectories grouped by world, in world order)."""
    wi, tg, lengths, views, acts = [], [], [], [], []
    for i, world in enumerate(worlds):
        for target, v, a in room_demonstrations(world, config):
            wi.append(i)
            tg.append(target)
            lengths.append(len(a))
            views.extend(v)
            acts.extend(a)
    return Demonstrations(
        room_ids=np.array([w.room_id for w in worlds], dtype=str),
        world_index=np.array(wi, dtype=np.int64), target=np.array(tg, dtype=np.int64),
        offsets=np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        viewpoints=np.array(views, dtype=np.int64), actions=np.array(acts, dtype=np.int64),
    )


def world_fingerprint(world: RoomWorld) -> str:
    """Short hash of what demonstrations depend on in a world: its scores and transitions."""
    return arrays_sha256(world.score, world.transitions)[:16]


def demos_key(worlds: list[RoomWorld], config: DemoConfig) -> str:
    """Cache key: room ids, a fingerprint of each room's scores and transitions, the config."""
    return content_key(kind="demos", format=DEMOS_FORMAT, rooms=[w.room_id for w in worlds],
                       scores=[world_fingerprint(w) for w in worlds], config=dataclasses.asdict(config))


def demos_path(key: str, root: Path | None = None) -> Path:
    root = cache_root() if root is None else Path(root)
    return root / "demos" / f"demos-{key_hash(key)}.npz"


def load_demonstrations(worlds: list[RoomWorld], config: DemoConfig = DemoConfig(),
                        root: Path | None = None) -> Demonstrations:
    """Cached :func:`make_demonstrations`: read the file for these worlds and config, or build it."""
    key = demos_key(worlds, config)
    arrays = get_or_build(demos_path(key, root), key, lambda: make_demonstrations(worlds, config).arrays(),
                          what="the demonstrations")
    return Demonstrations(**arrays)


def check_demonstrations(demos: Demonstrations, worlds: list[RoomWorld], gamma: float = DemoConfig().gamma) -> None:
    """AssertionError unless every step is available and each trajectory STOPs at a target (raised,
    not asserted: the check also runs under ``python -O``)."""
    for i in range(len(demos)):
        world = worlds[demos.world_index[i]]
        views, acts = demos.trajectory(i)
        if not (acts[-1] == 0 and np.all(acts[:-1] != 0)):
            raise AssertionError(f"trajectory {i}: STOP only at the end")
        for t in range(len(acts) - 1):
            nxt = world.transitions[views[t], acts[t]]
            if not (nxt >= 0 and nxt == views[t + 1]):
                raise AssertionError(f"trajectory {i} step {t}: infeasible")
        if views[-1] != demos.target[i]:
            raise AssertionError(f"trajectory {i} does not end at its target")
        if world.score[views[-1]] < gamma * world.s_max:
            raise AssertionError(f"trajectory {i} ends below the band")


# ----------------------------------------------------------------------------- imitating the expert
def expert_actions(world: RoomWorld, viewpoint: int, gamma: float = DemoConfig().gamma) -> np.ndarray:
    """bool (72,): the first actions of a shortest path from ``viewpoint`` to its nearest band
    viewpoint (score >= gamma * s_max), i.e. what the nearest-band expert may do there: STOP alone
    in the band, else every available action that brings the agent one step closer to the band."""
    targets = world.targets(gamma)
    graph = nav_graph(world.room)
    allowed = np.zeros(world.transitions.shape[1], bool)
    if viewpoint in set(targets.tolist()):
        allowed[0] = True
        return allowed
    here = graph.viewpoint_distance(np.full(len(targets), viewpoint), targets).min()
    moves = np.flatnonzero(world.transitions[viewpoint] >= 0)
    moves = moves[moves != 0]
    after = graph.viewpoint_distance(world.transitions[viewpoint, moves][:, None], targets[None, :]).min(1)
    allowed[moves[after == here - 1]] = True
    return allowed


def best_agreement(labels, allowed: np.ndarray) -> float:
    """The highest share of starts on which a policy that sees only ``labels`` (N,) (e.g. the start
    view's caption) can take an allowed action (``allowed`` bool (N, A)): per label, the one action
    allowed at the most of its starts. What partial observability leaves to imitate."""
    labels, allowed = np.asarray(labels), np.asarray(allowed, bool)
    if len(labels) != len(allowed):
        raise ValueError(f"{len(labels)} labels for {len(allowed)} starts")
    best = sum(allowed[labels == g].sum(0).max() for g in np.unique(labels))
    return float(best / max(len(labels), 1))
