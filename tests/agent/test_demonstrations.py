"""Demonstrations: feasible shortest paths that STOP at a target, seeded and cached."""
import dataclasses

import numpy as np
import pytest

from esd_lib.agent.actions import STOP
from esd_lib.agent.demonstrations import (
    Demonstrations,
    best_agreement,
    check_demonstrations,
    demos_key,
    demos_path,
    expert_actions,
    load_demonstrations,
    make_demonstrations,
)
from esd_lib.agent.navigation import nav_graph
from esd_lib.config import DemoConfig
from esd_lib.core.cache import CacheError, load_npz


@pytest.fixture(scope="module")
def worlds(stand_in_pair):
    return stand_in_pair


def test_every_step_is_feasible_and_ends_at_a_target_with_stop(worlds):
    config = DemoConfig(per_room=40, seed=0)
    demos = make_demonstrations(worlds, config)
    assert len(demos) == 80 and demos.num_steps == demos.lengths.sum()
    check_demonstrations(demos, worlds, config.gamma)
    for i in range(len(demos)):
        w = worlds[demos.world_index[i]]
        views, acts = demos.trajectory(i)
        for t in range(len(acts) - 1):  # explicit, independent of check_demonstrations
            assert w.transitions[views[t], acts[t]] == views[t + 1]
        assert acts[-1] == STOP and demos.target[i] in w.targets(config.gamma)
        assert len(acts) == nav_graph(w.room).viewpoint_distance(views[0], demos.target[i]) + 1
    assert set(demos.world_index.tolist()) == {0, 1}
    assert len(np.unique(demos.viewpoints[demos.offsets[:-1]])) > 30, "random starts"


def test_demonstrations_are_reproducible_per_room(worlds):
    a = make_demonstrations(worlds, DemoConfig(per_room=10, seed=5))
    b = make_demonstrations(worlds, DemoConfig(per_room=10, seed=5))
    for f in dataclasses.fields(Demonstrations):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
    c = make_demonstrations(worlds, DemoConfig(per_room=10, seed=6))
    assert not np.array_equal(a.viewpoints[a.offsets[:-1]], c.viewpoints[c.offsets[:-1]])
    alone = make_demonstrations(worlds[1:], DemoConfig(per_room=10, seed=5))
    np.testing.assert_array_equal(alone.viewpoints, a.subset(np.arange(10, 20)).viewpoints)


def test_max_len_bounds_the_paths(worlds):
    demos = make_demonstrations(worlds, DemoConfig(per_room=30, max_len=3))
    assert demos.lengths.max() <= 3
    check_demonstrations(demos, worlds)


def test_save_load_round_trip_and_stale_keys(worlds, tmp_path):
    config = DemoConfig(per_room=5)
    demos = load_demonstrations(worlds, config, root=tmp_path)
    key = demos_key(worlds, config)
    path = demos_path(key, tmp_path)
    assert path.exists()
    back = Demonstrations(**load_npz(path, key))
    for f in dataclasses.fields(Demonstrations):
        np.testing.assert_array_equal(getattr(back, f.name), getattr(demos, f.name))
    assert demos_key(worlds, DemoConfig(per_room=6)) != key
    assert demos_key(worlds[::-1], config) != key
    with pytest.raises(CacheError, match="stale"):
        load_npz(path, demos_key(worlds, DemoConfig(per_room=6)))
    again = load_demonstrations(worlds, config, root=tmp_path)
    np.testing.assert_array_equal(again.actions, demos.actions)


def test_split_holds_out_whole_trajectories(worlds):
    demos = make_demonstrations(worlds, DemoConfig(per_room=20))
    kept, held = demos.split(0.25, seed=1)
    assert len(kept) == 30 and len(held) == 10
    assert kept.num_steps + held.num_steps == demos.num_steps
    check_demonstrations(kept, worlds)
    check_demonstrations(held, worlds)


def test_expert_actions_are_the_first_steps_of_shortest_paths_to_the_nearest_band(worlds):
    world = worlds[0]
    graph, band = nav_graph(world.room), world.targets()
    inside = int(band[0])
    assert np.flatnonzero(expert_actions(world, inside)).tolist() == [STOP]  # in the band: STOP alone
    outside = [v for v in range(0, world.num_viewpoints, 37) if v not in set(band.tolist())][:6]
    for v in outside:
        allowed = expert_actions(world, v)
        d = graph.viewpoint_distance(np.full(len(band), v), band)
        nearest = band[d == d.min()]
        assert not allowed[STOP] and allowed.any()
        for a in np.flatnonzero(allowed):  # each allowed action is one step nearer the band
            assert graph.viewpoint_distance(np.full(len(band), world.transitions[v, a]), band).min() == d.min() - 1
        assert allowed[graph.shortest_actions(v, int(nearest[0]))[0]]  # the demonstrations' own first step


def test_best_agreement_of_a_policy_that_sees_only_labels():
    # two starts look alike ("a") but want different actions: one of them must be missed
    allowed = np.array([[True, False], [False, True], [True, True]])
    assert best_agreement(["a", "a", "b"], allowed) == pytest.approx(2 / 3)
    assert best_agreement(["a", "c", "b"], allowed) == 1.0  # told apart, every start can be right
    with pytest.raises(ValueError, match="labels"):
        best_agreement(["a"], allowed)
