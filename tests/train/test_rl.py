"""REINFORCE: the paper's rewards and returns, a run that learns, and resumable checkpoints."""
import dataclasses

import numpy as np
import pytest
import torch

from esd_lib.agent.episodes import all_starts, run_episodes
from esd_lib.agent.policy import NavPolicy
from esd_lib.config import PolicyConfig, RLConfig
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.train.rl import DIAGNOSTICS, episode_returns, reinforce_loss, train_rl, update_diagnostics

from worlds import stand_in_world

SMALL = PolicyConfig(image_size=16)  # a from-scratch policy on the 16 px stand-in renders

@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world("FloorPlan401", size=16), stand_in_world("FloorPlan402", size=16)]


def _episodes(worlds, n=24, seed=0):
    torch.manual_seed(0)
    net = NavPolicy(PolicyConfig(image_size=16))
    starts = all_starts(worlds, "train")[np.random.default_rng(seed).integers(0, 500, n)]
    return net, run_episodes(net, worlds, starts, T=40, greedy=False, seed=seed, train=True)


def test_undiscounted_returns_telescope_to_the_papers_progress(worlds):
    _, ep = _episodes(worlds)
    r, g = episode_returns(ep, rho=0.01, beta=1.0)
    steps = ep.step_mask.sum(1)
    first, last = ep.scores[:, 0], ep.sol
    np.testing.assert_allclose(r.sum(1).numpy(), last - first - 0.01 * steps, atol=1e-5)
    np.testing.assert_allclose(g[:, 0].numpy(), r.sum(1).numpy(), atol=1e-5)
    assert torch.all(g[~torch.as_tensor(ep.step_mask)] == 0)


def test_stop_costs_rho(worlds):
    _, ep = _episodes(worlds)
    r, _ = episode_returns(ep, rho=0.01, beta=0.99)
    stopped = np.nonzero(ep.stopped)[0]
    assert len(stopped)
    for i in stopped:
        assert r[i, ep.nos[i]].item() == pytest.approx(-0.01)


def test_loss_has_gradients(worlds):
    net, ep = _episodes(worlds)
    _, g = episode_returns(ep, 0.01, 0.99)
    loss = reinforce_loss(ep, g, torch.zeros(40), entropy_coef=0.01)
    loss.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())


def test_rl_raises_the_return_of_a_random_start_policy(worlds, tmp_path):
    starts = all_starts(worlds, "train")
    cfg = RLConfig(updates=30, episodes_per_update=48, lr=3e-3, optimizer="adam",
                   val_every=10, progress=False, entropy_coef=0.0)
    net, hist = train_rl(worlds, starts, worlds, starts[::40], cfg, run_dir=tmp_path / "rl", policy=SMALL)
    early, late = np.mean(hist["mean_return"][:5]), np.mean(hist["mean_return"][-5:])
    # measured: early -0.176, late -0.030; a margin of a third of that gap still fails a run that learns nothing
    assert late > early + 0.05, (early, late)
    assert (tmp_path / "rl" / "last.pt").exists() and (tmp_path / "rl" / "best.pt").exists()
    for k in DIAGNOSTICS:  # every update records its diagnostics
        assert len(hist[k]) == cfg.updates, k
    assert all(g > 0 for g in hist["grad_norm"]) and all(c > 0 for c in hist["param_change"])
    assert all(0 < p <= 1 for p in hist["p_greedy"]) and all(0 <= e <= np.log(72) for e in hist["entropy"])


def test_resumed_run_equals_uninterrupted(worlds, tmp_path):
    starts = all_starts(worlds, "train")
    cfg = RLConfig(updates=6, episodes_per_update=8, val_every=3, progress=False)
    _, full = train_rl(worlds, starts, worlds, starts[::80], cfg, run_dir=tmp_path / "a", policy=SMALL)
    train_rl(worlds, starts, worlds, starts[::80], dataclasses.replace(cfg, updates=3), run_dir=tmp_path / "b",
             policy=SMALL)
    _, resumed = train_rl(worlds, starts, worlds, starts[::80], cfg, run_dir=tmp_path / "b", policy=SMALL)
    np.testing.assert_allclose(resumed["mean_return"], full["mean_return"], rtol=1e-5)
    with pytest.warns(UserWarning, match="stale"):
        _, fresh = train_rl(worlds, starts, worlds, starts[::80], dataclasses.replace(cfg, lr=0.5),
                            run_dir=tmp_path / "b", policy=SMALL)
    assert fresh["update"] == list(range(1, cfg.updates + 1))


def test_selection_never_returns_the_initial_policy(worlds, tmp_path):
    """best.pt is a fine-tuned policy even when every update validates worse than update 0."""
    starts = all_starts(worlds, "train")
    # SGD at a huge rate wrecks the policy at once: update 0 validates best, but may not be chosen
    cfg = RLConfig(updates=4, episodes_per_update=8, lr=50.0, val_every=2, progress=False)
    _, hist = train_rl(worlds, starts, worlds, starts[::40], cfg, run_dir=tmp_path / "rl", policy=SMALL)
    assert hist["val_update"] == [0, 2, 4]
    _, meta = load_checkpoint(tmp_path / "rl" / "best.pt")
    chosen = meta["update"]
    assert chosen in (2, 4)
    scores = dict(zip(hist["val_update"], hist["val_SoL/s_max"]))
    assert meta["best"] == max(scores[2], scores[4])


def test_policy_shift_is_zero_for_the_same_policy_and_positive_after_training(worlds, tmp_path):
    from esd_lib.core.runtime import seed_everything
    from esd_lib.train.rl import policy_shift

    starts = all_starts(worlds, "train")
    cfg = RLConfig(updates=4, episodes_per_update=16, lr=3e-3, optimizer="adam", val_every=2,
                   progress=False, seed=0)
    seed_everything(cfg.seed)  # what train_rl does before it builds a policy from scratch
    initial = NavPolicy(SMALL)
    same = policy_shift(initial, initial, worlds, starts[::50])
    assert same["kl_first_action"] == pytest.approx(0.0, abs=1e-7) and same["greedy_first_action_changed"] == 0.0
    trained, _ = train_rl(worlds, starts, worlds, starts[::40], cfg, run_dir=tmp_path / "rl", policy=SMALL)
    moved = policy_shift(initial, trained, worlds, starts[::50])
    assert moved["kl_first_action"] > 1e-4 and moved["starts"] == len(starts[::50])
    assert 0.0 <= moved["greedy_first_action_changed"] <= 1.0


def test_update_diagnostics_on_hand_made_episodes(worlds):
    _, ep = _episodes(worlds, n=3)
    ep.nos[:] = [0, 2, 0]  # two episodes stop at once, one walks
    returns = torch.tensor([[1.0, 0.0], [0.5, 0.2], [3.0, 0.0]])
    d = update_diagnostics(ep, returns, {"grad_norm": 2.0, "param_change": 0.1})
    assert d["stop_at_once"] == pytest.approx(2 / 3)
    assert d["return_stopped_at_once"] == pytest.approx(2.0) and d["return_walked"] == pytest.approx(0.5)
    assert d["grad_norm"] == 2.0 and d["param_change"] == 0.1
    taken = ep.step_mask
    assert d["entropy"] == pytest.approx(float(ep.entropies.detach().numpy()[taken].mean()))
    assert d["p_greedy"] == pytest.approx(float(np.nanmean(ep.greedy_probs)))
    assert np.isnan(ep.greedy_probs[~taken]).all() and (ep.greedy_probs[taken] > 1 / 73).all()
