"""Evaluation rows, ground-truth annotations and the results files."""
import json

import numpy as np
import pytest
import torch

from esd_lib.agent.episodes import OraclePolicy, run_episodes
from esd_lib.agent.policy import NavPolicy, PolicyConfig
from esd_lib.agent.splits import start_split
from esd_lib.evaluation.caption_metrics import caption_metrics
from esd_lib.evaluation.table import (
    METHODS,
    PAPER_TABLE,
    Run,
    aggregate,
    baseline_runs,
    check_paper_order,
    evaluate_runs,
    evaluation_starts,
    ground_truth,
    paper_targets,
    write_results,
)

from worlds import stand_in_world

PY_METRICS = ("BLEU-1", "BLEU-4", "ROUGE_L", "CIDEr")  # no Java needed: keeps these tests fast


@pytest.fixture(scope="module")
def worlds():
    return [stand_in_world("FloorPlan426", size=16), stand_in_world("FloorPlan427", size=16)]


def test_ground_truth_is_the_captions_of_the_target_band(worlds):
    w = worlds[0]
    gt = ground_truth(w)
    band = set(w.targets(0.95).tolist())
    assert gt and set(gt) == {str(w.scores.captions[v]) for v in band}
    assert gt[0] == str(w.scores.captions[w.best])


def test_evaluation_starts_are_one_per_start_position_and_fixed(worlds):
    for which in ("val", "test"):
        s = evaluation_starts(worlds, which)
        assert np.array_equal(s, evaluation_starts(worlds, which))
        for i, w in enumerate(worlds):
            pos = s[s[:, 0] == i, 1] // 8
            expected = start_split(w.room)[0 if which == "val" else 1]
            assert sorted(pos.tolist()) == sorted(expected.tolist())
    with pytest.raises(ValueError):
        evaluation_starts(worlds, "train")
    with pytest.raises(ValueError, match="val/test room"):
        evaluation_starts(worlds, "select")  # selection starts belong to train rooms


def test_baselines_stay_random_oracle(worlds):
    rows = evaluate_runs(baseline_runs(worlds, seeds=(0, 1)), metrics=PY_METRICS)
    assert rows["Oracle"]["SoL/s_max"] == pytest.approx(1.0) and rows["Oracle"]["stop_rate"] == 1.0
    assert rows["Oracle"]["SoL"] > rows["Random"]["SoL"] and rows["Oracle"]["CIDEr"] > rows["Random"]["CIDEr"]
    assert rows["Random"]["seeds"] == 2 and "SoL_std" in rows["Random"] and rows["Random"]["SoL_se"] > 0
    stay = rows["Stay"]
    starts = evaluation_starts(worlds, "test")
    expected = np.mean([worlds[w].score[v] for w, v in starts])
    assert stay["NoS"] == 0 and stay["stop_rate"] == 1.0 and stay["SoL"] == pytest.approx(expected, rel=1e-6)
    per_start = np.array([worlds[w].score[v] / worlds[w].s_max for w, v in starts])
    assert stay["SoL/s_max_se"] == pytest.approx(per_start.std(ddof=1) / np.sqrt(len(per_start)), rel=1e-6)
    assert stay["SoL/s_max stopped"] == pytest.approx(stay["SoL/s_max"])


def test_a_policy_that_never_stops_has_stop_rate_zero(worlds):
    torch.manual_seed(0)
    net = NavPolicy(PolicyConfig(image_size=16))
    with torch.no_grad():
        net.head.bias[0] = -1e4  # never STOP
    row = evaluate_runs([Run("never stops", net, worlds)], T=5, metrics=())["never stops"]
    assert row["stop_rate"] == 0.0 and row["NoS"] == 5 and np.isnan(row["SoL/s_max stopped"])


def test_caption_columns_equal_a_direct_metric_call(worlds):
    row = evaluate_runs([Run("Oracle", OraclePolicy(), worlds)], metrics=PY_METRICS)["Oracle"]
    starts = evaluation_starts(worlds, "test")
    ep = run_episodes(OraclePolicy(), worlds, starts)
    refs, cands = {}, {}
    for i in range(len(ep)):
        w = worlds[ep.world_index[i]]
        refs[str(i)] = ground_truth(w)
        cands[str(i)] = str(w.scores.captions[ep.trajectory(i)[-1]])
    direct = caption_metrics(refs, cands, metrics=PY_METRICS)
    for k in PY_METRICS:
        assert row[k] == pytest.approx(direct[k])


def test_aggregate_means_and_stds():
    out = aggregate([{"SoL": 0.2}, {"SoL": 0.4}])
    assert out["SoL"] == pytest.approx(0.3) and out["SoL_std"] == pytest.approx(0.1)


def test_write_results_files(worlds, tmp_path):
    torch.manual_seed(0)
    net = NavPolicy(PolicyConfig(image_size=16))
    base = evaluate_runs(baseline_runs(worlds), metrics=PY_METRICS)
    learned = evaluate_runs([Run("IL", net, worlds)], metrics=PY_METRICS)["IL"]
    results = {m: learned for m in METHODS if m not in base} | base
    paths = write_results(results, tmp_path, extra={"preset": "test"})
    data = json.loads(paths["json"].read_text())
    assert list(data) == list(METHODS)
    assert {"NoS", "SoL*", "SoL", "SoL/s_max", "stop_rate", "SoL/s_max stopped", "SoL_se", "SoL/s_max_se"} <= set(
        data["Oracle"])
    md = paths["md"].read_text()
    assert "IL+RL (RGB+Segm.)" in md and "The paper" in md and f"{PAPER_TABLE['Random'][0]:.2f}" in md
    assert paths["csv"].read_text().splitlines()[0].startswith("method,NoS,NoS*,SoL*,SoL,SoL/s_max,stop_rate")
    broken = check_paper_order(results)
    assert "Oracle on top" not in broken
    with pytest.raises(ValueError, match="lack the rows"):
        write_results({"Random": base["Random"]}, tmp_path)


def _row(sol, nos=5.0, std=None):
    row = {"SoL/s_max": sol, "NoS": nos, "SoL/s_max_se": 0.003}
    return row if std is None else row | {"SoL/s_max_std": std}


def test_paper_targets_pass_and_fail():
    good = {"Stay": _row(0.65, 0), "Random": _row(0.65, 28), "IL (RGB)": _row(0.84), "IL (Segm.)": _row(0.85),
            "IL (RGB+Segm.)": _row(0.86, std=0.004), "IL (RGB+oracle Segm.)": _row(0.86), "RL (RGB+Segm.)": _row(0.71),
            "IL+RL (RGB+Segm.)": _row(0.89, 6.0, std=0.005), "Oracle": _row(1.0, 9.4)}
    assert all(ok for _, _, ok in paper_targets(good))
    # a gain of +0.03 is not enough when a seed std is 0.02; NoS above 1.5 x Oracle's fails
    bad = good | {"IL+RL (RGB+Segm.)": _row(0.89, 15.0, std=0.02)}
    failed = [name for name, _, ok in paper_targets(bad) if not ok]
    assert failed == ["IL+RL gain over IL >= +0.02 and > 2 x seed std", "IL+RL NoS <= 1.5 x Oracle's"]
    tie = good | {"IL+RL (RGB+Segm.)": _row(0.859, std=0.004)}
    failed = {name for name, _, ok in paper_targets(tie) if not ok}
    assert failed == {"IL+RL (RGB+Segm.) >= 0.88", "IL+RL gain over IL >= +0.02 and > 2 x seed std",
                      "the paper's five orderings"}
