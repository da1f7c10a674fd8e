"""Settings of the stages before training: rendering, the detector, the score, the demonstrations."""
from __future__ import annotations

import math
from dataclasses import dataclass

from esd_lib import paper
from esd_lib.config.checks import MAX_RENDER_SIZE, bounded, choice, finite, integer, require
from esd_lib.sim import DEFAULT_BACKEND, Camera
from esd_lib.sim.classes import CLASS_ID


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
        bounded("render.size", self.size, 8, MAX_RENDER_SIZE, "a room's renders are held in memory at once")
        require(isinstance(self.backend, str) and bool(self.backend), "render.backend must be a backend name")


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
        integer("detector.min_pixels", self.min_pixels)
        finite("detector.area_half", self.area_half, 0, low_open=True)
        finite("detector.area_for_sure", self.area_for_sure, self.area_half, 1, low_open=True)
        finite("detector.sure_prob", self.sure_prob, 0.5, low_open=True)
        require(self.sure_prob < 1, f"detector.sure_prob must be < 1, got {self.sure_prob!r}")
        for name in ("truncation_weight", "occlusion_weight"):
            finite(f"detector.{name}", getattr(self, name), 0)
        for name in ("confusion_prob", "confusion_confidence", "confidence_jitter"):
            finite(f"detector.{name}", getattr(self, name), 0, 1)
        for name, alternatives in self.confusions:
            for n in (name, *alternatives):
                require(n in CLASS_ID, f"detector.confusions: unknown class {n!r}")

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
        finite("score.lam", self.lam, 0)
        choice("score.normalise", self.normalise, NORMALISATIONS)
        choice("score.units", self.units, UNITS)
        choice("score.structural", self.structural, STRUCTURAL_READINGS)
        if self.num_objects is not None:
            integer("score.num_objects", self.num_objects)


@dataclass(frozen=True)
class DescribeConfig:
    """How the shipped describers describe a view (:func:`esd_lib.describers.registry.describer_by_name`);
    each setting is part of its describer's cache key, so a change rescores what depends on it."""

    method: str = "greedy"
    """The captioner's decoding: "greedy" or "beam"."""
    beam_size: int = 3
    """Beams of ``method="beam"`` (>= 1)."""
    dense_min_confidence: float = 0.4
    """Dense captions: regions below this confidence, in [0, 1], are dropped."""
    dense_max_regions: int = 6
    """Dense captions: at most this many regions per view after non-maximum suppression (>= 1)."""

    def __post_init__(self):
        choice("describe.method", self.method, ("greedy", "beam"))
        integer("describe.beam_size", self.beam_size)
        finite("describe.dense_min_confidence", self.dense_min_confidence, 0, 1)
        integer("describe.dense_max_regions", self.dense_max_regions)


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
        integer("demos.per_room", self.per_room)
        choice("demos.expert", self.expert, EXPERTS)
        choice("demos.target", self.target, ("random", "nearest"))
        finite("demos.gamma", self.gamma, 0, 1, low_open=True)
        integer("demos.max_len", self.max_len)
