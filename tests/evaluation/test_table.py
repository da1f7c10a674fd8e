"""Evaluation rows, ground-truth annotations and the results files."""
import json

import numpy as np
import pytest
import torch

from esd_lib.agent.episodes import OraclePolicy, run_episodes
from esd_lib.agent.navigation import start_split
from esd_lib.agent.policy import NavPolicy
from esd_lib.config import PolicyConfig
from esd_lib.core.runtime import seed_everything
from esd_lib.evaluation.caption_metrics import caption_metrics
from esd_lib.evaluation.methods import PAPER_METHODS, REGISTRY, TABLE_METHODS
from esd_lib.evaluation.statistics import clustered_se
from esd_lib.evaluation.table import (
    METHODS,
    PAPER_TABLE,
    Run,
    aggregate,
    baseline_runs,
    check_paper_order,
    compare,
    evaluate_runs,
    evaluation_starts,
    ground_truth,
    judge_orderings,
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
    assert set(rows) == {"Stay", "Random", "Look around", "Look around + climb", "Look around, then probe",
                         "Best within one move (privileged)", "Nearest band (privileged)", "Oracle"}
    # probing ends at the best view seen, the start position's 8 among them
    assert rows["Look around, then probe"]["SoL"] >= rows["Look around"]["SoL"] - 1e-9
    stay = rows["Stay"]
    starts = evaluation_starts(worlds, "test")
    expected = np.mean([worlds[w].score[v] for w, v in starts])
    assert stay["NoS"] == 0 and stay["stop_rate"] == 1.0 and stay["SoL"] == pytest.approx(expected, rel=1e-6)
    per_start = np.array([worlds[w].score[v] / worlds[w].s_max for w, v in starts])
    assert stay["SoL/s_max_se"] == pytest.approx(per_start.std(ddof=1) / np.sqrt(len(per_start)), rel=1e-6)
    assert stay["SoL/s_max stopped"] == pytest.approx(stay["SoL/s_max"])
    assert stay["stopped_at_start"] == 1.0 and stay["NoS_median"] == 0 and stay["NoS_p90"] == 0
    rooms = np.array([worlds[w].room_id for w, _ in starts])
    assert stay["SoL/s_max_se_rooms"] == pytest.approx(clustered_se(per_start, rooms), rel=1e-6)
    means = np.array([worlds[w].score.mean() for w, _ in starts])
    s_max = np.array([worlds[w].s_max for w, _ in starts])
    sol = np.array([worlds[w].score[v] for w, v in starts])
    assert stay["contrast"] == pytest.approx(np.mean((sol - means) / (s_max - means)), rel=1e-5)
    assert rows["Oracle"]["in_band"] == 1.0 and rows["Oracle"]["contrast"] == pytest.approx(1.0)
    assert rows["Oracle"]["stopped_at_start"] == pytest.approx(np.mean([worlds[w].best == v for w, v in starts]))
    # Look around equals a direct computation from the scores: the best of the start position's 8 views
    direct = np.mean([worlds[w].score[v // 8 * 8:v // 8 * 8 + 8].max() / worlds[w].s_max for w, v in starts])
    assert rows["Look around"]["SoL/s_max"] == pytest.approx(direct, rel=1e-6)
    assert compare(rows, "Look around", "Stay").verdict == "holds"
    assert compare(rows, "Oracle", "Nearest band (privileged)").diff >= 0


def test_a_policy_that_never_stops_has_stop_rate_zero(worlds):
    seed_everything(0)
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
    assert out["SoL"] == pytest.approx(0.3) and out["SoL_std"] == pytest.approx(np.std([0.2, 0.4], ddof=1))


def test_write_results_files(worlds, tmp_path):
    seed_everything(0)
    net = NavPolicy(PolicyConfig(image_size=16))
    base = evaluate_runs(baseline_runs(worlds), metrics=PY_METRICS)
    learned = evaluate_runs([Run("IL", net, worlds)], metrics=PY_METRICS)["IL"]
    results = {m: learned for m in METHODS if m not in base} | base
    paths = write_results(results, tmp_path, meta={"preset": "test", "comparisons": [{"diff": 0.1}]})
    data = json.loads(paths["json"].read_text())
    assert list(data) == list(METHODS)
    assert not any(k.startswith("_") for r in data.values() for k in r)  # per-start values stay out
    assert json.loads(paths["meta"].read_text())["comparisons"] == [{"diff": 0.1}]
    assert {"stopped_at_start", "in_band", "NoS_median", "NoS_p90", "contrast", "SoL/s_max_se_rooms"} <= set(
        data["Look around"])
    assert {"NoS", "SoL*", "SoL", "SoL/s_max", "stop_rate", "SoL/s_max stopped", "SoL_se", "SoL/s_max_se"} <= set(
        data["Oracle"])
    md = paths["md"].read_text()
    assert "IL+RL (RGB+Segm.)" in md and "Oracle †" in md and "Nearest band (privileged) †" in md
    assert "The paper" in md and f"{PAPER_TABLE['Random'][0]:.2f}" in md
    assert paths["csv"].read_text().splitlines()[0].startswith("method,NoS,NoS*,SoL*,SoL,SoL/s_max,stop_rate")
    broken = check_paper_order(results)
    assert "Oracle on top" not in broken
    with pytest.raises(ValueError, match="lack the rows"):
        write_results({"Random": base["Random"]}, tmp_path)


ROOMS = np.repeat(np.array([f"room{g}" for g in range(6)]), 50)
NOISE = np.random.default_rng(0).normal(0, 0.05, size=300)


def _row(sol, nos=5.0, std=None, jitter=0.0):
    """A row whose per-start values are ``sol`` plus a noise shared by every row (paired differences
    are then exact) plus ``jitter`` times a room effect of this row's own."""
    room_effect = np.random.default_rng(int(sol * 1000)).normal(0, 1, size=6)
    per_start = sol + NOISE + jitter * np.repeat(room_effect - room_effect.mean(), 50)
    row = {"SoL/s_max": sol, "NoS": nos, "SoL/s_max_se": 0.003,
           "_starts": {"room": ROOMS, "SoL/s_max": per_start, "contrast": per_start}}
    return row if std is None else row | {"SoL/s_max_std": std}


def test_paper_targets_pass_and_fail():
    good = {"Stay": _row(0.65, 0), "Random": _row(0.651, 28), "IL (RGB)": _row(0.84), "IL (Segm.)": _row(0.85),
            "IL (RGB+Segm.)": _row(0.86, std=0.004), "IL (RGB+oracle Segm.)": _row(0.86), "RL (RGB+Segm.)": _row(0.71),
            "IL+RL (RGB+Segm.)": _row(0.89, 6.0, std=0.005), "Oracle": _row(1.0, 9.4)}
    assert all(ok for _, _, ok in paper_targets(good)), paper_targets(good)
    assert check_paper_order(good) == []
    # a gain of +0.03 whose rooms disagree has an interval containing 0; NoS above 1.5 x Oracle's fails
    bad = good | {"IL+RL (RGB+Segm.)": _row(0.89, 15.0, std=0.02, jitter=0.2)}
    failed = [name for name, _, ok in paper_targets(bad) if not ok]
    assert failed == ["IL+RL gain over IL >= +0.02, interval above 0", "IL+RL NoS <= 1.5 x Oracle's",
                      "the paper's five orderings hold"]
    assert compare(bad, "IL+RL (RGB+Segm.)", "IL (RGB+Segm.)").verdict == "tie"
    tie = good | {"IL+RL (RGB+Segm.)": _row(0.86, std=0.004)}
    failed = {name for name, _, ok in paper_targets(tie) if not ok}
    assert failed == {"IL+RL (RGB+Segm.) >= 0.88", "IL+RL gain over IL >= +0.02, interval above 0",
                      "the paper's five orderings hold"}
    assert [o.verdict for o in judge_orderings(tie)] == ["holds", "holds", "holds", "tie", "holds"]


def test_compare_needs_per_start_values():
    with pytest.raises(ValueError, match="no per-start values"):
        compare({"A": {"SoL/s_max": 0.8}, "B": _row(0.7)}, "A", "B")


def test_the_registry_holds_the_papers_rows():
    assert PAPER_METHODS == tuple(PAPER_TABLE)
    assert set(TABLE_METHODS) >= {"Look around", "Look around + climb", "Best within one move (privileged)",
                                  "Nearest band (privileged)"}
    assert {m for m in REGISTRY if REGISTRY[m].privileged} == {
        "Best within one move (privileged)", "Nearest band (privileged)", "Oracle"}
    assert len({m.colour for m in REGISTRY.values()}) == len(REGISTRY)  # one colour per method
