"""Action space, transitions and Floyd-Warshall shortest paths on hand-built rooms."""
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esd_lib.agent import actions
from esd_lib.agent import navigation as nav
from esd_lib.agent.actions import NUM_ACTIONS, STOP, Move, action_index, split_action
from esd_lib.agent.navigation import NavGraph, available_actions, step_viewpoint, transition_table
from esd_lib.app.instructions import describe_action
from esd_lib.paper import GRID_STEP
from esd_lib.sim import load_room

from worlds import slab_room

make_room = slab_room  # floor slab + obstacle footprints (tests/conftest.py)


def random_room(seed, width=3.0, depth=3.0, num_boxes=4):
    rng = np.random.default_rng(seed)
    obstacles = []
    for _ in range(num_boxes):
        x0, z0 = rng.uniform(0, width - 0.1), rng.uniform(0, depth - 0.1)
        sx, sz = rng.uniform(0.01, 0.8, size=2)
        obstacles.append((x0, z0, min(x0 + sx, width), min(z0 + sz, depth)))
    return make_room(width, depth, obstacles)


def bfs_distances(room, start):
    """Independent reference: BFS over grid coordinates with the no-corner-cutting rule."""
    cells = {tuple(c): i for i, c in enumerate(np.rint(room.reachable_positions() / GRID_STEP).astype(int))}
    coords = {i: c for c, i in cells.items()}
    dist = np.full(len(cells), np.inf)
    dist[start] = 0
    queue = deque([start])
    while queue:
        i = queue.popleft()
        x, z = coords[i]
        for dx in (-1, 0, 1):
            for dz in (-1, 0, 1):
                j = cells.get((x + dx, z + dz))
                if (dx, dz) == (0, 0) or j is None:
                    continue
                if dx and dz and ((x + dx, z) not in cells or (x, z + dz) not in cells):
                    continue
                if dist[j] == np.inf:
                    dist[j] = dist[i] + 1
                    queue.append(j)
    return dist


# A 2 cm post at grid point (1.0, 1.0) blocks only that point: the diagonal step
# (0.75, 1.0) -> (1.0, 1.25) would cut its corner.
POST_ROOM = dict(obstacles=[(0.99, 0.99, 1.01, 1.01)])


def test_action_indexing():
    pairs = {split_action(a) for a in range(NUM_ACTIONS)}
    assert NUM_ACTIONS == 72 and len(pairs) == 72
    assert all(action_index(m, r) == a for a, (m, r) in enumerate(sorted(pairs)))
    assert STOP == action_index(0, 0) == 0 and split_action(STOP) == (0, 0)
    assert actions.NUM_MOVES == 9 and len({m.label for m in Move}) == 9
    with pytest.raises(ValueError):
        split_action(72)
    with pytest.raises(ValueError):
        action_index(9, 0)


def test_moves_are_relative_to_heading():
    room = make_room()
    p = int(room.position_index(1.0, 1.0))
    pos = room.reachable_positions()
    expect = {  # (heading index, move) -> grid offset in (x, z)
        (0, 1): (0, 1),  # heading 0 forward is +z
        (0, 3): (1, 0),  # at heading 0, +x is the agent's right
        (2, 1): (1, 0),  # heading 90 forward is +x
        (2, 3): (0, -1),
        (1, 1): (1, 1),  # heading 45 forward is a diagonal grid move
        (0, 8): (-1, 1),  # forward-left
        (4, 5): (0, 1),  # heading 180 back is +z
    }
    for (h, move), (dx, dz) in expect.items():
        v = step_viewpoint(room, p * 8 + h, action_index(move, 0))
        assert np.allclose(pos[v // 8] - pos[p], np.array([dx, dz]) * GRID_STEP)
        assert v % 8 == h
    # move first, then rotate: heading 0, step right, rotate 90 -> at +x, heading 90
    v = step_viewpoint(room, p * 8, action_index(3, 2))
    assert np.allclose(pos[v // 8] - pos[p], [GRID_STEP, 0]) and v % 8 == 2


def test_no_corner_cutting():
    room = make_room(**POST_ROOM)
    assert room.position_index(1.0, 1.0) < 0
    a, b = int(room.position_index(0.75, 1.0)), int(room.position_index(1.0, 1.25))
    assert a >= 0 and b >= 0
    # from (0.75, 1.0) heading 0, forward-right would reach (1.0, 1.25) past the post's corner
    assert not available_actions(room, a * 8)[action_index(2, 0)]
    with pytest.raises(ValueError):
        step_viewpoint(room, a * 8, action_index(2, 0))
    graph = NavGraph.from_room(room)
    assert graph.distances[a, b] == 2  # around the corner instead


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_floyd_warshall_matches_bfs(seed):
    room = random_room(seed)
    graph = NavGraph.from_room(room)
    num_pos = len(room.reachable_positions())
    assert graph.distances.shape == (num_pos, num_pos)
    for start in np.random.default_rng(seed).choice(num_pos, size=min(5, num_pos), replace=False):
        assert np.array_equal(graph.distances[start], bfs_distances(room, start))
    # a path has distance + 1 points, each step one allowed move
    rng = np.random.default_rng(seed + 1)
    for a, b in rng.integers(0, num_pos, size=(10, 2)):
        path = graph.path(a, b)
        assert path[0] == a and path[-1] == b and len(path) == graph.distances[a, b] + 1
        assert all(q in graph.neighbours[p] for p, q in zip(path[:-1], path[1:]))


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_transition_table_consistent(seed):
    room = random_room(seed)
    table = transition_table(room)
    num_views = len(room.all_viewpoints())
    assert table.shape == (num_views, NUM_ACTIONS)
    assert (table[:, STOP] == np.arange(num_views)).all()  # stop always available, stays put
    ij = np.rint(room.reachable_positions() / GRID_STEP).astype(int)
    rng = np.random.default_rng(seed)
    for v in rng.choice(num_views, size=min(20, num_views), replace=False):
        mask = available_actions(room, v)
        assert np.array_equal(mask, table[v] >= 0)
        for a in np.flatnonzero(mask):
            nxt = step_viewpoint(room, v, a)
            move, rotation = split_action(a)
            step = ij[nxt // 8] - ij[v // 8]
            assert np.abs(step).max() == (move != 0)  # one grid neighbour, or stays put
            assert nxt % 8 == (v % 8 + rotation) % 8
            if step.all():  # diagonal: both orthogonal neighbours reachable
                x, z = ij[v // 8]
                assert room.position_index((x + step[0]) * GRID_STEP, z * GRID_STEP) >= 0
                assert room.position_index(x * GRID_STEP, (z + step[1]) * GRID_STEP) >= 0
        for a in np.flatnonzero(~mask):
            with pytest.raises(ValueError):
                step_viewpoint(room, v, a)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000))
def test_shortest_actions_reach_target(seed):
    room = random_room(seed)
    graph = NavGraph.from_room(room)
    num_views = len(room.all_viewpoints())
    rng = np.random.default_rng(seed)
    pairs = rng.integers(0, num_views, size=(15, 2))
    pairs[0, 1] = pairs[0, 0]  # already there
    pairs[1, 1] = pairs[1, 0] // 8 * 8 + (pairs[1, 0] + 3) % 8  # same position, other heading
    for v_from, v_to in pairs:
        actions = graph.shortest_actions(v_from, v_to)
        assert actions[-1] == STOP and STOP not in actions[:-1]
        assert len(actions) - 1 == graph.viewpoint_distance(v_from, v_to)
        v = v_from
        for a in actions:
            assert available_actions(room, v)[a]
            v = step_viewpoint(room, v, a)
        assert v == v_to
    # the vectorised distance agrees with the scalar one
    d = graph.viewpoint_distance(pairs[:, 0], pairs[:, 1])
    assert d.shape == (15,) and d[0] == 0 and d[1] == 1


def test_viewpoint_distance_rules():
    room = make_room()
    graph = nav.nav_graph(room)
    assert nav.nav_graph(room) is graph  # cached on the room
    p = int(room.position_index(1.0, 1.0))
    q = int(room.position_index(1.5, 1.0))
    assert graph.viewpoint_distance(p * 8 + 2, q * 8 + 5) == 2  # rotate on the last move
    assert graph.viewpoint_distance(p * 8 + 2, p * 8 + 2) == 0
    assert graph.viewpoint_distance(p * 8 + 2, p * 8 + 6) == 1
    assert nav.shortest_actions(room, p * 8, p * 8 + 6) == [action_index(0, 6), STOP]
    # two moves (ties between equal-length paths are Floyd-Warshall's choice); the heading
    # stays until the last move, which also turns 135 degrees right (90 -> 225)
    actions = nav.shortest_actions(room, p * 8 + 2, q * 8 + 5)
    assert len(actions) == 3 and [split_action(a).rotation for a in actions] == [0, 3, 0]
    assert nav.rollout(room, p * 8 + 2, actions)[-1] == q * 8 + 5
    assert nav.rollout(room, p * 8 + 2, [action_index(1, 0), action_index(1, 3)])[-1] == q * 8 + 5


def test_describe_action():
    assert describe_action(STOP) == "stop here"
    assert describe_action(action_index(1, 0)) == "step forward"
    assert describe_action(action_index(8, 2)) == "step forward-left, then turn right 90 degrees"
    assert describe_action(action_index(0, 7)) == "turn left 45 degrees"
    assert describe_action(action_index(0, 4)) == "turn around"
    assert describe_action(action_index(5, 5)) == "step back, then turn left 135 degrees"
    assert len({describe_action(a) for a in range(NUM_ACTIONS)}) == NUM_ACTIONS


def test_turn_right_is_clockwise():
    """'turn right' takes heading 0 (+z) to heading 90 (+x), which is the agent's right."""
    room = make_room()
    p = int(room.position_index(1.0, 1.0))
    right = step_viewpoint(room, p * 8, action_index(3, 0))  # step right
    turned = step_viewpoint(room, p * 8, action_index(0, 2))  # "turn right 90 degrees"
    ahead = step_viewpoint(room, turned, action_index(1, 0))  # then step forward
    assert "right 90" in describe_action(action_index(0, 2))
    assert right // 8 == ahead // 8


def test_face_motion_expert_walks_forward_after_its_first_step():
    room = load_room("FloorPlan305")
    graph = nav.nav_graph(room)
    rng = np.random.default_rng(0)
    views = len(room.all_viewpoints())
    turned_early = 0
    for _ in range(200):
        a, b = (int(x) for x in rng.integers(views, size=2))
        face, keep = graph.shortest_actions(a, b), graph.shortest_actions(a, b, "keep-heading")
        assert len(face) == len(keep) == graph.viewpoint_distance(a, b) + 1  # both shortest
        assert nav.rollout(room, a, face)[-1] == b and nav.rollout(room, a, keep)[-1] == b
        moves = [split_action(x).move for x in face[:-1]]
        assert all(m in (Move.FORWARD, Move.NONE) for m in moves[1:]), moves  # it sees where it goes
        turned_early += any(split_action(x).rotation for x in face[:-2])
        assert not any(split_action(x).rotation for x in keep[:-2])  # the old expert turns only at the end
    assert turned_early > 100


def test_unknown_expert_is_refused():
    room = load_room("FloorPlan305")
    with pytest.raises(ValueError, match="expert must be one of"):
        nav.shortest_actions(room, 0, 20, expert="greedy")
