"""Rollouts: oracle, random baseline, learned policy; batching, seeding, gradients."""
import numpy as np
import pytest
import torch

from esd_lib.agent.actions import STOP
from esd_lib.agent.episodes import OraclePolicy, RandomPolicy, all_starts, random_baseline, run_episodes
from esd_lib.agent.navigation import nav_graph
from esd_lib.agent.policy import NavPolicy
from esd_lib.config import PolicyConfig
from esd_lib.core.runtime import seed_everything


@pytest.fixture(scope="module")
def worlds(stand_in_pair):
    return stand_in_pair


@pytest.fixture(scope="module")
def starts(worlds):
    return all_starts(worlds, "train")[::3]


def roaming_net():
    """An untrained net that rarely stops, so greedy episodes actually move."""
    seed_everything(0)
    net = NavPolicy(PolicyConfig(image_size=16, hidden=32))
    with torch.no_grad():
        net.head.bias[STOP] = -10.0
    return net


def check_feasible(ep, worlds):
    for i in range(len(ep)):
        w = worlds[ep.world_index[i]]
        traj = ep.trajectory(i)
        assert len(traj) == ep.nos[i] + 1 and traj[0] == ep.start[i]
        acts = ep.actions[i][ep.step_mask[i]]
        for t, a in enumerate(acts):
            nxt = w.transitions[traj[t], a]
            assert nxt >= 0, "an unavailable action was taken"
            if a != STOP:
                assert traj[t + 1] == nxt
        assert (acts[-1] == STOP) == ep.stopped[i] and (STOP not in acts[:-1])
        assert ep.sol[i] == w.score[traj[-1]] and ep.scores[i][len(traj) - 1] == ep.sol[i]


def test_oracle_reaches_the_best_viewpoint_in_the_fewest_steps(worlds, starts):
    ep = run_episodes(OraclePolicy(), worlds, starts, T=40)
    check_feasible(ep, worlds)
    for i in range(len(ep)):
        w = worlds[ep.world_index[i]]
        assert ep.nos[i] == nav_graph(w.room).viewpoint_distance(ep.start[i], w.best)
    np.testing.assert_array_equal(ep.sol, ep.s_max)
    assert ep.summary()["SoL/s_max"] == pytest.approx(1.0) and ep.stopped.all()


def test_random_policy_is_plausible_and_seeded(worlds, starts):
    ep = random_baseline(worlds, starts, T=40, seed=0)
    check_feasible(ep, worlds)
    s = ep.summary()
    # STOP has probability 1/|A_t| per step: most episodes walk 20-40 steps (paper: NoS 26.78)
    assert 15 < s["NoS"] < 40 and 0.2 < s["stopped"] < 0.95
    assert 0 < s["SoL/s_max"] < 0.8
    again = random_baseline(worlds, starts, T=40, seed=0)
    np.testing.assert_array_equal(ep.viewpoints, again.viewpoints)
    other = random_baseline(worlds, starts, T=40, seed=1)
    assert not np.array_equal(ep.viewpoints, other.viewpoints)
    # log-probs are those of a uniform choice among the available actions
    w = worlds[ep.world_index[0]]
    n_avail = (w.transitions[ep.start[0]] >= 0).sum()
    assert float(ep.log_probs[0, 0]) == pytest.approx(-np.log(n_avail), abs=1e-5)


def test_batched_greedy_equals_one_by_one(worlds, starts):
    net = roaming_net()
    few = starts[::6]
    batched = run_episodes(net, worlds, few, T=12, batch=64)
    assert batched.nos.mean() > 3, "the episodes should move"
    check_feasible(batched, worlds)
    for i, s in enumerate(few):
        one = run_episodes(net, worlds, [s], T=12, batch=1)
        np.testing.assert_array_equal(one.viewpoints[0], batched.viewpoints[i])
        np.testing.assert_array_equal(one.actions[0], batched.actions[i])
        torch.testing.assert_close(one.log_probs[0], batched.log_probs[i], rtol=1e-4, atol=1e-5)


def test_train_flag_keeps_gradients_and_mode(worlds, starts):
    net = roaming_net().train()
    ep = run_episodes(net, worlds, starts[:8], T=5, greedy=False, seed=3, train=True)
    assert net.training, "run_episodes restores the train mode"
    assert ep.log_probs.requires_grad and ep.entropies.requires_grad
    (-(ep.log_probs.sum()) - ep.entropies.sum()).backward()
    assert net.head.weight.grad is not None and net.cnn.stem[0].weight.grad.abs().sum() > 0
    assert (ep.log_probs[torch.from_numpy(~ep.step_mask)] == 0).all()
    with torch.no_grad():
        plain = run_episodes(net, worlds, starts[:8], T=5, greedy=False, seed=3)
    assert not plain.log_probs.requires_grad
    np.testing.assert_array_equal(plain.actions, ep.actions)


def test_random_policy_greedy_stops_at_once(worlds, starts):
    ep = run_episodes(RandomPolicy(), worlds, starts[:5], T=40, greedy=True)
    assert (ep.nos == 0).all(), "greedy over equal logits takes the first action, STOP"
