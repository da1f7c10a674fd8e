"""Settings of the trainers: imitation learning, REINFORCE and the kit's look-ahead network."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from esd_lib import paper
from esd_lib.config.checks import MAX_IMAGE_SIZE, bounded, choice, device_name, finite, integer, require

VARIANTS = ("rgb", "segm", "rgb+segm")


def _check_training(prefix: str, cfg) -> None:
    """Checks shared by ILConfig and RLConfig."""
    choice(f"{prefix}.variant", cfg.variant, VARIANTS)
    bounded(f"{prefix}.image_size", cfg.image_size, 8, MAX_IMAGE_SIZE, "the observation bank holds every view")
    device_name(f"{prefix}.device", cfg.device)
    finite(f"{prefix}.lr", cfg.lr, 0, low_open=True)
    finite(f"{prefix}.grad_clip", cfg.grad_clip, 0)
    if cfg.threads is not None:
        integer(f"{prefix}.threads", cfg.threads)


@dataclass(frozen=True)
class ILConfig:
    """Imitation learning (:func:`esd_lib.train.il.train_il`)."""

    variant: str = "rgb+segm"
    """Policy input: "rgb", "segm" or "rgb+segm" (the paper's three IL rows)."""
    image_size: int = 32
    """Side of the images the CNN sees, 8..256 (renders are area-resized to it)."""
    hidden: int = 256
    """LSTM hidden size (>= 1)."""
    norm: str = "group"
    """Normalisation in the policy's CNN: "group" (GroupNorm) or "batch" (BatchNorm); see
    :class:`esd_lib.agent.policy.PolicyConfig`."""
    stop_weight: float = 1.0
    """Weight of the STOP steps in the imitation loss relative to the moves (> 0)."""
    epochs: int = 10
    """Passes over the training demonstrations (>= 1); raise it later to continue a finished run."""
    batch_trajectories: int = 100
    """Demonstration trajectories per optimiser step (K in the paper's loss; >= 1)."""
    lr: float = 1e-3
    """Adam learning rate (> 0)."""
    weight_decay: float = 0.0
    """Adam weight decay (>= 0)."""
    grad_clip: float = 5.0
    """Clip the gradient norm to this (0 = no clipping)."""
    val_fraction: float = 0.05
    """Fraction in [0, 1) of the demonstrations held out for the validation loss."""
    val_every: int = 1
    """Validate (held-out loss and greedy SoL from the validation starts) every n epochs (>= 1)."""
    seed: int = 0
    """Seeds the initial weights, the held-out split and each epoch's shuffle."""
    device: str | None = None
    """Torch device: None (CUDA when available, else CPU), "cpu", "cuda" or "cuda:N" (checked to exist)."""
    progress: bool = True
    """Show a progress bar."""
    threads: int | None = 1
    """torch CPU threads during the run (None = torch's default, one per core). Part of the run
    key: trained numbers are reproducible for a given thread count (on CPU)."""

    def __post_init__(self):
        _check_training("il", self)
        choice("il.norm", self.norm, ("group", "batch"))
        finite("il.stop_weight", self.stop_weight, 0, low_open=True)
        for name in ("hidden", "epochs", "batch_trajectories", "val_every"):
            integer(f"il.{name}", getattr(self, name))
        finite("il.weight_decay", self.weight_decay, 0)
        finite("il.val_fraction", self.val_fraction, 0)
        require(self.val_fraction < 1, f"il.val_fraction must be < 1, got {self.val_fraction!r}")

    def run_key(self) -> dict:
        """What must match to resume a run: everything but epochs, device and progress. The
        thread count is part of it: torch's CPU kernels sum in another order with another count,
        so a run resumed with other threads would not give the numbers of an uninterrupted one."""
        d = dataclasses.asdict(self)
        for k in ("epochs", "device", "progress"):
            d.pop(k)
        return d


@dataclass(frozen=True)
class RLConfig:
    """REINFORCE fine-tuning (:func:`esd_lib.train.rl.train_rl`); the defaults are the paper's recipe."""

    variant: str = "rgb+segm"
    """Policy input when starting from scratch; ignored with an initial checkpoint."""
    image_size: int = 32
    """CNN input side when starting from scratch (8..256)."""
    updates: int = 60
    """Policy-gradient steps (>= 1)."""
    episodes_per_update: int = 64
    """Episodes sampled (batched) per step from random train starts (>= 1)."""
    lr: float = paper.RL_LR
    """Learning rate (> 0)."""
    optimizer: str = "sgd"
    """"sgd" (the paper) or "adam"."""
    rho: float = paper.RHO
    """Time penalty of the progress p_t = score - rho * t (finite)."""
    beta: float = paper.BETA
    """Discount of the returns, in [0, 1]."""
    baseline_decay: float = 0.9
    """Moving-average baseline per time step: b_t <- decay * b_t + (1 - decay) * mean G_t; in [0, 1)."""
    entropy_coef: float = 0.0
    """Weight of an entropy bonus (>= 0; 0 in the paper's recipe)."""
    grad_clip: float = 5.0
    """Clip the gradient norm (0 = off)."""
    val_every: int = 10
    """Greedy validation SoL (and a checkpoint) every n updates (>= 1)."""
    seed: int = 0
    """Seeds a from-scratch policy's weights and every update's starts and action samples."""
    device: str | None = None
    """Torch device: None (CUDA when available), "cpu", "cuda" or "cuda:N" (checked to exist)."""
    threads: int | None = 1
    """torch CPU threads during the run (None = torch's default)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self):
        _check_training("rl", self)
        for name in ("updates", "episodes_per_update", "val_every"):
            integer(f"rl.{name}", getattr(self, name))
        choice("rl.optimizer", self.optimizer, ("sgd", "adam"))
        finite("rl.rho", self.rho)
        finite("rl.beta", self.beta, 0, 1)
        finite("rl.baseline_decay", self.baseline_decay, 0)
        require(self.baseline_decay < 1, f"rl.baseline_decay must be < 1, got {self.baseline_decay!r}")
        finite("rl.entropy_coef", self.entropy_coef, 0)

    def run_key(self) -> dict:
        """What must match to resume a run: everything but updates, device and progress (the thread
        count included, see :meth:`ILConfig.run_key`)."""
        d = dataclasses.asdict(self)
        for k in ("updates", "device", "progress"):
            d.pop(k)
        return d


@dataclass(frozen=True)
class LookaheadConfig:
    """The kit's own agent, *Learned look-ahead* (:mod:`esd_lib.agent.lookahead`), beyond the paper."""

    variant: str = "rgb+segm"
    """Input of the look-ahead network: "rgb", "segm" or "rgb+segm"."""
    image_size: int = 32
    """Side of the images the CNN sees (8..256)."""
    epochs: int = 8
    """Passes over the train rooms' viewpoints (>= 1); raise it later to continue a finished run."""
    views_per_epoch: int | None = 20000
    """Viewpoints drawn per epoch (>= 1; None: all of them; the paper preset's train rooms hold about 250k)."""
    batch: int = 256
    """Viewpoints per optimiser step (>= 1)."""
    lr: float = 1e-3
    """Adam learning rate (> 0)."""
    grad_clip: float = 5.0
    """Clip the gradient norm (0 = off)."""
    margin: float = 0.0
    """Step to the predicted best neighbour only if it is predicted at least this much above the
    best view seen (finite; the agent returns when the view it reaches is worse, so 0 is safe)."""
    seed: int = 0
    """Seeds the weights and each epoch's draw."""
    device: str | None = None
    """Torch device: None (CUDA when available), "cpu", "cuda" or "cuda:N" (checked to exist)."""
    threads: int | None = 1
    """torch CPU threads during training (None = torch's default)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self):
        _check_training("lookahead", self)
        for name in ("epochs", "batch"):
            integer(f"lookahead.{name}", getattr(self, name))
        if self.views_per_epoch is not None:
            integer("lookahead.views_per_epoch", self.views_per_epoch)
        finite("lookahead.margin", self.margin)

    def run_key(self) -> dict:
        """What must match to resume a run: everything but epochs, margin (used only when acting),
        device and progress."""
        d = dataclasses.asdict(self)
        for k in ("epochs", "margin", "device", "progress"):
            d.pop(k)
        return d
