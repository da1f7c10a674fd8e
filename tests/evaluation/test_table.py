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
    aggregate,
    baseline_rows,
    check_paper_order,
    evaluate_policy,
    evaluation_starts,
    ground_truth,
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


def test_oracle_beats_random_and_reaches_s_max(worlds):
    rows = baseline_rows(worlds, seeds=(0, 1), metrics=PY_METRICS)
    assert rows["Oracle"]["SoL/s_max"] == pytest.approx(1.0)
    assert rows["Oracle"]["SoL"] > rows["Random"]["SoL"]
    assert rows["Oracle"]["CIDEr"] > rows["Random"]["CIDEr"]
    assert rows["Random"]["seeds"] == 2 and "SoL_std" in rows["Random"]


def test_caption_columns_equal_a_direct_metric_call(worlds):
    row = evaluate_policy(OraclePolicy(), worlds, metrics=PY_METRICS)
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
    base = baseline_rows(worlds, metrics=PY_METRICS)
    learned = evaluate_policy(net, worlds, metrics=PY_METRICS)
    results = {m: learned for m in METHODS if m not in base} | base
    paths = write_results(results, tmp_path, extra={"preset": "test"})
    data = json.loads(paths["json"].read_text())
    assert list(data) == list(METHODS)
    assert {"NoS", "SoL*", "SoL", "SoL/s_max"} <= set(data["Oracle"])
    md = paths["md"].read_text()
    assert "IL+RL (RGB+Segm.)" in md and "The paper" in md and f"{PAPER_TABLE['Random'][0]:.2f}" in md
    assert paths["csv"].read_text().splitlines()[0].startswith("method,NoS,NoS*,SoL*,SoL")
    broken = check_paper_order(results)
    assert "Oracle on top" not in broken
    with pytest.raises(ValueError, match="lack the rows"):
        write_results({"Random": base["Random"]}, tmp_path)
