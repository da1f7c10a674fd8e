"""The training loop every trainer of the kit shares: rounds, resume, history, best and last checkpoints.

A trainer (imitation learning, REINFORCE, the look-ahead regression) says what one *round* is (an
epoch over its data, or one policy-gradient update) and how to score the model for selection;
:func:`fit` does the rest, the same way for all of them::

    run = TrainingRun(run_dir, run_key, net, opt, device, meta={"format": 1, ...}, unit="epoch")
    resumed = run.resume(config.epochs, new_history())   # what the folder holds of this run
    if resumed.done < config.epochs:                     # data is prepared only when there is work
        ...
        fit(run, config.epochs, resumed, train_round=one_epoch, validate=select_score,
            desc="IL rgb", steps_per_round=len(batches))

After every round ``run_dir/last.pt`` holds the model, the optimiser and the history, so a killed
run resumes where it stopped and a finished one just loads; ``run_dir/best.pt`` holds the model of
the best selection score so far. :func:`optimizer_step` is the one gradient step (zero, backward,
clip, step) every trainer takes.
The describer models and the segmenter, which select nothing, go through :func:`fit_epochs`
(epochs under deterministic algorithms, held-out entries after each).
"""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, NamedTuple

import torch
from tqdm.auto import tqdm

from esd_lib.core.cache import atomic_write_text
from esd_lib.core.checkpoints import resume_training, save_training
from esd_lib.core.runtime import deterministic_algorithms


def optimizer_step(model: torch.nn.Module, optimizer, loss: torch.Tensor, grad_clip: float = 0.0,
                   diagnostics: dict | None = None) -> float:
    """One gradient step on ``loss`` (a scalar tensor): zero the gradients, backpropagate, clip their
    norm to ``grad_clip`` (0 = no clipping), step. Returns the loss as a float. With a
    ``diagnostics`` dict, also fills in ``grad_norm`` (the gradients' norm before clipping) and
    ``param_change`` (the norm of the step the parameters took)."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    params = [p for p in model.parameters() if p.requires_grad]
    if diagnostics is not None:
        grads = [p.grad for p in params if p.grad is not None]
        diagnostics["grad_norm"] = float(torch.linalg.vector_norm(torch.stack(
            [torch.linalg.vector_norm(g) for g in grads]))) if grads else 0.0
        before = [p.detach().clone() for p in params]
    if grad_clip:
        torch.nn.utils.clip_grad_norm_(model.parameters(), grad_clip)
    optimizer.step()
    if diagnostics is not None:
        diagnostics["param_change"] = float(torch.linalg.vector_norm(torch.stack(
            [torch.linalg.vector_norm(p.detach() - b) for p, b in zip(params, before)])))
    return loss.item()


class Resumed(NamedTuple):
    """What a run's folder holds: its history, the rounds done, the best selection score so far and
    the metadata of its last.pt (None for a fresh run)."""

    history: dict
    done: int
    best: float
    meta: dict | None


@dataclass
class TrainingRun:
    """A resumable training run in ``folder``: what must match to resume it (``key``), the model and
    optimiser it trains, and the metadata every checkpoint carries (``meta``). With ``folder=None``
    nothing is written or resumed (the describer models and the segmenter: their files are written
    by ``tools/``, not resumed)."""

    folder: Path | None
    key: dict
    model: torch.nn.Module
    optimizer: object
    device: object = None
    meta: dict = field(default_factory=dict)
    """Metadata of every checkpoint (format, settings, the network's config); ``run_key`` is added."""
    unit: str = "epoch"
    """What a round is called in the metadata and messages: "epoch" or "update"."""

    def resume(self, rounds: int, history: dict) -> Resumed:
        """The run so far: last.pt loaded into the model and optimiser when it belongs to this run
        (else a fresh start with ``history``). A folder holding a longer run than ``rounds`` is not
        this run (its best.pt was chosen among rounds this one never trains): it is replaced, with a
        warning, by a fresh start."""
        fresh_model = {k: v.clone() for k, v in self.model.state_dict().items()}
        fresh_optimizer = self.optimizer.state_dict() if self.optimizer is not None else None
        meta = None if self.folder is None else resume_training(self.folder, self.key, self.model,
                                                                 self.optimizer, self.device)
        if meta is not None and meta[self.unit] > rounds:
            warnings.warn(f"{self.folder} holds a run of {meta[self.unit]} {self.unit}s, more than the {rounds} "
                          f"asked: training a {rounds}-{self.unit} run in its place", stacklevel=3)
            for name in ("best.pt", "last.pt", "history.json"):
                (self.folder / name).unlink(missing_ok=True)
            self.model.load_state_dict(fresh_model)
            if fresh_optimizer is not None:
                self.optimizer.load_state_dict(fresh_optimizer)
            meta = None
        if meta is None:
            return Resumed(history, 0, -float("inf"), None)
        # a run saved before a history key existed gets it empty (it records from now on)
        return Resumed({**{k: [] for k in history}, **meta["history"]}, meta[self.unit], meta["best"], meta)

    def save(self, done: int, history: dict, best: float, improved: bool, extra: dict | None = None) -> None:
        """After round ``done``: best.pt when the selection score ``improved``, then last.pt (with the
        optimiser) and history.json (for people; last.pt is the truth). Nothing without a folder."""
        if self.folder is None:
            return
        meta = {**self.meta, "run_key": self.key, self.unit: done, "history": history, "best": best, **(extra or {})}
        if improved:
            save_training(self.folder / "best.pt", self.model, meta)
        save_training(self.folder / "last.pt", self.model, meta, self.optimizer)
        atomic_write_text(self.folder / "history.json", json.dumps(history, indent=1))


def fit(run: TrainingRun, rounds: int, resumed: Resumed, train_round: Callable, validate: Callable,
        desc: str = "", steps_per_round: int = 1, progress: bool = True, score_start: bool = False,
        extra: Callable | None = None) -> dict:
    """Train ``run`` from ``resumed`` (:meth:`TrainingRun.resume`) up to ``rounds`` rounds; returns the history.

    ``train_round(r, tick, history)`` trains round r (0-based), calling ``tick(**postfix)`` after
    each of its ``steps_per_round`` steps, and appends that round's entries to ``history``;
    ``validate(done, history)`` appends the selection entries after round ``done`` (1-based) and
    returns the selection score (None: not scored this round; best.pt unchanged). With
    ``score_start`` a fresh run is validated before its first round too (recorded, never selected:
    a fine-tuned model is always a fine-tuned one). ``extra()`` adds trainer state to each
    checkpoint's metadata (REINFORCE's baseline). The model is left in eval mode.
    """
    history, start, best = resumed.history, resumed.done, resumed.best
    if score_start and start == 0:
        validate(0, history)
        run.save(0, history, best, False, extra() if extra else None)
    bar = tqdm(total=max(rounds - start, 0) * steps_per_round, desc=desc, disable=not progress)

    def tick(**postfix):
        bar.update()
        if postfix:
            bar.set_postfix(**postfix)

    for r in range(start, rounds):
        run.model.train()
        train_round(r, tick, history)
        score = validate(r + 1, history)
        improved = score is not None and score > best
        best = score if improved else best
        run.save(r + 1, history, best, improved, extra() if extra else None)
    bar.close()
    run.model.eval()
    return history


def fit_epochs(run: TrainingRun, config, history: dict, train_epoch: Callable, held_out: Callable | None,
               desc: str, steps_per_epoch: int, progress: bool = True) -> dict:
    """The describers' and the segmenter's loop: ``config.epochs`` epochs of ``train_epoch`` (as
    :func:`fit`'s ``train_round``) under ``config.deterministic`` algorithms, starting from ``history``
    (a fresh run's empty lists). After each epoch ``held_out()`` gives ``{history key: value}``
    measured on the held-out data, appended to ``history`` (skipped when ``held_out`` is None). Nothing
    is selected: these models keep their last epoch."""

    def validate(done: int, history: dict) -> None:
        for key, value in (held_out() if held_out is not None else {}).items():
            history[key].append(value)

    with deterministic_algorithms(config.deterministic):
        return fit(run, config.epochs, run.resume(config.epochs, history), train_epoch, validate, desc=desc,
                   steps_per_round=steps_per_epoch, progress=progress)
