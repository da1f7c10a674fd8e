"""The score field's diagnostics pin the geometry: hand-computed neighbours for a move, a turn, and
a move then a turn (the look-ahead target's columns are turns relative to the heading)."""
import dataclasses

import numpy as np
import pytest

from esd_lib.agent.actions import Move, action_index
from esd_lib.agent.lookahead import copy_seen_heading, lookahead_targets, neighbour_correlations, neighbour_pairs
from esd_lib.paper import GRID_STEP

from worlds import stand_in_world


@pytest.fixture(scope="module")
def world():
    return stand_in_world("FloorPlan420", size=16)


def viewpoint_at(world, x, z, heading):
    """The viewpoint index of grid point (x, z) metres facing heading index ``heading`` (by hand:
    v = position * 8 + heading, the position looked up by its coordinates)."""
    p = int(world.room.position_index(np.array([x]), np.array([z]))[0])
    assert p >= 0, (x, z)
    return p * 8 + heading


def test_a_move_a_turn_and_a_move_then_a_turn_reach_the_hand_computed_views(world):
    positions = world.room.reachable_positions()
    # a position whose +x neighbour is free; heading 2 faces +x (heading grows from +z toward +x)
    x, z = next((x, z) for x, z in positions if world.room.position_index(np.array([x + GRID_STEP]),
                                                                      np.array([z]))[0] >= 0)
    here = viewpoint_at(world, x, z, 2)
    cases = {
        action_index(Move.FORWARD, 0): viewpoint_at(world, x + GRID_STEP, z, 2),  # one step along +x
        action_index(Move.NONE, 1): viewpoint_at(world, x, z, 3),                  # a 45-degree turn right
        action_index(Move.FORWARD, 6): viewpoint_at(world, x + GRID_STEP, z, 0),   # step, then face +z
    }
    s_max = world.score.max()
    for action, expected in cases.items():
        assert world.transitions[here, action] == expected
        a, b = neighbour_pairs(world, action)
        available = np.flatnonzero(world.transitions[:, action] >= 0)
        i = int(np.flatnonzero(available == here)[0])
        assert a[i] == pytest.approx(world.score[here] / s_max) and b[i] == pytest.approx(world.score[expected] / s_max)
    # the target's column 0 is the same heading one step forward, not column (v % 8)
    target, valid = lookahead_targets(world)
    assert valid[here, 0] and target[here, 0] == world.score[viewpoint_at(world, x + GRID_STEP, z, 2)]
    # copying the seen heading guesses column h' with the score at absolute heading (2 + h') % 8 here
    guess, _ = copy_seen_heading(world)
    assert guess[here, 6] == world.score[viewpoint_at(world, x, z, 0)]


def test_neighbour_correlations_of_a_field_that_only_varies_with_heading(world):
    """A score that depends only on the heading: every move without a turn keeps it (correlation 1)."""
    heading = np.arange(world.num_viewpoints) % 8
    world = dataclasses.replace(world, score=(1.0 + heading).astype(np.float32))
    corr = neighbour_correlations([world])
    assert corr["move forward"] == pytest.approx(1.0) and corr["move back-left"] == pytest.approx(1.0)
    assert corr["turn 45"] < 0.9
    guess, valid = copy_seen_heading(world)
    target, _ = lookahead_targets(world)
    assert np.allclose(guess[valid], target[valid]), "copying the seen heading is exact on such a field"
