"""The run configuration (:class:`RunConfig`), its presets and :func:`load_config`."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from esd_lib import paper
from esd_lib.config.checks import ConfigError, choice, integer, require
from esd_lib.config.overrides import override_list, set_value
from esd_lib.config.stages import DemoConfig, DescribeConfig, DetectorConfig, RenderSpec, ScoreConfig
from esd_lib.config.training import ILConfig, LookaheadConfig, PolicyConfig, RLConfig
from esd_lib.sim import rooms_of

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
    describe: DescribeConfig = field(default_factory=DescribeConfig)
    """How the describer named by ``describer`` decodes (captioner) or filters (dense) its output."""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    score: ScoreConfig = field(default_factory=ScoreConfig)
    """The score reading for captions and paragraphs (k = 1)."""
    dense_score: ScoreConfig = field(default_factory=lambda: ScoreConfig(lam=5.0))
    """The score reading for dense captions (k = IoU * C, ``describer=dense``). Dividing by the
    phrases makes one big well-boxed object beat a rich view; lambda = 5 is the reading whose band
    sees more objects than the room's median in the most train rooms (8 of 8 on the quick preset,
    against 0 for lambda = 1), chosen by ``benchmarks/bench_score_readings.py --set describer=dense``."""
    demos: DemoConfig = field(default_factory=DemoConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    """The navigation policy's architecture, shared by every learned row (each sets its own input)."""
    il: ILConfig = field(default_factory=ILConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    lookahead: LookaheadConfig = field(default_factory=LookaheadConfig)

    def __post_init__(self):
        for name, most in (("train_per_category", paper.NUM_TRAIN_PER_CATEGORY), ("valtest_per_category", 5)):
            value = getattr(self, name)
            if value is not None:
                require(isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= most,
                         f"{name} must be an integer in 1..{most} or None, got {value!r}")
        integer("extra_train_per_category", self.extra_train_per_category, 0)
        choice("describer", self.describer, DESCRIBERS)
        choice("segmentation", self.segmentation, SEGMENTATIONS)
        seeds = tuple(self.seeds)
        require(len(seeds) > 0 and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds),
                 f"seeds must be non-negative integers, got {self.seeds!r}")
        require(len(set(seeds)) == len(seeds), f"seeds must be distinct, got {self.seeds!r}")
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
    # Its look-ahead recipe (RGB input, margin -1: always make the step) won on the same starts in an
    # earlier run of benchmarks/bench_agent_study.py; its re-run (benchmarks/results/agent_study_quick.json)
    # puts "+2 generated train rooms" (0.9387) and Segm. (0.9384) ahead of RGB (0.9373), within 0.0014,
    # and "look around, then probe" ahead of all (0.9434): the recipe is left as it is until that
    # agent is registered (issue 34). The paper preset's study ran the default input at margin 0 only.
    # Its budgets, read off the selection starts of a quick run at 8 look-ahead epochs and IL validated
    # every epoch (issue 32): the look-ahead's best selection SoL/s_max was 0.937 after 1-2 epochs and
    # 0.940 after 8 (within 0.005, at a quarter of the time), so 2 epochs; validating IL every 2nd
    # epoch keeps every IL row's best selection score (each best epoch was even, or tied one that is);
    # REINFORCE from scratch still rose at update 60 (0.652 -> 0.755), so its 60 updates stay.
    "quick": RunConfig(name="quick", train_per_category=2, valtest_per_category=1, seeds=(0,),
                       demos=DemoConfig(per_room=60, target="nearest"),
                       il=ILConfig(epochs=12, batch_trajectories=16, val_every=2),
                       rl=RLConfig(updates=60, episodes_per_update=32),
                       lookahead=LookaheadConfig(variant="rgb", margin=-1.0, epochs=2)),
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
        require(bool(sep) and bool(key.strip()), f"override {item!r} must look like key=value, e.g. score.lam=1")
        config = set_value(config, key.strip(), value.strip())
    return config
