"""The run configuration: every setting of the series in one frozen object.

:class:`RunConfig` nests one settings class per pipeline stage::

    RunConfig
    ├── render: RenderSpec        how viewpoints are rendered (size, camera, backend)
    ├── detector: DetectorConfig  the simulated detector O(I): misses, confusions
    ├── score: ScoreConfig        score(I) = sim + lambda |O| / N (dense_score for dense captions)
    ├── demos: DemoConfig         shortest-path demonstrations
    ├── il: ILConfig              imitation learning
    └── rl: RLConfig              REINFORCE fine-tuning

Presets are instances (:data:`PRESETS`): ``quick`` (a few rooms, minutes) and ``paper`` (the
paper's 120 rooms). Change any setting for the whole series with dotted overrides, from the
command line or a notebook's parameters cell::

    config = load_config("quick", ["score.lam=1", "il.epochs=4"])
    python -m esd_lib reproduce --preset quick --set score.lam=1 --set il.epochs=4

An unknown key or a bad value raises :class:`ConfigError` naming the key and what it allows.
Each field has one default, given here; the paper's own numbers come from :mod:`esd_lib.paper`.
Longer than 400 lines because every setting of the series lives here, each with its docstring.
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
import typing
from dataclasses import dataclass, field

import torch

from esd_lib import paper
from esd_lib.sim import DEFAULT_BACKEND, Camera, rooms_of
from esd_lib.sim.classes import CLASS_ID


class ConfigError(ValueError):
    """A setting that does not exist, or a value it does not allow (one line, names the key)."""


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def _finite(name: str, value, low=None, high=None, low_open=False) -> None:
    """ConfigError unless ``value`` is a finite number in [low, high] ((low, high] if low_open)."""
    _require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
             f"{name} must be a finite number, got {value!r}")
    if low is not None:
        relation = ">" if low_open else ">="
        _require(value > low if low_open else value >= low, f"{name} must be {relation} {low}, got {value!r}")
    if high is not None:
        _require(value <= high, f"{name} must be <= {high}, got {value!r}")


def _count(name: str, value, low: int = 1) -> None:
    _require(isinstance(value, int) and not isinstance(value, bool) and value >= low,
             f"{name} must be an integer >= {low}, got {value!r}")


def _choice(name: str, value, allowed) -> None:
    _require(value in allowed, f"{name} must be one of {list(allowed)}, got {value!r}")


def _bounded(name: str, value, low: int, high: int, why: str) -> None:
    """ConfigError unless ``value`` is an integer in low..high (``why`` says what the bound is for)."""
    _require(isinstance(value, int) and not isinstance(value, bool) and low <= value <= high,
             f"{name} must be an integer in {low}..{high} ({why}), got {value!r}")


_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


def _device(name: str, value) -> None:
    """ConfigError unless ``value`` is None, "cpu", "cuda" or "cuda:N", and CUDA (device N) is there when asked
    for, so a training notebook cannot fail on its device after the earlier notebooks ran."""
    _require(value is None or (isinstance(value, str) and _DEVICE.fullmatch(value) is not None),
             f"{name} must be None (CUDA when available, else CPU), 'cpu', 'cuda' or 'cuda:N', got {value!r}")
    if value is not None and value.startswith("cuda"):
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = int(value.partition(":")[2] or 0)
        have = f"{count} CUDA devices (cuda:0..cuda:{count - 1})" if count else "no CUDA device; use 'cpu' or None"
        _require(index < count, f"{name}={value!r} but this machine has {have}")


# ----------------------------------------------------------------------------- stages
MAX_RENDER_SIZE = 512  # render.size: a room of 1,560 viewpoints at 512 px is 3.3 GB of frames
MAX_IMAGE_SIZE = 256  # il/rl.image_size: the paper preset's observation bank at 256 px would be ~50 GB

@dataclass(frozen=True)
class RenderSpec:
    """How the viewpoints are rendered."""

    size: int = 64
    """Side of the square renders in pixels, 8..512 (a room's cache at 512 px is already ~3 GB)."""
    camera: Camera = Camera()
    """Field of view, eye height, pitch and near plane (:class:`esd_lib.sim.Camera`)."""
    backend: str = DEFAULT_BACKEND
    """A simulator registered in :data:`esd_lib.sim.BACKENDS` ("procedural" or "ai2thor")."""

    def __post_init__(self):
        _bounded("render.size", self.size, 8, MAX_RENDER_SIZE, "a room's renders are held in memory at once")
        _require(isinstance(self.backend, str) and bool(self.backend), "render.backend must be a backend name")


#: Similar classes a detector mixes up: class -> the labels it may be given instead.
DEFAULT_CONFUSIONS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Sofa", ("ArmChair",)), ("ArmChair", ("Sofa", "Chair")), ("Chair", ("Stool", "ArmChair")),
    ("Stool", ("Chair",)), ("SideTable", ("CoffeeTable", "DiningTable")),
    ("CoffeeTable", ("SideTable", "DiningTable")), ("DiningTable", ("CoffeeTable", "Desk")),
    ("Desk", ("DiningTable",)), ("Television", ("Laptop",)), ("Laptop", ("Television",)),
    ("Cabinet", ("Dresser",)), ("Dresser", ("Cabinet",)), ("Sink", ("Bathtub",)), ("Bathtub", ("Sink",)),
    ("Pillow", ("Towel",)), ("Towel", ("Pillow",)), ("Painting", ("Mirror",)), ("Mirror", ("Painting",)),
    ("FloorLamp", ("DeskLamp",)), ("DeskLamp", ("FloorLamp",)), ("Microwave", ("Oven",)), ("Oven", ("Microwave",)),
    ("Shelf", ("TVStand",)), ("TVStand", ("Shelf", "Dresser")), ("Curtains", ("ShowerCurtain",)),
    ("ShowerCurtain", ("Curtains",)), ("Vase", ("Bowl",)), ("Bowl", ("Vase",)),
)


@dataclass(frozen=True)
class DetectorConfig:
    """How the simulated detector errs (:mod:`esd_lib.perception.detector`). Areas are fractions of the image."""

    min_pixels: int = 10
    """An object with fewer visible pixels is never detected (>= 1)."""
    area_half: float = 0.004
    """Visible area at which an untruncated, solid object is found half of the time (0 < area_half < area_for_sure)."""
    area_for_sure: float = 0.04
    """Visible area at which an untruncated, solid object is found with ``sure_prob`` (<= 1)."""
    sure_prob: float = 0.98
    """Detection probability at ``area_for_sure``, in (0.5, 1); fixes the logistic's slope."""
    truncation_weight: float = 1.0
    """Logit penalty for a box cut by the image border on all four sides (>= 0, linear in sides)."""
    occlusion_weight: float = 1.5
    """Logit penalty times (1 - fill), fill = visible pixels / box area (>= 0)."""
    confusion_prob: float = 0.08
    """Chance in [0, 1] that a detected object of a class in ``confusions`` gets a similar label."""
    confusions: tuple[tuple[str, tuple[str, ...]], ...] = DEFAULT_CONFUSIONS
    """(class, labels it may be confused with) pairs of class names."""
    confusion_confidence: float = 0.75
    """Factor in [0, 1] on the confidence of a confused detection."""
    confidence_jitter: float = 0.1
    """Confidence = p_detect * uniform(1 - jitter, 1), jitter in [0, 1]."""
    noise: bool = True
    """False: every non-structural object with >= min_pixels is detected with its true label."""
    seed: int = 0
    """Mixed with the viewpoint key into the per-view random stream."""

    def __post_init__(self):
        _count("detector.min_pixels", self.min_pixels)
        _finite("detector.area_half", self.area_half, 0, low_open=True)
        _finite("detector.area_for_sure", self.area_for_sure, self.area_half, 1, low_open=True)
        _finite("detector.sure_prob", self.sure_prob, 0.5, low_open=True)
        _require(self.sure_prob < 1, f"detector.sure_prob must be < 1, got {self.sure_prob!r}")
        for name in ("truncation_weight", "occlusion_weight"):
            _finite(f"detector.{name}", getattr(self, name), 0)
        for name in ("confusion_prob", "confusion_confidence", "confidence_jitter"):
            _finite(f"detector.{name}", getattr(self, name), 0, 1)
        for name, alternatives in self.confusions:
            for n in (name, *alternatives):
                _require(n in CLASS_ID, f"detector.confusions: unknown class {n!r}")

    @property
    def slope(self) -> float:
        """Logit gained per unit of log(area): p(area_half) = 0.5, p(area_for_sure) = sure_prob."""
        return math.log(self.sure_prob / (1 - self.sure_prob)) / math.log(self.area_for_sure / self.area_half)


NORMALISATIONS = ("nouns", "objects", "max", "min", "mean")
UNITS = ("classes", "words")
STRUCTURAL_READINGS = ("none", "openings", "all")


@dataclass(frozen=True)
class ScoreConfig:
    """The viewpoint score (:mod:`esd_lib.scoring.matching`); notebook 02 measures every reading."""

    lam: float = 1.0
    """lambda >= 0, weight of the richness term lam * |O| / N (the paper gives no value)."""
    normalise: str = "nouns"
    """How the matched total T becomes sim in [0, 1]: T / m ("nouns", the caption's m nouns),
    T / n ("objects", the n detected objects), or T over "max", "min" or "mean" of (n, m)."""
    units: str = "classes"
    """What one term is: a class ("classes": "coffee table" is one object, one noun) or a word
    of a label ("words": coffee, table)."""
    structural: str = "none"
    """Structural classes that count as objects on both sides: "none", "openings" (doors and
    windows) or "all" (also walls, floor and ceiling)."""
    clip_negative: bool = True
    """Clip negative cosines to 0 before matching (a negative cosine is no evidence)."""
    num_objects: int | None = None
    """N of the paper (>= 1); None: the number of terms the detector can report under ``units``."""

    def __post_init__(self):
        _finite("score.lam", self.lam, 0)
        _choice("score.normalise", self.normalise, NORMALISATIONS)
        _choice("score.units", self.units, UNITS)
        _choice("score.structural", self.structural, STRUCTURAL_READINGS)
        if self.num_objects is not None:
            _count("score.num_objects", self.num_objects)


EXPERTS = ("face-motion", "keep-heading")


@dataclass(frozen=True)
class DemoConfig:
    """How demonstrations are drawn (:mod:`esd_lib.agent.demonstrations`)."""

    per_room: int = 100
    """Demonstrations per training room (>= 1)."""
    gamma: float = paper.GAMMA
    """Targets are the viewpoints scoring in [gamma * s_max, s_max], gamma in (0, 1]."""
    seed: int = 0
    """Seed of the per-room generators (combined with each room id)."""
    max_len: int = paper.T
    """Longest demonstration in steps, STOP included (>= 1); farther starts are redrawn."""
    expert: str = "face-motion"
    """Which of the tied shortest paths the expert walks: "face-motion" (turns toward its next
    move, so it sees where it goes) or "keep-heading" (keeps its heading until the last move)."""
    target: str = "random"
    """How a demonstration's target is drawn: "random" (the paper: uniformly from the band, then a
    start within reach) or "nearest" (a random start, then the band viewpoint nearest to it)."""

    def __post_init__(self):
        _count("demos.per_room", self.per_room)
        _choice("demos.expert", self.expert, EXPERTS)
        _choice("demos.target", self.target, ("random", "nearest"))
        _finite("demos.gamma", self.gamma, 0, 1, low_open=True)
        _count("demos.max_len", self.max_len)


VARIANTS = ("rgb", "segm", "rgb+segm")


def _check_training(prefix: str, cfg) -> None:
    """Checks shared by ILConfig and RLConfig."""
    _choice(f"{prefix}.variant", cfg.variant, VARIANTS)
    _bounded(f"{prefix}.image_size", cfg.image_size, 8, MAX_IMAGE_SIZE, "the observation bank holds every view")
    _device(f"{prefix}.device", cfg.device)
    _finite(f"{prefix}.lr", cfg.lr, 0, low_open=True)
    _finite(f"{prefix}.grad_clip", cfg.grad_clip, 0)
    if cfg.threads is not None:
        _count(f"{prefix}.threads", cfg.threads)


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
        _choice("il.norm", self.norm, ("group", "batch"))
        _finite("il.stop_weight", self.stop_weight, 0, low_open=True)
        for name in ("hidden", "epochs", "batch_trajectories", "val_every"):
            _count(f"il.{name}", getattr(self, name))
        _finite("il.weight_decay", self.weight_decay, 0)
        _finite("il.val_fraction", self.val_fraction, 0)
        _require(self.val_fraction < 1, f"il.val_fraction must be < 1, got {self.val_fraction!r}")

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
            _count(f"rl.{name}", getattr(self, name))
        _choice("rl.optimizer", self.optimizer, ("sgd", "adam"))
        _finite("rl.rho", self.rho)
        _finite("rl.beta", self.beta, 0, 1)
        _finite("rl.baseline_decay", self.baseline_decay, 0)
        _require(self.baseline_decay < 1, f"rl.baseline_decay must be < 1, got {self.baseline_decay!r}")
        _finite("rl.entropy_coef", self.entropy_coef, 0)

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
            _count(f"lookahead.{name}", getattr(self, name))
        if self.views_per_epoch is not None:
            _count("lookahead.views_per_epoch", self.views_per_epoch)
        _finite("lookahead.margin", self.margin)

    def run_key(self) -> dict:
        """What must match to resume a run: everything but epochs, margin (used only when acting),
        device and progress."""
        d = dataclasses.asdict(self)
        for k in ("epochs", "margin", "device", "progress"):
            d.pop(k)
        return d


# ----------------------------------------------------------------------------- the run
DESCRIBERS = ("captioner", "dense", "paragraph")
SEGMENTATIONS = ("learned", "oracle")


@dataclass(frozen=True)
class RunConfig:
    """One run of the series: which rooms, which describer, every stage's settings, the seeds."""

    name: str = "paper"
    """Preset this configuration started from (names the default run folder runs/<name>)."""
    train_per_category: int | None = None
    """Train rooms per category, 1..25 (None: all 25, the paper's split)."""
    valtest_per_category: int | None = None
    """Val/test rooms per category, 1..5 (None: all 5)."""
    extra_train_per_category: int = 0
    """Extra procedural training rooms per category (>= 0), an extension beyond the paper's
    100 train rooms (ids ``Extra-<category>-<k>``; never val/test rooms)."""
    describer: str = "captioner"
    """U(I): "captioner" (the kit's Show-and-Tell model, data/captioner/), "dense" (dense captions,
    data/dense_captioner/; k = IoU * C) or "paragraph" (image paragraphs, data/paragraph/; k = 1).
    Other describers run into runs/<name>-<describer> by default."""
    segmentation: str = "learned"
    """The policy's Segm. input: "learned" (the kit's segmenter, data/segmenter/, as the paper's
    PSPNet) or "oracle" (the renderer's exact class map)."""
    seeds: tuple[int, ...] = (0, 1, 2)
    """Training seeds of the learned rows (distinct, >= 0); tables report mean and std over them."""
    meteor: bool = True
    """Compute METEOR in the results table (needs Java); false leaves it out and says so."""
    render: RenderSpec = field(default_factory=RenderSpec)
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    score: ScoreConfig = field(default_factory=ScoreConfig)
    """The score reading for captions and paragraphs (k = 1)."""
    dense_score: ScoreConfig = field(default_factory=lambda: ScoreConfig(lam=5.0))
    """The score reading for dense captions (k = IoU * C, ``describer=dense``). Dividing by the
    phrases makes one big well-boxed object beat a rich view; lambda = 5 is the reading whose band
    sees more objects than the room's median in the most train rooms (8 of 8 on the quick preset,
    against 0 for lambda = 1), chosen by ``benchmarks/bench_score_readings.py --set describer=dense``."""
    demos: DemoConfig = field(default_factory=DemoConfig)
    il: ILConfig = field(default_factory=ILConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    lookahead: LookaheadConfig = field(default_factory=LookaheadConfig)

    def __post_init__(self):
        for name, most in (("train_per_category", paper.NUM_TRAIN_PER_CATEGORY), ("valtest_per_category", 5)):
            value = getattr(self, name)
            if value is not None:
                _require(isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= most,
                         f"{name} must be an integer in 1..{most} or None, got {value!r}")
        _count("extra_train_per_category", self.extra_train_per_category, 0)
        _choice("describer", self.describer, DESCRIBERS)
        _choice("segmentation", self.segmentation, SEGMENTATIONS)
        seeds = tuple(self.seeds)
        _require(len(seeds) > 0 and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds),
                 f"seeds must be non-negative integers, got {self.seeds!r}")
        _require(len(set(seeds)) == len(seeds), f"seeds must be distinct, got {self.seeds!r}")
        object.__setattr__(self, "seeds", seeds)

    @property
    def score_reading(self) -> ScoreConfig:
        """The score reading of this run's describer: ``dense_score`` for dense captions, else ``score``."""
        return self.dense_score if self.describer == "dense" else self.score

    def rooms(self, split: str) -> tuple[str, ...]:
        """Room ids of ``split`` ("train" or "valtest"), category by category."""
        if split == "train":
            return rooms_of(split, per_category=self.train_per_category,
                            extra_per_category=self.extra_train_per_category)
        return rooms_of(split, per_category=self.valtest_per_category)

    def all_rooms(self) -> tuple[str, ...]:
        return self.rooms("train") + self.rooms("valtest")

    def to_dict(self) -> dict:
        """Plain JSON-able dict (tuples become lists)."""
        return dataclasses.asdict(self)

    def replace(self, **changes) -> RunConfig:
        return dataclasses.replace(self, **changes)


PRESETS: dict[str, RunConfig] = {
    # A few rooms, minutes. Its two imitation choices (band targets nearest to the start, K = 16
    # trajectories per optimiser step) win on the train rooms' selection starts of
    # benchmarks/bench_il_study.py (benchmarks/results/il_study.json); the paper preset keeps the paper's.
    # Its look-ahead recipe (RGB input, margin -1: always make the step) wins on the same starts in
    # benchmarks/bench_agent_study.py (benchmarks/results/agent_study_quick.json); the paper preset's
    # study ran the default input at margin 0 only.
    "quick": RunConfig(name="quick", train_per_category=2, valtest_per_category=1, seeds=(0,),
                       demos=DemoConfig(per_room=60, target="nearest"), il=ILConfig(epochs=12, batch_trajectories=16),
                       rl=RLConfig(updates=60, episodes_per_update=32),
                       lookahead=LookaheadConfig(variant="rgb", margin=-1.0)),
    # The paper's rooms and protocol: targets drawn uniformly from the band, K = 100 (the defaults).
    "paper": RunConfig(name="paper"),
}


def get_preset(name: str | RunConfig) -> RunConfig:
    """The preset called ``name`` (a RunConfig passes through); ConfigError listing the known ones."""
    if isinstance(name, RunConfig):
        return name
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[name]


def load_config(preset: str | RunConfig = "quick", overrides=()) -> RunConfig:
    """The preset with dotted ``overrides`` applied ("score.lam=1", "seeds=0,1"); ConfigError on a bad one."""
    config = get_preset(preset)
    for item in override_list(overrides):
        key, sep, value = str(item).partition("=")
        _require(bool(sep) and bool(key.strip()), f"override {item!r} must look like key=value, e.g. score.lam=1")
        config = set_value(config, key.strip(), value.strip())
    return config


def override_list(overrides) -> list:
    """``overrides`` as a list: a list or tuple as it is, None as none, and a string as one override
    ("score.lam=1") or, when it starts with "[", as a JSON list of them (papermill's
    ``-p overrides '["score.lam=1"]'`` passes the list as a string); ConfigError for anything else."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        text = overrides.strip()
        if not text.startswith("["):
            return [text] if text else []
        try:
            items = json.loads(text)
        except json.JSONDecodeError as err:
            raise ConfigError(f"overrides {overrides!r} starts with '[' but is not a JSON list of strings "
                              f"({err.msg}), e.g. '[\"score.lam=1\", \"il.epochs=4\"]'") from None
        _require(all(isinstance(i, str) for i in items),
                 f"overrides {overrides!r} must be a JSON list of strings like \"score.lam=1\"")
        return items
    _require(isinstance(overrides, (list, tuple)),
             f"overrides must be a list of key=value strings, got {type(overrides).__name__} {overrides!r}")
    return list(overrides)


def set_value(obj, key: str, text: str, prefix: str = ""):
    """A copy of the (nested) dataclass ``obj`` with the dotted ``key`` set from the string ``text``."""
    head, _, rest = key.partition(".")
    full = prefix + head
    fields = {f.name: f for f in dataclasses.fields(obj)}
    if head not in fields:
        where = f"{prefix.rstrip('.')} ({type(obj).__name__})" if prefix else type(obj).__name__
        raise ConfigError(f"unknown setting {prefix + key!r}: {where} has {', '.join(fields)}")
    current = getattr(obj, head)
    if rest:
        _require(dataclasses.is_dataclass(current), f"{full} is not a group of settings; cannot set {prefix + key!r}")
        new = set_value(current, rest, text, full + ".")
    else:
        if dataclasses.is_dataclass(current):
            raise ConfigError(f"{full} is a group of settings: set one of its fields, "
                              f"e.g. {full}.{dataclasses.fields(current)[0].name}=...")
        new = parse_value(typing.get_type_hints(type(obj))[head], text, full)
    try:
        return dataclasses.replace(obj, **{head: new})
    except ConfigError as err:
        if rest:
            raise  # already names the key
        raise ConfigError(f"bad value {full}={text!r}: {err}") from None
    except ValueError as err:  # a settings class outside this module (Camera) checks itself
        raise ConfigError(f"bad value {full}={text!r}: {err}") from None


_TRUE, _FALSE = ("true", "yes", "on", "1"), ("false", "no", "off", "0")


def parse_value(hint, text: str, name: str):
    """``text`` converted to the type ``hint`` (int, float, bool, str, X | None, tuple[int, ...])."""
    args = typing.get_args(hint)
    if type(None) in args:
        if text.lower() in ("none", "null", ""):
            return None
        hint = next(a for a in args if a is not type(None))
    origin = typing.get_origin(hint)
    try:
        if hint is bool:
            _require(text.lower() in _TRUE + _FALSE, f"{name} must be true or false, got {text!r}")
            return text.lower() in _TRUE
        if hint is int:
            return int(text)
        if hint is float:
            return float(text)
        if hint is str:
            return text
        if origin is tuple and typing.get_args(hint)[:1] == (int,):
            return tuple(int(t) for t in text.replace(" ", "").split(",") if t)
    except ValueError:
        raise ConfigError(f"{name} must be {getattr(hint, '__name__', hint)}, got {text!r}") from None
    raise ConfigError(f"{name} cannot be set from the command line (type {hint})")
