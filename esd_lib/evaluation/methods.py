"""The methods of the results table, in one registry that the pipeline, table, plots and notebooks read.

A :class:`Method` says what a row is: how its policy is made (no learning, or trained by which
notebook), what it reads (policy input and Segm. source, for learned rows), whether it is in the
paper's Table I, whether it reads scores of views the agent has not seen (privileged), where its
checkpoints live and the colour it has in every figure. :data:`REGISTRY` lists them in table
order; :data:`TABLE_METHODS` are the rows of ``results.json``, the others are extra rows
(``results_extra.json``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from esd_lib.agent.episodes import OraclePolicy, RandomPolicy, StayPolicy
from esd_lib.agent.lookahead import look_around_then_probe
from esd_lib.agent.yardsticks import (
    BestWithinOneMovePolicy,
    LookAroundClimbPolicy,
    LookAroundPolicy,
    NearestBandPolicy,
)

KINDS = ("baseline", "yardstick", "learned", "oracle")
TRAININGS = ("none", "il", "rl", "il+rl", "lookahead")


@dataclass(frozen=True)
class Method:
    """One row of the table."""

    name: str
    """The row's name, as printed."""
    kind: str
    """"baseline" (Stay, Random), "yardstick" (no learning, beyond the trivial), "learned" or "oracle"."""
    colour: str
    """Its colour in every figure."""
    training: str = "none"
    """How the policy is made: "none", "il" (notebook 04), "rl" (from scratch, 05), "il+rl" (05) or
    "lookahead" (the look-ahead regression of :mod:`esd_lib.train.lookahead`, notebook 04)."""
    folder: str | None = None
    """Checkpoint folder under ``run_dir/checkpoints/`` (learned rows)."""
    variant: str | None = None
    """Policy input of a learned row: "rgb", "segm" or "rgb+segm" (None: the run configuration's
    ``lookahead.variant``, for the kit recipe)."""
    segmentation: str | None = None
    """Where a learned row's Segm. input comes from: None (the run's ``segmentation``) or "oracle"."""
    in_paper: bool = False
    """A row of the paper's Table I."""
    privileged: bool = False
    """Reads the score table of views the agent has not seen (the oracle and two yardsticks)."""
    in_table: bool = True
    """A row of ``results.json``; False: an extra row (``results_extra.json``)."""
    policy: Callable | None = None
    """Makes the policy of a method that needs no training; ``sampled`` ones run with greedy=False."""
    sampled: bool = False
    """Its actions are sampled (one run per seed), not greedy."""


REGISTRY: dict[str, Method] = {m.name: m for m in (
    Method("Stay", "baseline", "#8c8c8c", policy=StayPolicy),
    Method("Random", "baseline", "#4d4d4d", in_paper=True, policy=RandomPolicy, sampled=True),
    Method("Look around", "yardstick", "#17becf", policy=LookAroundPolicy),
    Method("Look around + climb", "yardstick", "#8c564b", policy=LookAroundClimbPolicy),
    # beyond the paper, issue 34: look around, then visit the views one step away that the seen
    # eight predict best (no learning; chosen on the selection starts by bench_agent_study.py)
    Method("Look around, then probe", "yardstick", "#ff7f0e", policy=look_around_then_probe),
    Method("IL (RGB)", "learned", "#6baed6", "il", "il_rgb", "rgb", in_paper=True),
    Method("IL (Segm.)", "learned", "#74c476", "il", "il_segm", "segm", in_paper=True),
    Method("IL (RGB+Segm.)", "learned", "#2171b5", "il", "il_rgb+segm", "rgb+segm", in_paper=True),
    Method("IL (RGB+oracle Segm.)", "learned", "#9e9ac8", "il", "il_rgb+oracle_segm", "rgb+segm", "oracle"),
    Method("RL (RGB+Segm.)", "learned", "#fd8d3c", "rl", "rl_rgb+segm", "rgb+segm", in_paper=True),
    Method("IL+RL (RGB+Segm.)", "learned", "#cb181d", "il+rl", "il+rl_rgb+segm", "rgb+segm", in_paper=True),
    Method("IL+RL (RGB+Segm.), entropy + Adam", "learned", "#e377c2", "il+rl", "il+rl_rgb+segm_tuned", "rgb+segm",
           in_table=False),
    # beyond the paper: the best agent the kit trains (benchmarks/bench_agent_study.py chose it)
    Method("Learned (kit recipe)", "learned", "#2ca02c", "lookahead", "kit_lookahead"),
    Method("Best within one move (privileged)", "yardstick", "#bcbd22", privileged=True,
           policy=BestWithinOneMovePolicy),
    Method("Nearest band (privileged)", "yardstick", "#9467bd", privileged=True, policy=NearestBandPolicy),
    Method("Oracle", "oracle", "#d4a017", privileged=True, policy=OraclePolicy),
)}

#: Rows of results.json, in order.
TABLE_METHODS = tuple(m.name for m in REGISTRY.values() if m.in_table)
#: The rows of the paper's Table I, in its order.
PAPER_METHODS = tuple(m.name for m in REGISTRY.values() if m.in_paper)
#: Rows that need no training (made by ``Method.policy``).
UNTRAINED_METHODS = tuple(m.name for m in REGISTRY.values() if m.policy is not None)
#: What every learned row is measured against, weakest first: the baselines and the yardsticks.
YARDSTICKS = tuple(m.name for m in REGISTRY.values() if m.kind in ("baseline", "yardstick"))
#: Learned rows, each trained by notebook 04 or 05.
LEARNED_METHODS = tuple(m.name for m in REGISTRY.values() if m.kind == "learned")
#: The imitation-learning rows (notebook 04).
IL_ROWS = tuple(m.name for m in REGISTRY.values() if m.training == "il")
#: The rows trained by look-ahead regression (notebook 04).
LOOKAHEAD_ROWS = tuple(m.name for m in REGISTRY.values() if m.training == "lookahead")


def method(name: str) -> Method:
    """The registered method ``name`` (ValueError listing the known ones)."""
    if name not in REGISTRY:
        raise ValueError(f"unknown method {name!r}; expected one of {list(REGISTRY)}")
    return REGISTRY[name]


def method_colour(name: str) -> str:
    """The method's colour (grey for a name outside the registry, e.g. a study variant)."""
    return REGISTRY[name].colour if name in REGISTRY else "#7f7f7f"

