"""REINFORCE fine-tuning: the paper's policy gradient on the score the agent ends at.

policy (from IL, or from scratch) -> **RL** -> a fine-tuned policy. The paper's progress and reward:

    p_t = score(I_t) - rho * t,     r_t = p_t - p_{t-1},     rho = 0.01

and REINFORCE with discounted returns G_t = sum_k beta^(k-t) r_k (beta = 0.99, T = 40) minus a
moving-average baseline b_t:

    loss = - 1/N sum_episodes sum_t (G_t - b_t) log pi(a_t | history)      (SGD, lr 1e-3)

The STOP step leaves the agent where it is, so its reward is -rho. ``RLConfig()`` is the paper's
recipe; ``entropy_coef``, ``optimizer`` and ``episodes_per_update`` are the options the literature
suggests when that recipe barely moves a policy (an entropy bonus, Adam, more episodes).

Runs are resumable like IL runs (a stale checkpoint is replaced): ``run_dir/last.pt`` after every
validation, ``run_dir/best.pt`` with the best validation SoL / s_max among updates >= 1 (update 0,
the initial policy, is validated and reported but never chosen); update u samples its episodes
with seed (seed, u), so a resumed run draws exactly what an uninterrupted one would.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.demonstrations import world_fingerprint
from esd_lib.agent.episodes import Episodes, run_episodes
from esd_lib.agent.policy import START_ACTION, NavPolicy, ObservationBank, shared_bank
from esd_lib.agent.world import step_reward
from esd_lib.config import PolicyConfig, RLConfig
from esd_lib.core.cache import file_sha256
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.core.fitting import TrainingRun, fit, optimizer_step
from esd_lib.core.runtime import default_device, release_free_memory, seed_everything, torch_threads
from esd_lib.paper import T as HORIZON

RL_FORMAT = 2  # 2: best.pt is chosen among updates >= 1 only
#: What each update records of itself beyond its returns (``history`` keys): the gradient's norm
#: before clipping, the norm of the parameters' step, the policy's mean entropy over the steps taken
#: and the mean probability of its most likely action (1: sampling is greedy).
DIAGNOSTICS = ("grad_norm", "param_change", "entropy", "p_greedy", "stop_at_once", "return_stopped_at_once",
               "return_walked")


def update_diagnostics(ep: Episodes, returns: torch.Tensor, step: dict) -> dict[str, float]:
    """What one update's episodes ``ep`` (N of them; ``returns`` (N, T)) and optimiser ``step``
    (:func:`~esd_lib.core.fitting.optimizer_step`'s diagnostics) say: :data:`DIAGNOSTICS`, plus the
    share of episodes that STOP at once and the mean G_0 of those and of the others (nan if none):
    when stopping at once earns more than walking, the gradient teaches the policy to stop."""
    taken = ep.step_mask
    g0, at_once = returns[:, 0].detach().cpu().numpy(), ep.nos == 0
    return {"grad_norm": step["grad_norm"], "param_change": step["param_change"],
            "entropy": float(ep.entropies.detach().cpu().numpy()[taken].mean()) if taken.any() else 0.0,
            "p_greedy": float(np.nanmean(ep.greedy_probs)) if taken.any() else 1.0,
            "stop_at_once": float(at_once.mean()),
            "return_stopped_at_once": float(g0[at_once].mean()) if at_once.any() else float("nan"),
            "return_walked": float(g0[~at_once].mean()) if (~at_once).any() else float("nan")}


def literature_recipe(config: RLConfig) -> RLConfig:
    """The options beyond the paper's recipe that fine-tune a policy where SGD 1e-3 barely moves it
    (``benchmarks/bench_rl_budget.py`` measures both): Adam 1e-4 and an entropy bonus of 0.01,
    everything else (budget, episodes, baseline) as in ``config``. The "entropy + Adam" row."""
    return dataclasses.replace(config, optimizer="adam", lr=1e-4, entropy_coef=0.01)


def episode_returns(ep: Episodes, rho: float, beta: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Rewards r_t and discounted returns G_t of a batch of episodes, both float32 (N, T).

    r_t = (score after step t - rho (t + 1)) - (score before - rho t); the STOP step stays put,
    so its reward is -rho. Steps after the end are 0.
    """
    s = ep.scores.astype(np.float64)  # nan after an episode's last viewpoint
    before = s[:, :-1]
    after = np.where(np.isnan(s[:, 1:]), before, s[:, 1:])  # STOP: same viewpoint
    r = np.where(ep.step_mask, step_reward(before, after, rho), 0.0)
    g = np.zeros_like(r)
    running = np.zeros(len(r))
    for t in range(r.shape[1] - 1, -1, -1):
        running = r[:, t] + beta * running * ep.step_mask[:, t]
        g[:, t] = running
    return torch.as_tensor(r, dtype=torch.float32), torch.as_tensor(g * ep.step_mask, dtype=torch.float32)


def reinforce_loss(ep: Episodes, returns: torch.Tensor, baseline: torch.Tensor, entropy_coef: float) -> torch.Tensor:
    """-(1/N) sum (G_t - b_t) log pi(a_t) - entropy_coef (1/N) sum H_t over the steps taken."""
    mask = torch.as_tensor(ep.step_mask, dtype=torch.float32, device=ep.log_probs.device)
    adv = (returns.to(mask.device) - baseline.to(mask.device)[None, :]) * mask
    n = len(ep)
    loss = -(adv.detach() * ep.log_probs * mask).sum() / n
    if entropy_coef:
        loss = loss - entropy_coef * (ep.entropies * mask).sum() / n
    return loss


def first_action_log_probs(net: NavPolicy, worlds, starts, observations: ObservationBank | None = None,
                           batch: int = 512) -> torch.Tensor:
    """log pi(a_0 | s_0), float32 (N, 72), of ``net`` at the first step from each start (N, 2)
    (world index, viewpoint); unavailable actions get log-probability -inf."""
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    bank = observations or ObservationBank(worlds, net.config.variant, net.config.image_size, net.device)
    table = bank.transitions
    out = []
    was_training = net.training
    net.eval()
    try:
        with torch.no_grad():
            for lo in range(0, len(starts), batch):
                wi, v = starts[lo:lo + batch, 0], starts[lo:lo + batch, 1]
                mask = torch.from_numpy(table[bank.keys(wi, v)] >= 0).to(net.device)
                prev = torch.full((len(wi),), START_ACTION, dtype=torch.long, device=net.device)
                logits, _ = net.step(bank(wi, v), mask, prev)
                out.append(torch.log_softmax(logits.masked_fill(~mask, -float("inf")), -1).float().cpu())
    finally:
        net.train(was_training)
    return torch.cat(out)


def policy_shift(before: NavPolicy, after: NavPolicy, worlds, starts) -> dict[str, float]:
    """How far fine-tuning moved a policy at t = 0 over ``starts``: the mean KL(before || after)
    of the first action's distribution (nats) and the share of starts whose greedy first action
    changed, so that "REINFORCE changed nothing" is a measured statement."""
    bank = ObservationBank(worlds, before.config.variant, before.config.image_size, before.device)
    p = first_action_log_probs(before, worlds, starts, bank)
    q = first_action_log_probs(after, worlds, starts, bank if after.config.variant == before.config.variant
                               and after.config.image_size == before.config.image_size else None)
    avail = torch.isfinite(p)
    kl = torch.where(avail, p.exp() * (p - q), torch.zeros_like(p)).sum(-1)
    return {"kl_first_action": float(kl.mean()), "greedy_first_action_changed": float(
        (p.argmax(-1) != q.argmax(-1)).float().mean()), "starts": len(p)}


def train_rl(train_worlds, train_starts, val_worlds, val_starts, config: RLConfig = RLConfig(),
             run_dir: Path | str = "runs/rl", init: Path | str | None = None,
             policy: PolicyConfig = PolicyConfig()) -> tuple[NavPolicy, dict]:
    """Fine-tune ``init`` (an IL checkpoint; None = a new network ``policy``, from scratch) with REINFORCE.

    ``train_starts`` / ``val_starts`` are (N, 2) (world index, viewpoint). Returns the last policy
    and the history: per update ``mean_return``, ``mean_SoL``, ``mean_NoS``, ``baseline`` (mean b_t)
    and, every ``val_every`` updates, ``val_SoL``, ``val_SoL/s_max`` and ``val_NoS``.
    """
    try:
        with torch_threads(config.threads):
            return _train_rl(train_worlds, train_starts, val_worlds, val_starts, config, Path(run_dir), init, policy)
    finally:
        release_free_memory()  # the run's observation bank is gone: hand its pages back before the next run


def _train_rl(train_worlds, train_starts, val_worlds, val_starts, config, run_dir, init, policy):
    device = default_device(config.device)
    seed_everything(config.seed)
    if init is not None:
        state, meta = load_checkpoint(init)
        net = NavPolicy(PolicyConfig.from_dict(meta["policy_config"]))
        net.load_state_dict(state["model"])
    else:
        net = NavPolicy(policy)
    net.to(device)
    opt = (torch.optim.SGD(net.parameters(), lr=config.lr) if config.optimizer == "sgd"
           else torch.optim.Adam(net.parameters(), lr=config.lr))
    run_key = {"format": RL_FORMAT, "config": config.run_key(), "init": file_sha256(init)[:16] if init else None,
               "policy": net.config.to_dict(),
               "worlds": [world_fingerprint(w) for w in train_worlds],
               "inputs": sorted({w.segmentation_source for w in [*train_worlds, *val_worlds]}),
               "rooms": [w.room_id for w in train_worlds]}
    run = TrainingRun(run_dir, run_key, net, opt, device, unit="update", meta={
        "format": RL_FORMAT, "rl_config": dataclasses.asdict(config), "policy_config": net.config.to_dict()})
    history = {k: [] for k in ("update", "mean_return", "mean_SoL", "mean_NoS", "baseline", "val_update",
                               "val_SoL", "val_SoL/s_max", "val_NoS", "seconds", *DIAGNOSTICS)}
    resumed = run.resume(config.updates, history)
    if resumed.done >= config.updates:
        return net.eval(), resumed.history
    # the moving-average baseline b_t per time step, carried across updates (and checkpoints)
    baseline = (torch.zeros(HORIZON) if resumed.meta is None
                else torch.tensor(resumed.meta["baseline"], dtype=torch.float32))
    train_starts = np.asarray(train_starts, dtype=np.int64).reshape(-1, 2)
    val_starts = np.asarray(val_starts, dtype=np.int64).reshape(-1, 2)
    bank = ObservationBank(train_worlds, net.config.variant, net.config.image_size, device)
    val_bank = shared_bank(bank, val_worlds, net.config.variant, net.config.image_size, device) if val_worlds else None

    def one_update(u: int, tick, history: dict) -> None:
        nonlocal baseline
        t0 = time.perf_counter()
        rng = np.random.default_rng([config.seed, u])
        starts = train_starts[rng.integers(len(train_starts), size=config.episodes_per_update)]
        ep = run_episodes(net, train_worlds, starts, greedy=False, seed=int(rng.integers(2**31)),
                          device=device, batch=len(starts), train=True, observations=bank)
        _, returns = episode_returns(ep, config.rho, config.beta)
        step = {}
        optimizer_step(net, opt, reinforce_loss(ep, returns, baseline, config.entropy_coef), config.grad_clip, step)
        # moving-average baseline per time step, over the episodes still running at t
        mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
        alive = mask.sum(0)
        mean_g = torch.where(alive > 0, (returns * mask).sum(0) / alive.clamp(min=1), baseline)
        baseline = config.baseline_decay * baseline + (1 - config.baseline_decay) * mean_g
        history["update"].append(u + 1)
        history["mean_return"].append(float(returns[:, 0].mean()))
        history["mean_SoL"].append(float(ep.sol.mean()))
        history["mean_NoS"].append(float(ep.nos.mean()))
        history["baseline"].append(float(baseline[0]))
        history["seconds"].append(time.perf_counter() - t0)
        for k, x in update_diagnostics(ep, returns, step).items():
            history[k].append(x)
        tick(ret=f"{history['mean_return'][-1]:.3f}", SoL=f"{history['mean_SoL'][-1]:.3f}")

    def select_score(update: int, history: dict) -> float | None:
        """Greedy SoL / s_max from the validation starts every ``val_every`` updates and after the
        last; update 0 (the initial policy) is recorded but never selected."""
        due = update % config.val_every == 0 or update == config.updates
        if not (due and val_worlds and len(val_starts)):
            return None
        s = run_episodes(net, val_worlds, val_starts, greedy=True, observations=val_bank).summary()
        for k, x in (("val_update", update), ("val_SoL", s["SoL"]), ("val_SoL/s_max", s["SoL/s_max"]),
                     ("val_NoS", s["NoS"])):
            history[k].append(x)
        return s["SoL/s_max"] if update >= 1 else None

    history = fit(run, config.updates, resumed, one_update, select_score, desc="REINFORCE",
                  progress=config.progress, score_start=True, extra=lambda: {"baseline": baseline.tolist()})
    return net, history
