"""Settings of the trainers: imitation learning, REINFORCE and the kit's look-ahead network."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

from esd_lib import paper
from esd_lib.config.checks import MAX_IMAGE_SIZE, bounded, choice, device_name, finite, integer, require

#: Policy inputs and their image channels: RGB, the colourised class segmentation, or both.
VARIANT_CHANNELS = {"rgb": 3, "segm": 3, "rgb+segm": 6}
VARIANTS = tuple(VARIANT_CHANNELS)


@dataclass(frozen=True)
class PolicyConfig:
    """Architecture of the navigation policy (:class:`esd_lib.agent.policy.NavPolicy`) and of the
    look-ahead network's encoder, stored with every checkpoint. ``RunConfig.policy`` is the one
    place a run sets it (``--set policy.hidden=128``); each learned row replaces only its input,
    ``variant``."""

    variant: str = "rgb+segm"
    """Input channels: "rgb" (3), "segm" (3, colourised class segmentation) or "rgb+segm" (6)."""
    image_size: int = 32
    """Side in pixels of the image the CNN sees, 8..256; renders of another size are area-resized.
    32 (from the 64 px renders) measured 3-5x the IL training throughput of 64 on 2 CPU cores
    (benchmarks/bench_il.py); the stem + max-pool still leaves a 1 x 1 x 256 final map."""
    widths: tuple[int, ...] = (32, 64, 128, 256)
    """Output channels of the stem and the four stages (ResNet-18's 64..512 halved)."""
    vocab_size: int | None = None
    """Bag-of-words vocabulary size (ids 0 = padding, 1 = unknown); None: the kit's vocabulary
    (``esd_lib.agent.world.default_bow_vocabulary``), filled in when the network is built."""
    bow_embed: int = 64
    """Width of W_L L_t: an EmbeddingBag averaging the caption's word vectors (padding ignored)."""
    use_prev_action: bool = True
    """Feed the previous action a_{t-1} (the paper's loss conditions on s_0, a_0, ..., s_t)."""
    action_embed: int = 16
    """Width of the previous-action embedding (73 rows: 72 actions + the start token)."""
    hidden: int = 256
    """LSTM hidden size (>= 1)."""
    norm: str = "group"
    """Normalisation in the CNN: "group" (GroupNorm; an image is normalised alone, so imitation,
    rollouts and REINFORCE compute the same function and no running statistics go stale when
    fine-tuning moves the policy to new states) or "batch" (ResNet's BatchNorm)."""

    def __post_init__(self):
        choice("policy.variant", self.variant, VARIANTS)
        bounded("policy.image_size", self.image_size, 8, MAX_IMAGE_SIZE, "the observation bank holds every view")
        widths = tuple(self.widths)
        require(len(widths) == 4 and all(isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in widths),
                f"policy.widths must be 4 integers >= 1 (stem and stages), got {self.widths!r}")
        object.__setattr__(self, "widths", widths)
        if self.vocab_size is not None:
            integer("policy.vocab_size", self.vocab_size, 2)
        for name in ("bow_embed", "action_embed", "hidden"):
            integer(f"policy.{name}", getattr(self, name))
        choice("policy.norm", self.norm, ("group", "batch"))

    @property
    def in_channels(self) -> int:
        return VARIANT_CHANNELS[self.variant]

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        return cls(**{**d, "widths": tuple(d["widths"])})


@dataclass(frozen=True)
class TrainerSettings:
    """What imitation learning, REINFORCE and the look-ahead's regression share: the optimiser's
    step size and clipping, the seed, the device, the CPU threads and the progress bar. Each
    trainer's settings extend it; ``PREFIX`` names their section of the run configuration in
    messages, ``LENGTH`` the field that counts a run's rounds."""

    PREFIX: ClassVar[str] = "train"
    LENGTH: ClassVar[str] = "epochs"

    lr: float = 1e-3
    """Learning rate (> 0)."""
    grad_clip: float = 5.0
    """Clip the gradient norm to this (0 = no clipping)."""
    seed: int = 0
    """Seeds everything random in the run: the initial weights, the held-out split, each round's
    draw of examples or starts, the sampled actions."""
    device: str | None = None
    """Torch device: None (CUDA when available, else CPU), "cpu", "cuda" or "cuda:N" (checked to exist)."""
    threads: int | None = 1
    """torch CPU threads during the run (None = torch's default, one per core). Part of the run
    key: trained numbers are reproducible for a given thread count (on CPU)."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self):
        device_name(f"{self.PREFIX}.device", self.device)
        finite(f"{self.PREFIX}.lr", self.lr, 0, low_open=True)
        finite(f"{self.PREFIX}.grad_clip", self.grad_clip, 0)
        if self.threads is not None:
            integer(f"{self.PREFIX}.threads", self.threads)

    def run_key(self) -> dict:
        """What must match to resume a run: everything but its length, device and progress. The
        thread count is part of it: torch's CPU kernels sum in another order with another count,
        so a run resumed with other threads would not give the numbers of an uninterrupted one."""
        d = dataclasses.asdict(self)
        for k in (self.LENGTH, "device", "progress"):
            d.pop(k)
        return d


@dataclass(frozen=True)
class ILConfig(TrainerSettings):
    """Imitation learning (:func:`esd_lib.train.il.train_il`); the network is ``RunConfig.policy``,
    the optimiser Adam with ``lr`` (the settings every trainer has are :class:`TrainerSettings`)."""

    PREFIX: ClassVar[str] = "il"

    stop_weight: float = 1.0
    """Weight of the STOP steps in the imitation loss relative to the moves (> 0)."""
    epochs: int = 10
    """Passes over the training demonstrations (>= 1); raise it later to continue a finished run."""
    batch_trajectories: int = 100
    """Demonstration trajectories per optimiser step (K in the paper's loss; >= 1)."""
    weight_decay: float = 0.0
    """Adam weight decay (>= 0)."""
    val_fraction: float = 0.05
    """Fraction in [0, 1) of the demonstrations held out for the validation loss."""
    val_every: int = 1
    """Validate (held-out loss and greedy SoL from the validation starts) every n epochs (>= 1)."""

    def __post_init__(self):
        super().__post_init__()
        finite("il.stop_weight", self.stop_weight, 0, low_open=True)
        for name in ("epochs", "batch_trajectories", "val_every"):
            integer(f"il.{name}", getattr(self, name))
        finite("il.weight_decay", self.weight_decay, 0)
        finite("il.val_fraction", self.val_fraction, 0)
        require(self.val_fraction < 1, f"il.val_fraction must be < 1, got {self.val_fraction!r}")


@dataclass(frozen=True)
class RLConfig(TrainerSettings):
    """REINFORCE fine-tuning (:func:`esd_lib.train.rl.train_rl`); the defaults are the paper's recipe.
    From scratch the network is ``RunConfig.policy``; from a checkpoint, the checkpoint's."""

    PREFIX: ClassVar[str] = "rl"
    LENGTH: ClassVar[str] = "updates"

    lr: float = paper.RL_LR  # the paper's SGD step
    updates: int = 60
    """Policy-gradient steps (>= 1)."""
    episodes_per_update: int = 64
    """Episodes sampled (batched) per step from random train starts (>= 1)."""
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
    val_every: int = 10
    """Greedy validation SoL (and a checkpoint) every n updates (>= 1)."""

    def __post_init__(self):
        super().__post_init__()
        for name in ("updates", "episodes_per_update", "val_every"):
            integer(f"rl.{name}", getattr(self, name))
        choice("rl.optimizer", self.optimizer, ("sgd", "adam"))
        finite("rl.rho", self.rho)
        finite("rl.beta", self.beta, 0, 1)
        finite("rl.baseline_decay", self.baseline_decay, 0)
        require(self.baseline_decay < 1, f"rl.baseline_decay must be < 1, got {self.baseline_decay!r}")
        finite("rl.entropy_coef", self.entropy_coef, 0)


@dataclass(frozen=True)
class LookaheadConfig(TrainerSettings):
    """The kit's own agent, *Learned look-ahead* (:mod:`esd_lib.agent.lookahead`), beyond the paper.
    Its encoder is ``RunConfig.policy`` with this ``variant`` as input; Adam with ``lr``. The margin
    is part of the run key: the agent that picks best.pt acts with it."""

    PREFIX: ClassVar[str] = "lookahead"

    variant: str = "rgb+segm"
    """Input of the look-ahead network: "rgb", "segm" or "rgb+segm"."""
    epochs: int = 8
    """Passes over the train rooms' viewpoints (>= 1); raise it later to continue a finished run."""
    views_per_epoch: int | None = 20000
    """Viewpoints drawn per epoch (>= 1; None: all of them; the paper preset's train rooms hold about 250k)."""
    batch: int = 256
    """Viewpoints per optimiser step (>= 1)."""
    margin: float = 0.0
    """Step to the predicted best neighbour only if it is predicted at least this much above the
    best view seen (finite; the agent returns when the view it reaches is worse, so 0 is safe)."""

    def __post_init__(self):
        super().__post_init__()
        choice("lookahead.variant", self.variant, VARIANTS)
        for name in ("epochs", "batch"):
            integer(f"lookahead.{name}", getattr(self, name))
        if self.views_per_epoch is not None:
            integer("lookahead.views_per_epoch", self.views_per_epoch)
        finite("lookahead.margin", self.margin)
