"""The run configuration: every setting of the series in one frozen object.

:class:`RunConfig` nests one settings class per pipeline stage::

    RunConfig
    ├── render: RenderSpec        how viewpoints are rendered (size, camera, backend)
    ├── describe: DescribeConfig  how the describer decodes (greedy or beam) or filters (dense)
    ├── detector: DetectorConfig  the simulated detector O(I): misses, confusions
    ├── score: ScoreConfig        score(I) = sim + lambda |O| / N (dense_score for dense captions)
    ├── demos: DemoConfig         shortest-path demonstrations
    ├── policy: PolicyConfig      the navigation policy's architecture (every learned row)
    ├── il: ILConfig              imitation learning
    ├── rl: RLConfig              REINFORCE fine-tuning
    └── lookahead: LookaheadConfig  the kit's look-ahead network (beyond the paper)

Presets are instances (:data:`PRESETS`): ``quick`` (a few rooms, minutes) and ``paper`` (the
paper's 120 rooms). Change any setting for the whole series with dotted overrides, from the
command line or a notebook's parameters cell::

    config = load_config("quick", ["score.lam=1", "il.epochs=4"])
    python -m esd_lib reproduce --preset quick --set score.lam=1 --set il.epochs=4

An unknown key or a bad value raises :class:`ConfigError` naming the key and what it allows.
Each field has one default, given here; the paper's own numbers come from :mod:`esd_lib.paper`.

The package holds one module per group: :mod:`~esd_lib.config.stages` (render, detector, score,
demonstrations), :mod:`~esd_lib.config.training` (IL, RL, look-ahead), :mod:`~esd_lib.config.run`
(the run, presets, :func:`load_config`), :mod:`~esd_lib.config.overrides` (parsing ``key=value``)
and :mod:`~esd_lib.config.checks` (the validators); import the names from ``esd_lib.config``.
"""
from esd_lib.config.checks import MAX_IMAGE_SIZE, MAX_RENDER_SIZE, ConfigError
from esd_lib.config.overrides import override_list, parse_value, set_value
from esd_lib.config.run import DESCRIBERS, PRESETS, SEGMENTATIONS, RunConfig, get_preset, load_config
from esd_lib.config.stages import (
    DEFAULT_CONFUSIONS,
    EXPERTS,
    NORMALISATIONS,
    STRUCTURAL_READINGS,
    UNITS,
    DemoConfig,
    DescribeConfig,
    DetectorConfig,
    RenderSpec,
    ScoreConfig,
)
from esd_lib.config.training import VARIANT_CHANNELS, VARIANTS, ILConfig, LookaheadConfig, PolicyConfig, RLConfig

__all__ = [
    "DEFAULT_CONFUSIONS", "DESCRIBERS", "EXPERTS", "MAX_IMAGE_SIZE", "MAX_RENDER_SIZE", "NORMALISATIONS", "PRESETS",
    "SEGMENTATIONS", "STRUCTURAL_READINGS", "UNITS", "VARIANT_CHANNELS", "VARIANTS", "ConfigError", "DemoConfig",
    "DescribeConfig", "DetectorConfig", "ILConfig", "LookaheadConfig", "PolicyConfig", "RLConfig", "RenderSpec",
    "RunConfig", "ScoreConfig", "get_preset", "load_config", "override_list", "parse_value", "set_value",
]
