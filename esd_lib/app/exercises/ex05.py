"""The exercises of notebook 05, REINFORCE: each a judge registered with its hints."""
from __future__ import annotations

import copy
import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.episodes import Episodes, run_episodes
from esd_lib.agent.policy import ObservationBank, load_policy
from esd_lib.app.exercises_registry import as_float, close_to, exercise
from esd_lib.core.runtime import seed_everything, torch_threads
from esd_lib.paper import T
from esd_lib.train.rl import episode_returns, reinforce_loss, train_rl


def hand_episode(scores, steps: int):
    """An :class:`~esd_lib.agent.episodes.Episodes` of one episode with the given visited scores
    (s_0 .. s_steps; the STOP step repeats the last), for :func:`esd_lib.train.rl.episode_returns`."""
    s = np.full((1, T + 1), np.nan, dtype=np.float32)
    s[0, :len(scores)] = scores
    mask = np.zeros((1, T), dtype=bool)
    mask[0, :steps] = True
    zeros = torch.zeros(1, T)
    one = np.zeros(1, dtype=np.int64)
    return Episodes(world_index=one, start=one, viewpoints=np.full((1, T + 1), -1), actions=np.full((1, T), -1),
                    step_mask=mask, scores=s, nos=one + steps - 1, stopped=np.ones(1, bool),
                    sol=s[0, steps:steps + 1], s_max=np.ones(1, np.float32), log_probs=zeros, entropies=zeros)


@exercise("05.1", "the update at which the paper recipe's selection score peaks in the budget study",
          "budget['recipes']['IL+RL, paper recipe (SGD 1e-3)']: its val_update at the max of val_SoL/s_max")
def _05_1(answer, budget, updates):
    row = budget["recipes"]["IL+RL, paper recipe (SGD 1e-3)"]
    best = int(row["val_update"][int(np.argmax(row["val_SoL/s_max"]))])
    if int(answer) == best:
        return True, (f"update {best} (this run: rl.updates={updates}); the curve moves at most "
                      f"{max(row['val_SoL/s_max']) - min(row['val_SoL/s_max']):.3f} over {row['updates']} updates")
    return False, f"update {answer} is not where the paper recipe's selection curve peaks"


@exercise("05.2", "the returns G_t of the hand episode (scores 0.5, 0.7, 0.9, STOP) with rho = 0.05",
          "a step's reward is the score it gains minus rho, and G_t sums the rewards from step t on, each further "
          "step discounted by beta once more: the notebook's first code cell computes this for the paper's rho",
          "returns_of([0.5, 0.7, 0.9, 0.9], 0.05, beta) from the notebook's first code cell")
def _05_2(answer, beta, rho=0.05):
    _, g = episode_returns(hand_episode([0.5, 0.7, 0.9, 0.9], 3), rho, beta)
    kit = g[0, :3].numpy()
    if close_to(answer, kit, 1e-5):
        return True, (f"G = {np.round(kit, 4).tolist()}: each step now costs {rho}, so a move is worth taking only "
                      f"for a score gain above {rho} (fewer steps, lower NoS)")
    return False, f"not the library's returns {np.round(kit, 4).tolist()}"


@exercise("05.3", "a 5-step episode of your own: (scores s_0..s_5 with STOP last, its undiscounted return)",
          "the return telescopes: s_5 - s_0 - 5 rho; the STOP step repeats the last score")
def _05_3(answer, rho):
    scores, total = answer
    scores = [float(x) for x in scores]
    if len(scores) != 6:
        return False, f"a 5-step episode visits 6 viewpoints' scores (s_0..s_5), not {len(scores)}"
    r, _ = episode_returns(hand_episode(scores, 5), rho, 1.0)
    kit = float(r[0, :5].sum())
    if abs(as_float(total) - kit) < 1e-5 and abs(kit - (scores[-1] - scores[0] - 5 * rho)) < 1e-5:
        return True, (f"sum of rewards {kit:.4f} = s_5 - s_0 - 5 rho = {scores[-1]:.2f} - {scores[0]:.2f} "
                      f"- {5 * rho:.2f}")
    return False, f"the library's rewards sum to {kit:.4f}, you said {as_float(total):.4f}"


def library_rl_update(init, worlds, starts, config):
    """(history, state_dict) after one REINFORCE update by :func:`esd_lib.train.rl.train_rl` from
    checkpoint ``init`` (no validation), in a temporary run folder: what :func:`replay_rl_update` with
    the kit's per-step baseline must give (tests/test_exercises.py checks it)."""
    cfg = dataclasses.replace(config, updates=1, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        net, history = train_rl(worlds, starts, [], [], cfg, run_dir=Path(tmp) / "rl", init=init)
    return history, copy.deepcopy(net.state_dict())


def replay_rl_update(init, worlds, starts, config, update_fn, baseline=None):
    """One REINFORCE update from ``init`` replayed outside the library: the episodes train_rl draws at
    update 0, then ``update_fn(ep, returns, baseline, config) -> (loss, new baseline)``, SGD/Adam step.
    ``baseline`` is what ``update_fn`` is given (None: the kit's b_t = 0 of a first update, (T,)).
    Returns (loss, new baseline, state_dict)."""
    with torch_threads(config.threads):
        seed_everything(config.seed)
        net = load_policy(init, device="cpu").train()
        opt = (torch.optim.SGD(net.parameters(), lr=config.lr) if config.optimizer == "sgd"
               else torch.optim.Adam(net.parameters(), lr=config.lr))
        bank = ObservationBank(worlds, net.config.variant, net.config.image_size, net.device)
        rng = np.random.default_rng([config.seed, 0])
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
        picked = starts[rng.integers(len(starts), size=config.episodes_per_update)]
        ep = run_episodes(net, worlds, picked, greedy=False, seed=int(rng.integers(2**31)), device=net.device,
                          batch=len(picked), train=True, observations=bank)
        _, returns = episode_returns(ep, config.rho, config.beta)
        loss, baseline = update_fn(ep, returns, torch.zeros(T) if baseline is None else baseline, config)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip:
            torch.nn.utils.clip_grad_norm_(net.parameters(), config.grad_clip)
        opt.step()
    return float(loss.detach()), baseline, net.state_dict()


#: The paper's b the 05.4 check starts from: not 0, where every baseline leaves the same loss and the
#: weights after the step would test nothing of it; as if earlier updates had moved it.
PAPER_B0 = 0.1


def paper_baseline_update(ep, returns, baseline, config):
    """The answer key of exercise 05.4: one REINFORCE update with the paper's baseline, "the
    moving average of the reward", one number b for every step (the kit keeps one b_t per step).

    loss = -(1/N) sum over the steps taken of (G_t - b) log pi(a_t) (minus entropy_coef times the
    mean entropy per episode, as the kit's), then b <- d b + (1 - d) mean of G_t over all the steps
    taken, d = config.baseline_decay. Returns (loss, new b as a 0-d tensor)."""
    mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
    b = torch.as_tensor(baseline, dtype=torch.float32).reshape(())
    loss = reinforce_loss(ep, returns, b.expand(returns.shape[1]), config.entropy_coef)
    mean_g = (returns * mask).sum() / mask.sum().clamp(min=1)
    return loss, config.baseline_decay * b + (1 - config.baseline_decay) * mean_g


def as_scalar(baseline) -> np.ndarray:
    """A returned baseline as a float64 array (a 0-d tensor, a float, or whatever shape it has)."""
    if isinstance(baseline, torch.Tensor):
        baseline = baseline.detach().cpu()
    return np.asarray(baseline, dtype=np.float64)


@exercise("05.4", "one REINFORCE update with the paper's baseline: update(ep, returns, baseline, config) -> "
          "(loss, new baseline), b one number for every step",
          "the written-out update keeps one b_t per step; here the baseline you are given, and the one you "
          "return, is a single number (a 0-d tensor): the same b is subtracted from every G_t, and it moves "
          "toward one mean taken over all the steps of all the episodes",
          "the loss is the written-out one with b in place of b_t; the new b is d b + (1 - d) times the mean "
          "of G_t over the steps taken (the step mask's True entries), d = config.baseline_decay",
          "mask = torch.as_tensor(ep.step_mask, dtype=torch.float32); loss = -((returns - baseline).detach() "
          "* ep.log_probs * mask).sum() / len(ep) (minus config.entropy_coef * (ep.entropies * mask).sum() / "
          "len(ep)); new = config.baseline_decay * baseline + (1 - config.baseline_decay) * (returns * "
          "mask).sum() / mask.sum()")
def _05_4(answer, init, worlds, starts, config):
    b0 = torch.tensor(PAPER_B0)
    _, key_b, key_state = replay_rl_update(init, worlds, starts, config, paper_baseline_update, b0.clone())
    try:
        _, baseline, state = replay_rl_update(init, worlds, starts, config, answer, b0.clone())
    except Exception as e:  # most often a per-step baseline's indexing of the 0-d b
        return False, (f"your update raised {type(e).__name__}: {e} (it is given b = {PAPER_B0}, one number "
                       f"as a 0-d tensor, not a b_t per step)")
    b, key = as_scalar(baseline), float(key_b)
    if b.size != 1:
        return False, (f"your new baseline holds {b.size} numbers, a b_t per step (the kit's); the paper's is "
                       f"one b for every step")
    if abs(float(b) - key) > 1e-5:
        return False, (f"new baseline: yours {float(b):.5f}, the paper's moving average {key:.5f} (from "
                       f"b = {PAPER_B0}, toward the mean G_t over all the steps taken)")
    off = max(float((state[k].float() - key_state[k].float()).abs().max()) for k in key_state)
    if off > 1e-6:  # the same episodes and arithmetic: only the order of sums may differ (b = 0.1 moves them ~5e-5)
        return False, (f"the new baseline is right, but the weights after your update differ from the key's "
                       f"by up to {off:.2e}: the loss subtracts the one b (here {PAPER_B0}) from every G_t")
    mean_g = (key - config.baseline_decay * PAPER_B0) / (1 - config.baseline_decay)
    return True, (f"the weights of the paper-baseline update (max difference {off:.1e}) and its new "
                  f"b = {key:.4f}, from b = {PAPER_B0} toward the mean return over all the steps taken, "
                  f"{mean_g:+.4f}")
