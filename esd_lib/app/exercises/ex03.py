"""The exercises of notebook 03, demonstrations: each a judge registered with its hints."""
from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from esd_lib.agent.demonstrations import make_demonstrations, room_demonstrations
from esd_lib.agent.navigation import nav_graph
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


@exercise("03.4", "the demonstration draw written out: draw(world, config) -> [(target, views, actions), ...]",
          "rng = np.random.default_rng([config.seed, zlib.crc32(room_id.encode())]); starts = start_viewpoints(room, "
          "'train'); then per demonstration the nearest or the paper's draw (see notebook 03)")
def _03_4(answer, world, demos):
    for target in ("nearest", "random"):
        cfg = dataclasses.replace(demos, target=target)
        kit = room_demonstrations(world, cfg)
        mine = [(int(t), [int(x) for x in v], [int(x) for x in a]) for t, v, a in answer(world, cfg)]
        if mine != [(t, list(v), list(a)) for t, v, a in kit]:
            first = next((i for i, (m, k) in enumerate(zip(mine, kit)) if m[0] != k[0] or m[1] != list(k[1])), None)
            return False, f"demos.target={target}: differs from room_demonstrations (first at demonstration {first})"
    return True, f"both draws equal room_demonstrations on {world.room_id} ({demos.per_room} demonstrations each)"


def room_rng(seed: int, room_id: str) -> np.random.Generator:
    """The generator a room's demonstrations are drawn with (seeded by (seed, room id))."""
    return np.random.default_rng([seed, zlib.crc32(room_id.encode())])
