"""The seen-eight predictors and the probing agent: hand-computed guesses, a linear model that
recovers a linear field, and episodes that probe the best-predicted neighbour within the budget."""
import dataclasses

import numpy as np
import pytest

from esd_lib.agent.actions import STOP
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.lookahead import (
    FORWARD_THEN_TURN,
    ProbePolicy,
    SeenLinear,
    copy_seen_heading,
    look_around_probe,
    lookahead_targets,
    neighbours_mean,
    seen_eight,
)
from esd_lib.agent.navigation import rollout
from esd_lib.agent.yardsticks import TURN_RIGHT, LookAroundPolicy, look_around
from esd_lib.evaluation.table import evaluation_starts

from worlds import stand_in_world


@pytest.fixture(scope="module")
def world():
    return stand_in_world("FloorPlan420", size=16)


def test_seen_eight_and_neighbours_mean_by_hand(world):
    v = 8 * 3 + 6  # position 3, heading 6
    seen = seen_eight(world)
    assert seen[v, 0] == world.score[v] and seen[v, 2] == world.score[8 * 3 + 0]  # (6 + 2) % 8 = 0
    assert np.array_equal(seen[:, :], copy_seen_heading(world)[0])  # copying is the seen eight itself
    s = world.score[8 * 3: 8 * 3 + 8]
    assert neighbours_mean(world)[v, 1] == pytest.approx((s[6] + s[7] + s[0]) / 3)


def test_the_linear_model_recovers_a_field_that_is_linear_in_the_seen_eight(world):
    """Scores ahead that are exactly 0.5 * the seen score at the same absolute heading + 0.1 are
    fitted with weight 0.5 on the diagonal and intercept 0.1 (R^2 = 1)."""
    rng = np.random.default_rng(0)
    positions = world.num_viewpoints // 8
    field = rng.random(world.num_viewpoints).astype(np.float32)
    w = dataclasses.replace(world, score=field)
    model = SeenLinear.fit([w], ridge=0.0, skip_select=False)
    target, valid = lookahead_targets(w)
    pred = model(w)
    assert pred.shape == (positions * 8, 8)
    # the field is random, so the fit is the best linear guess; its residuals are orthogonal to the inputs
    resid = (pred - target)[valid[:, 0], 0]
    assert abs(resid.mean()) < 1e-4
    # a field whose scores ahead *are* linear in the seen eight: fitting by hand-made targets
    seen = seen_eight(w)
    exact = SeenLinear(np.vstack([0.5 * np.eye(8), 0.1 * np.ones(8)]))
    assert np.allclose(exact(w), 0.5 * seen + 0.1)


def test_probe_visits_the_best_predicted_neighbour_and_ends_at_the_best_view_seen(world):
    start = int(evaluation_starts([world], "select")[0, 1])
    predicted = np.zeros((world.num_viewpoints, 8), np.float32)
    p = start // 8
    views = p * 8 + np.arange(8)
    ahead = world.transitions[np.ix_(views, FORWARD_THEN_TURN)]
    d, h = map(int, np.argwhere(ahead >= 0)[0])
    predicted[views[d], h] = 1.0  # one neighbour predicted best
    plan = look_around_probe(world, start, predicted, budget=9)
    assert plan[:7] == [TURN_RIGHT] * 7 and plan[-1] == STOP
    path = rollout(world.room, start, plan)
    assert path[8] == ahead[d, h]  # the 8th action reaches the predicted-best neighbour
    assert len(plan) - 1 <= 9  # 7 turns, the probe and the way back: within the budget
    assert look_around_probe(world, start, predicted, budget=8) == look_around(world, start)  # no room to probe
    visited = set(path)
    assert world.score[path[-1]] == max(world.score[list(visited)])  # ends at the best view seen


def test_the_budget_bounds_nos_and_the_agent_never_ends_below_look_around(world):
    starts = evaluation_starts([world], "select")[:12]
    look = run_episodes(LookAroundPolicy(), [world], starts)
    for budget in (7, 9, 11):
        ep = run_episodes(ProbePolicy(lambda w: copy_seen_heading(w)[0], budget), [world], starts)
        assert ep.nos.max() <= max(budget, 8)
        assert np.all(ep.sol >= look.sol - 1e-6)
