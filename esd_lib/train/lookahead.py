"""Training the look-ahead network of :mod:`esd_lib.agent.lookahead` by regression.

worlds -> **look-ahead regression** -> a checkpoint -> episodes. Every view I of the train rooms is
an example; its 8 targets are the scores of the views one step forward, then facing h', where
the step is free (:func:`~esd_lib.agent.lookahead.lookahead_targets`). The loss over a batch B is
the mean squared error over the valid targets:

    L = sum_{I in B} sum_{h'} valid(I, h') (f(I)[h'] - score_ahead(I)[h'])^2 / sum valid

Runs are resumable as IL's are (``run_dir/last.pt`` after every epoch, a finished run just loads);
``run_dir/best.pt`` keeps the network whose agent reaches the best SoL / s_max on the validation
starts passed in (the notebooks pass the train rooms' held-out "select" starts).
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.lookahead import LookaheadNet, LookaheadPolicy, lookahead_targets
from esd_lib.agent.policy import ObservationBank
from esd_lib.config import LookaheadConfig, PolicyConfig
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.core.fitting import TrainingRun, fit, optimizer_step
from esd_lib.core.runtime import default_device, release_free_memory, seed_everything, torch_threads
from esd_lib.paper import T as HORIZON

CHECKPOINT_FORMAT = 1


def network_config(config: LookaheadConfig, policy: PolicyConfig = PolicyConfig()) -> PolicyConfig:
    """The encoder settings of the network a run trains: the run's policy architecture with the
    look-ahead's input."""
    return dataclasses.replace(policy, variant=config.variant)


def masked_mse(pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of (pred - target)^2 over the valid entries; all (B, 8)."""
    err = (pred - target) ** 2 * valid
    return err.sum() / valid.sum().clamp(min=1)


def agent_sol(net: LookaheadNet, worlds, starts, margin: float) -> float:
    """Mean SoL / s_max of the look-ahead agent from ``starts`` (N, 2) (world index, viewpoint)."""
    if len(starts) == 0:
        return float("nan")
    return run_episodes(LookaheadPolicy(net, margin), worlds, starts, T=HORIZON).summary()["SoL/s_max"]


def train_lookahead(train_worlds, val_worlds, val_starts, config: LookaheadConfig = LookaheadConfig(),
                    run_dir: Path | str = "runs/lookahead",
                    policy: PolicyConfig = PolicyConfig()) -> tuple[LookaheadNet, dict]:
    """Train (or resume, or just load) a LookaheadNet whose encoder is ``policy`` (its input replaced
    by ``config.variant``); returns (best network, history)."""
    try:
        with torch_threads(config.threads):
            return _train(train_worlds, val_worlds, np.asarray(val_starts, np.int64).reshape(-1, 2), config,
                          Path(run_dir), network_config(config, policy))
    finally:
        release_free_memory()


def _train(train_worlds, val_worlds, val_starts, config: LookaheadConfig, run_dir: Path, policy: PolicyConfig):
    device = default_device(config.device)
    seed_everything(config.seed)
    net = LookaheadNet(policy).to(device)
    run_key = {"config": config.run_key(), "policy": net.config.to_dict(), "rooms": [w.room_id for w in train_worlds],
               "scores": [float(w.score.sum()) for w in train_worlds],
               "inputs": sorted({w.segmentation_source for w in train_worlds})}
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    run = TrainingRun(run_dir, run_key, net, opt, device, unit="epoch", meta={
        "format": CHECKPOINT_FORMAT, "lookahead_config": dataclasses.asdict(config),
        "policy_config": net.config.to_dict()})
    resumed = run.resume(config.epochs, {"epoch": [], "train_loss": [], "val_SoL/s_max": [], "seconds": []})
    if resumed.done >= config.epochs:
        return load_lookahead(run_dir / "best.pt", device), resumed.history
    bank = ObservationBank(train_worlds, net.config.variant, net.config.image_size, device)
    parts = [lookahead_targets(w) for w in train_worlds]
    target = torch.from_numpy(np.concatenate([d for d, _ in parts]))
    valid = torch.from_numpy(np.concatenate([v for _, v in parts])).float()
    keys = np.flatnonzero(valid.sum(1).numpy() > 0)  # views with at least one free step ahead
    per_epoch = min(len(keys), config.views_per_epoch or len(keys))

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0, losses = time.perf_counter(), []
        order = np.random.default_rng([config.seed, epoch]).permutation(keys)[:per_epoch]  # resumable draw
        for i in range(0, len(order), config.batch):
            idx = order[i:i + config.batch]
            loss = masked_mse(net(bank.rows(idx)), target[idx].to(device), valid[idx].to(device))
            losses.append(optimizer_step(net, opt, loss, config.grad_clip))
            tick(epoch=epoch + 1, loss=f"{losses[-1]:.4f}")
        history["epoch"].append(epoch + 1)
        history["train_loss"].append(float(np.mean(losses)))
        history["seconds"].append(time.perf_counter() - t0)

    def select_score(done: int, history: dict) -> float:
        """The agent's SoL / s_max on the validation starts (without them: minus the training loss)."""
        sol = agent_sol(net.eval(), val_worlds, val_starts, config.margin)
        history["val_SoL/s_max"].append(sol)
        return sol if np.isfinite(sol) else -history["train_loss"][-1]

    history = fit(run, config.epochs, resumed, one_epoch, select_score, desc=f"look-ahead {config.variant}",
                  steps_per_round=-(-per_epoch // config.batch), progress=config.progress)
    return load_lookahead(run_dir / "best.pt", device), history


def load_lookahead(path: Path | str, device=None) -> LookaheadNet:
    """A trained LookaheadNet from its checkpoint (weights only), in eval mode."""
    state, meta = load_checkpoint(path, device)
    net = LookaheadNet(PolicyConfig.from_dict(meta["policy_config"]))
    net.load_state_dict(state["model"])
    return net.to(default_device(device)).eval()
