"""The run configuration: presets, dotted overrides, one-line errors, and cache keys that follow it."""
import dataclasses

import pytest

from esd_lib import paper
from esd_lib.__main__ import main
from esd_lib.config import PRESETS, ConfigError, DemoConfig, PolicyConfig, RunConfig, ScoreConfig, load_config
from esd_lib.renders.views import views_file
from esd_lib.scoring.scored_views import scores_key

from worlds import MeanColourDescriber


def test_presets_are_run_configurations():
    quick, full = PRESETS["quick"], PRESETS["paper"]
    assert isinstance(quick, RunConfig) and isinstance(full, RunConfig)
    # the paper preset is the defaults: the paper's protocol (band targets drawn uniformly, K = 100)
    assert full == RunConfig(name="paper")
    assert full.demos.target == "random" and full.il.batch_trajectories == 100
    assert len(full.rooms("train")) == 100 and len(full.rooms("valtest")) == 20
    assert len(quick.rooms("train")) == 8 and len(quick.rooms("valtest")) == 4
    assert full.demos.gamma == paper.GAMMA and full.rl.rho == paper.RHO and full.rl.beta == paper.BETA
    assert full.demos.max_len == paper.T


def test_overrides_reach_nested_settings():
    config = load_config("quick", ["score.lam=2", "il.epochs=4", "render.camera.fov_deg=60", "seeds=0,1",
                                   "score.num_objects=none", "detector.noise=false"])
    assert config.score.lam == 2.0 and config.il.epochs == 4 and config.render.camera.fov_deg == 60.0
    assert config.seeds == (0, 1) and config.score.num_objects is None and config.detector.noise is False
    assert config.demos == PRESETS["quick"].demos  # untouched groups stay as the preset has them
    assert load_config("quick") == PRESETS["quick"]


@pytest.mark.parametrize("override, message", [
    ("score.lamda=1", "unknown setting 'score.lamda': score (ScoreConfig) has lam"),
    ("il.epochs=abc", "il.epochs must be int"),
    ("il.epochs=0", "il.epochs must be an integer >= 1"),
    ("score.lam=-1", "score.lam must be >= 0"),
    ("score.lam=nan", "score.lam must be a finite number"),
    ("score.normalise=sum", "score.normalise must be one of"),
    ("seeds=0,0", "seeds must be distinct"),
    ("seeds=-1", "seeds must be non-negative"),
    ("score=1", "score is a group of settings"),
    ("il", "must look like key=value"),
    ("describer=blip", "describer must be one of"),
    ("train_per_category=26", "train_per_category must be an integer in 1..25"),
    ("il.device=nosuch", "il.device must be None (CUDA when available, else CPU), 'cpu', 'cuda' or 'cuda:N'"),
    ("rl.device=gpu", "rl.device must be None"),
    ("il.device=cuda:99", "il.device='cuda:99' but this machine has"),
    ("render.size=100000", "render.size must be an integer in 8..512"),
    ("policy.image_size=4096", "policy.image_size must be an integer in 8..256"),
    ("policy.image_size=4", "policy.image_size must be an integer in 8..256"),
])
def test_bad_overrides_are_one_line_errors(override, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")) as err:
        load_config("quick", [override])
    assert "\n" not in str(err.value)


def test_cli_reports_a_bad_setting_before_any_work(capsys, tmp_path):
    assert main(["reproduce", "--out", str(tmp_path / "run"), "--set", "il.epochs=0"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "il.epochs must be an integer >= 1" in err
    assert not (tmp_path / "run").exists()  # nothing was started
    assert main(["reproduce", "--seeds", "0", "0"]) == 1
    assert "seeds must be distinct" in capsys.readouterr().err


def test_settings_validate_themselves():
    with pytest.raises(ConfigError):
        DemoConfig(gamma=1.5)
    with pytest.raises(ConfigError):
        PolicyConfig(variant="depth")
    assert dataclasses.replace(ScoreConfig(), lam=2.0).lam == 2.0


def test_score_cache_key_follows_the_score_and_detector_settings():
    base = load_config("quick")
    keys = {scores_key(views_file("FloorPlan201", c.render), MeanColourDescriber(), c.detector, c.score)
            for c in (base, load_config("quick", ["score.lam=2"]), load_config("quick", ["detector.seed=3"]),
                      load_config("quick", ["render.size=32"]))}
    assert len(keys) == 4


def test_cuda_without_cuda_is_refused_up_front(monkeypatch, capsys, tmp_path):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match="il.device='cuda' but this machine has no CUDA device; use 'cpu' or None"):
        load_config("quick", ["il.device=cuda"])
    assert load_config("quick", ["il.device=cpu", "rl.device=none"]).rl.device is None
    assert main(["reproduce", "--out", str(tmp_path / "run"), "--set", "rl.device=cuda:0"]) == 1
    assert "rl.device='cuda:0' but this machine has no CUDA device" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("overrides", ['["score.lam=2", "il.epochs=4"]', ' [ "score.lam=2","il.epochs=4" ] ',
                                       ("score.lam=2", "il.epochs=4")])
def test_overrides_as_papermill_passes_them(overrides):
    # papermill -p overrides '["score.lam=2", "il.epochs=4"]' gives the notebook the string
    config = load_config("quick", overrides)
    assert config.score.lam == 2.0 and config.il.epochs == 4
    assert load_config("quick", "score.lam=2").score.lam == 2.0 and load_config("quick", "") == PRESETS["quick"]


@pytest.mark.parametrize("overrides, message", [
    ('["score.lam=2"', "starts with '\\[' but is not a JSON list of strings"),
    ("[1, 2]", "must be a JSON list of strings"),
    ({"score.lam": 2}, "overrides must be a list of key=value strings, got dict"),
])
def test_bad_override_containers_are_named(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_config("quick", overrides)
