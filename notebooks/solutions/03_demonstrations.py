"""Solutions of notebook 03's exercises (demonstrations)."""
import dataclasses
import zlib

import numpy as np

from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.agent.navigation import nav_graph, start_viewpoints


def ex_03_1(worlds, demos):
    keep = make_demonstrations(worlds, dataclasses.replace(demos, expert="keep-heading"))
    return float(np.mean([any(a % 8 for a in keep.trajectory(i)[1][:-2]) for i in range(len(keep))]))


def ex_03_2(worlds, gamma=0.8):
    return [len(w.targets(gamma)) for w in worlds]


def ex_03_3(world):
    d = nav_graph(world.room).distances
    return np.unravel_index(int(np.argmax(d)), d.shape)


def draw(world, config):
    """The "farthest" demonstrations of one room: a start, then a band target farthest from it
    in steps, the expert's shortest path, STOP."""
    rng = np.random.default_rng([config.seed, zlib.crc32(world.room_id.encode())])
    graph = nav_graph(world.room)
    band = world.targets(config.gamma)  # the band [gamma s_max, s_max]
    starts = start_viewpoints(world.room, "train")
    out = []
    for _ in range(config.per_room):
        start = int(rng.choice(starts))  # the start first, as with demos.target=nearest
        d = graph.viewpoint_distance(np.full(len(band), start), band)
        target = int(rng.choice(band[d == d.max()]))  # the farthest, where nearest takes d.min()
        actions = graph.shortest_actions(start, target, config.expert)
        views = [start]
        for a in actions[:-1]:
            views.append(int(world.transitions[views[-1], a]))
        out.append((target, views, actions))
    return out


def ex_03_4(world, demos):
    return draw
