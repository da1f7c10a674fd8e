"""The yardstick agents: what each may read, where each ends, how many actions it takes."""
import dataclasses

import numpy as np
import pytest

from esd_lib.agent.actions import STOP
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.navigation import nav_graph
from esd_lib.agent.yardsticks import (
    BestWithinOneMovePolicy,
    LookAroundClimbPolicy,
    LookAroundPolicy,
    NearestBandPolicy,
    Walk,
    look_around,
    look_around_climb,
)
from esd_lib.evaluation.table import evaluation_starts

from worlds import stand_in_world


@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world("FloorPlan426", size=16), stand_in_world("FloorPlan427", size=16)]


@pytest.fixture(scope="module")
def starts(worlds):
    return evaluation_starts(worlds, "test")


class ReadLog:
    """A score array that records which viewpoints were read."""

    def __init__(self, score):
        self.score, self.reads = score, set()

    def __getitem__(self, v):
        self.reads.update(np.atleast_1d(np.asarray(v)).tolist())
        return self.score[v]


@pytest.mark.parametrize("plan", [look_around, look_around_climb])
def test_look_around_agents_read_only_the_views_they_visit(worlds, starts, plan):
    for w_idx, v in starts[::7]:
        world = worlds[w_idx]
        logged = dataclasses.replace(world, score=ReadLog(world.score))
        actions = plan(logged, int(v))
        visited = set()
        walk = Walk(world, int(v))
        visited.add(walk.viewpoint)
        for a in actions[:-1]:
            walk.take(a)
            visited.add(walk.viewpoint)
        assert actions[-1] == STOP and STOP not in actions[:-1]
        assert logged.score.reads <= visited, "read the score of a view it never stood in"


def test_look_around_turns_through_the_headings_and_keeps_the_best(worlds, starts):
    ep = run_episodes(LookAroundPolicy(), worlds, starts)
    for i, (w_idx, v) in enumerate(starts):
        score = worlds[w_idx].score
        p = v // 8
        assert ep.sol[i] == pytest.approx(score[p * 8:p * 8 + 8].max())
        assert {x // 8 for x in ep.trajectory(i)} == {p}  # never moves
    assert ep.stopped.all() and ep.nos.max() <= 8 and ep.nos.min() >= 7


def test_climb_is_at_least_look_around_and_returns_to_the_best_seen(worlds, starts):
    around = run_episodes(LookAroundPolicy(), worlds, starts)
    climb = run_episodes(LookAroundClimbPolicy(), worlds, starts)
    assert climb.stopped.all() and climb.nos.max() <= 39
    assert np.all(climb.sol >= around.sol - 1e-7)
    assert climb.sol.mean() > around.sol.mean()  # it does walk to better views
    for i, (w_idx, _) in enumerate(starts):
        seen = worlds[w_idx].score[climb.trajectory(i)]
        assert climb.sol[i] == pytest.approx(seen.max())


def test_climb_respects_a_short_horizon(worlds, starts):
    ep = run_episodes(LookAroundClimbPolicy(T=12), worlds, starts, T=12)
    assert ep.stopped.all() and ep.nos.max() <= 11


def test_best_within_one_move_is_the_best_one_step_view(worlds, starts):
    ep = run_episodes(BestWithinOneMovePolicy(), worlds, starts)
    for i, (w_idx, v) in enumerate(starts):
        w = worlds[w_idx]
        nxt = w.transitions[v]
        assert ep.sol[i] == pytest.approx(max(w.score[v], w.score[nxt[nxt >= 0]].max()))
    assert ep.nos.max() <= 1 and BestWithinOneMovePolicy.privileged


def test_nearest_band_walks_the_shortest_path_into_the_band(worlds, starts):
    ep = run_episodes(NearestBandPolicy(), worlds, starts)
    for i, (w_idx, v) in enumerate(starts):
        w = worlds[w_idx]
        band = w.targets()
        assert ep.sol[i] >= 0.95 * w.s_max - 1e-6
        assert ep.nos[i] == nav_graph(w.room).viewpoint_distance(np.full(len(band), v), band).min()
    assert NearestBandPolicy.privileged and not LookAroundPolicy.privileged


def test_walk_refuses_an_unavailable_action(worlds):
    w = worlds[0]
    v = int(np.flatnonzero((w.transitions < 0).any(1))[0])
    a = int(np.flatnonzero(w.transitions[v] < 0)[0])
    with pytest.raises(ValueError, match="not available"):
        Walk(w, v).take(a)


def test_yardsticks_run_in_esd_v0(worlds):
    from esd_lib.agent.env import ESDEnv

    env = ESDEnv(worlds)
    for seed in range(5):
        _, info = env.reset(seed=seed)
        start = env.v
        for plan in (look_around, look_around_climb):
            _, info = env.reset(options={"room": info["room_id"], "viewpoint": start})
            terminated = False
            for a in plan(env.world, env.v):
                _, _, terminated, truncated, info = env.step(a)
                assert not info["invalid_action"]
            assert terminated
            heading_best = env.world.score[start // 8 * 8:start // 8 * 8 + 8].max()
            assert info["score"] >= heading_best - 1e-6
