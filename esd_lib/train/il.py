"""Imitation learning: the navigation model trained to copy the shortest-path demonstrations.

demonstrations -> **IL** -> a policy checkpoint (then REINFORCE fine-tuning, evaluation).
The paper's loss over a batch of K demonstration trajectories:

    L = sum_k sum_t -log pi(a^_{k,t} | s^_{k,0}, a^_{k,0}, ..., s^_{k,t})

Here it is averaged over the batch's steps instead of summed (Adam is invariant to the scale,
and the number stays comparable between batches and runs). A batch is ``batch_trajectories``
padded trajectories (the paper used about 100); every distinct viewpoint of a batch goes
through the CNN once (trajectories to the same targets share many views).

Runs are resumable: after every epoch ``run_dir/last.pt`` is replaced atomically; re-running
with the same config continues after the last finished epoch (a finished run just loads), and
``run_dir/best.pt`` keeps the policy with the best validation SoL / s_max (greedy episodes from
the validation starts passed in: the notebooks pass the train rooms' held-out "select" starts, so
selection never sees the starts a table reports). Checkpoints hold only
tensors (metadata is JSON stored as a uint8 tensor) and load with ``torch.load(weights_only=True)``.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from esd_lib.agent.actions import STOP
from esd_lib.agent.demonstrations import Demonstrations
from esd_lib.agent.episodes import random_baseline, run_episodes
from esd_lib.agent.policy import START_ACTION, NavPolicy, ObservationBank, shared_bank
from esd_lib.config import ILConfig, PolicyConfig
from esd_lib.core.cache import arrays_sha256, content_key, key_hash
from esd_lib.core.fitting import TrainingRun, fit, optimizer_step
from esd_lib.core.runtime import default_device, release_free_memory, seed_everything, torch_threads
from esd_lib.paper import T as HORIZON

CHECKPOINT_FORMAT = 1
IGNORE = -100  # target of padded steps (F.cross_entropy's ignore_index)


# --------------------------------------------------------------------------- batches and loss


def make_batch(demos: Demonstrations, indices, bank: ObservationBank, table: np.ndarray) -> dict:
    """Padded arrays of trajectories ``indices`` (B of them, longest Tm steps).

    Returns keys int64 (B, Tm) rows of ``bank`` (0 on padding), valid bool (B, Tm), targets
    int64 (B, Tm) (IGNORE on padding), prev int64 (B, Tm) (START_ACTION at t = 0) and mask
    bool (B, Tm, 72), the available actions from the stacked transition ``table``.
    """
    indices = np.asarray(indices, dtype=np.int64)
    lengths = demos.lengths[indices]
    B, Tm = len(indices), int(lengths.max())
    t = np.arange(Tm)[None, :]
    valid = t < lengths[:, None]
    step = np.where(valid, demos.offsets[indices][:, None] + t, 0)
    keys = np.where(valid, bank.keys(demos.world_index[indices][:, None], demos.viewpoints[step]), 0)
    targets = np.where(valid, demos.actions[step], IGNORE)
    prev = np.concatenate([np.full((B, 1), START_ACTION), np.maximum(targets[:, :-1], 0)], axis=1)
    return {"keys": keys, "valid": valid, "targets": targets, "prev": prev, "mask": table[keys] >= 0}


def batch_logits(net: NavPolicy, bank: ObservationBank, batch: dict) -> torch.Tensor:
    """Logits (B, Tm, 72); the CNN runs once per distinct viewpoint of the batch."""
    keys, valid = batch["keys"], batch["valid"]
    uniq, inverse = np.unique(keys[valid], return_inverse=True)
    feats_u = net.encode(bank.rows(uniq))
    pos = torch.as_tensor(np.flatnonzero(valid.reshape(-1)), device=net.device)
    feats = feats_u.new_zeros(keys.size, feats_u.shape[-1]).index_copy(
        0, pos, feats_u[torch.as_tensor(inverse.reshape(-1), device=net.device)])
    mask, prev = (torch.as_tensor(batch[k], device=net.device) for k in ("mask", "prev"))
    logits, _ = net.forward_features(feats.view(*keys.shape, -1), mask, prev)
    return logits


def batch_loss(net: NavPolicy, bank: ObservationBank, batch: dict, stop_weight: float = 1.0) -> torch.Tensor:
    """Weighted mean over the batch's real steps of -log pi(a^_t | history); STOP steps weigh
    ``stop_weight`` (the paper's loss: 1)."""
    logits = batch_logits(net, bank, batch)
    targets = torch.as_tensor(batch["targets"], device=net.device).reshape(-1)
    nll = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), targets, ignore_index=IGNORE, reduction="none")
    weight = torch.where(targets == STOP, stop_weight, 1.0) * (targets != IGNORE)
    return (nll * weight).sum() / weight.sum()


@torch.no_grad()
def demo_loss(net: NavPolicy, demos: Demonstrations, bank: ObservationBank, table, batch_trajectories=100) -> float:
    """Mean per-step loss over all of ``demos`` (eval mode)."""
    was = net.training
    net.eval()
    total, steps = 0.0, 0
    for lo in range(0, len(demos), batch_trajectories):
        batch = make_batch(demos, np.arange(lo, min(lo + batch_trajectories, len(demos))), bank, table)
        n = int(batch["valid"].sum())
        total += float(batch_loss(net, bank, batch)) * n
        steps += n
    net.train(was)
    return total / max(steps, 1)


# --------------------------------------------------------------------------- checkpoints


def demos_fingerprint(demos: Demonstrations) -> str:
    """Short hash of the demonstrations (rooms, steps, trajectory bounds): a run resumes only on the same data."""
    rooms = key_hash(content_key(rooms=list(map(str, demos.room_ids))), 16)
    return rooms + arrays_sha256(demos.world_index, demos.offsets, demos.viewpoints, demos.actions)[:16]


# --------------------------------------------------------------------------- training


def _new_history() -> dict:
    return {k: [] for k in ("epoch", "train_loss", "val_loss", "val_SoL", "val_NoS", "val_SoL/s_max",
                            "seconds", "images_per_s", "step_loss")}


def _validate(net, config, held, bank, table, val_worlds, val_starts, val_bank) -> dict:
    out = {"val_loss": demo_loss(net, held, bank, table, config.batch_trajectories) if len(held) else None}
    if val_worlds and len(val_starts):
        s = run_episodes(net, val_worlds, val_starts, greedy=True, observations=val_bank).summary()
        out.update({"val_SoL": s["SoL"], "val_NoS": s["NoS"], "val_SoL/s_max": s["SoL/s_max"]})
    return out


def train_il(train_worlds, demos: Demonstrations, val_worlds, val_starts, config: ILConfig = ILConfig(),
             run_dir: Path | str = "runs/il", policy: PolicyConfig = PolicyConfig()) -> tuple[NavPolicy, dict]:
    """Train (or resume, or just load) the NavPolicy ``policy`` by imitation; returns (last policy, history).

    ``demos`` index ``train_worlds``; ``val_starts`` (N, 2) (world index, viewpoint) index
    ``val_worlds`` (either may be empty: then no SoL is tracked and best.pt follows the
    held-out loss). History lists are per epoch, except ``step_loss`` (per optimiser step).
    """
    try:
        with torch_threads(config.threads):
            return _train_il(train_worlds, demos, val_worlds, val_starts, config, Path(run_dir), policy)
    finally:
        release_free_memory()  # the run's observation bank is gone: hand its pages back before the next run


def _train_il(train_worlds, demos, val_worlds, val_starts, config: ILConfig, run_dir: Path, policy: PolicyConfig):
    device = default_device(config.device)
    if list(map(str, demos.room_ids)) != [w.room_id for w in train_worlds]:
        raise ValueError("demos were made for other worlds than train_worlds")
    seed_everything(config.seed)
    net = NavPolicy(policy).to(device)
    run_key = {"config": config.run_key(), "policy": net.config.to_dict(), "demos": demos_fingerprint(demos),
               "inputs": sorted({w.segmentation_source for w in [*train_worlds, *val_worlds]})}
    opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    run = TrainingRun(run_dir, run_key, net, opt, device, unit="epoch", meta={
        "format": CHECKPOINT_FORMAT, "il_config": dataclasses.asdict(config), "policy_config": net.config.to_dict()})
    resumed = run.resume(config.epochs, _new_history())
    if resumed.done >= config.epochs:
        return net.eval(), resumed.history

    train, held = demos.split(config.val_fraction, seed=config.seed)
    variant, size = net.config.variant, net.config.image_size
    bank = ObservationBank(train_worlds, variant, size, device)
    table = bank.transitions
    val_bank = shared_bank(bank, val_worlds, variant, size, device) if val_worlds else None
    val_starts = np.asarray(val_starts, dtype=np.int64).reshape(-1, 2)
    K = config.batch_trajectories

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0, images, losses = time.perf_counter(), 0, []
        order = np.random.default_rng([config.seed, epoch]).permutation(len(train))  # resumable shuffle
        for idx in (order[i:i + K] for i in range(0, len(order), K)):
            batch = make_batch(train, idx, bank, table)
            losses.append(optimizer_step(net, opt, batch_loss(net, bank, batch, config.stop_weight), config.grad_clip))
            images += int(batch["valid"].sum())
            tick(epoch=epoch + 1, loss=f"{losses[-1]:.3f}")
        seconds = time.perf_counter() - t0
        history["epoch"].append(epoch + 1)
        history["train_loss"].append(float(np.mean(losses)))
        history["step_loss"].extend(losses)
        history["seconds"].append(seconds)
        history["images_per_s"].append(images / seconds)

    def select_score(done: int, history: dict) -> float | None:
        """Greedy SoL / s_max from the validation starts (the held-out loss without them), on
        validation epochs; None on the others."""
        val = {}
        if done % config.val_every == 0 or done == config.epochs:
            val = _validate(net, config, held, bank, table, val_worlds, val_starts, val_bank)
        for k in ("val_loss", "val_SoL", "val_NoS", "val_SoL/s_max"):
            history[k].append(val.get(k))
        if val.get("val_SoL/s_max") is not None:
            return val["val_SoL/s_max"]
        return -val["val_loss"] if val.get("val_loss") is not None else None

    history = fit(run, config.epochs, resumed, one_epoch, select_score, desc=f"IL {variant}",
                  steps_per_round=-(-len(train) // K), progress=config.progress)
    return net, history


# --------------------------------------------------------------------------- checks


def assert_loss_fell(history: dict, ratio: float = 0.9) -> None:
    """AssertionError unless the last epoch's training loss is below ``ratio`` x the first's."""
    first, last = history["train_loss"][0], history["train_loss"][-1]
    if not last < ratio * first:  # raised, not asserted: the check also runs under python -O
        raise AssertionError(f"IL loss did not fall enough: {first:.4f} -> {last:.4f} (needed < {ratio} x)")


def compare_to_random(policy: NavPolicy, worlds, starts, T: int = HORIZON, seed: int = 0) -> dict:
    """Greedy ``policy`` vs the Random baseline from the same starts: their summaries and the SoL gap."""
    mine = run_episodes(policy, worlds, starts, T=T, greedy=True).summary()
    rand = random_baseline(worlds, starts, T=T, seed=seed).summary()
    return {"policy": mine, "random": rand, "SoL_gain": mine["SoL"] - rand["SoL"]}


def assert_beats_random(policy: NavPolicy, worlds, starts, T: int = HORIZON, seed: int = 0,
                        margin: float = 0.0) -> dict:
    """AssertionError unless the policy's mean SoL exceeds Random's by more than ``margin``."""
    out = compare_to_random(policy, worlds, starts, T, seed)
    if not out["SoL_gain"] > margin:
        raise AssertionError(f"policy SoL {out['policy']['SoL']:.4f} vs random {out['random']['SoL']:.4f}")
    return out
