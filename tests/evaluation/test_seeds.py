"""Seed folders and the table pooled from them (esd_lib.evaluation.seeds), on hand-made seeds."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.methods import LEARNED_METHODS, TABLE_METHODS
from esd_lib.evaluation.seeds import (
    SEED_FILES,
    SeedError,
    expected_run_keys,
    read_starts,
    table_from_seeds,
    write_starts,
)
from esd_lib.evaluation.statistics import paired_difference

ROOMS = np.array(["A", "A", "B", "B", "C", "C"])
STARTS = np.array([[0, 0], [0, 8], [1, 0], [1, 16], [2, 8], [2, 24]])
KEYS = {"IL (RGB)": {"settings": {"lr": 0.001, "epochs_hidden": 1}, "policy": {"hidden": 256}, "format": 1}}


def make_seed(root: Path, seed: int, offset: float, keys=KEYS, starts=STARTS) -> Path:
    """A seed folder as write_seed_folder leaves it: every table row has SoL/s_max = base + offset
    per start (base differs per row), with its per-start values."""
    run = root / f"run{seed}"
    run.mkdir(parents=True)
    results = {}
    for i, m in enumerate(TABLE_METHODS):
        values = 0.5 + 0.01 * i + offset + 0.001 * np.arange(len(ROOMS))
        results[m] = {"SoL/s_max": float(values.mean()), "NoS": 2.0 + i, "_starts": {
            "room": ROOMS, "SoL/s_max": values, "contrast": values - 0.5}}
    write_starts(results, run, starts)
    folder = root / "seeds" / str(seed)
    folder.mkdir(parents=True)
    shutil.copy2(run / "results_starts.npz", folder / "results_starts.npz")
    public = {m: {k: v for k, v in r.items() if not k.startswith("_")} for m, r in results.items()}
    (folder / "results.json").write_text(json.dumps(public))
    (folder / "results_extra.json").write_text("{}")
    (folder / "results_meta.json").write_text(json.dumps({
        "seed": seed, "preset": "paper", "commit": "abc", "run_keys": keys,
        "table": {"protocol": "p", "metrics": [], "rl_selection": []}}))
    return folder


def test_rows_are_the_mean_and_sd_over_seeds_with_the_seeds_named(tmp_path):
    make_seed(tmp_path, 0, 0.0)
    make_seed(tmp_path, 2, 0.1)
    results, meta = table_from_seeds(tmp_path)
    row = results["Stay"]
    base = 0.5 + 0.001 * np.arange(6).mean()
    assert row["SoL/s_max"] == pytest.approx(base + 0.05)  # (base + base + 0.1) / 2
    assert row["SoL/s_max_std"] == pytest.approx(np.std([base, base + 0.1], ddof=1))
    assert row["seeds"] == "0,2" and meta["seeds"] == [0, 2] and meta["pairs"] == 12
    written = json.loads((tmp_path / "results.json").read_text())
    assert written["Stay"]["seeds"] == "0,2"
    assert "| seeds |" in (tmp_path / "results.md").read_text()


def test_paired_intervals_use_the_start_seed_pairs_clustered_by_room(tmp_path):
    make_seed(tmp_path, 0, 0.0)
    make_seed(tmp_path, 1, 0.1)
    results, meta = table_from_seeds(tmp_path)
    kit, look = TABLE_METHODS.index("Learned (kit recipe)"), TABLE_METHODS.index("Look around")
    a = np.concatenate([0.5 + 0.01 * kit + o + 0.001 * np.arange(6) for o in (0.0, 0.1)])
    b = np.concatenate([0.5 + 0.01 * look + o + 0.001 * np.arange(6) for o in (0.0, 0.1)])
    want = paired_difference(a, b, np.concatenate([ROOMS, ROOMS]))
    got = next(c for c in meta["comparisons"] if c["better"] == "Learned (kit recipe)" and c["worse"] == "Look around")
    assert got["diff"] == pytest.approx(0.01 * (kit - look)) and got["starts"] == 12 and got["rooms"] == 3
    assert got["low"] == pytest.approx(want.low) and got["high"] == pytest.approx(want.high)
    assert {c["better"] for c in meta["comparisons"]} <= set(LEARNED_METHODS)


def test_seeds_with_other_run_keys_are_refused_naming_the_key(tmp_path):
    make_seed(tmp_path, 0, 0.0)
    other = {"IL (RGB)": {**KEYS["IL (RGB)"], "settings": {"lr": 0.01, "epochs_hidden": 1}}}
    make_seed(tmp_path, 1, 0.0, keys=other)
    with pytest.raises(SeedError, match=r"IL \(RGB\): settings\.lr"):
        table_from_seeds(tmp_path)


def test_seeds_on_other_starts_are_refused(tmp_path):
    make_seed(tmp_path, 0, 0.0)
    make_seed(tmp_path, 1, 0.0, starts=STARTS + 1)
    with pytest.raises(SeedError, match="other test starts"):
        table_from_seeds(tmp_path)


def test_an_incomplete_or_damaged_seed_folder_is_named(tmp_path):
    with pytest.raises(SeedError, match="no seed folders"):
        table_from_seeds(tmp_path)
    folder = make_seed(tmp_path, 0, 0.0)
    (folder / "results_extra.json").unlink()
    with pytest.raises(SeedError, match="lacks"):
        table_from_seeds(tmp_path)
    (folder / "results_extra.json").write_text("{}")
    (folder / "results_starts.npz").write_bytes(b"not a zip")
    with pytest.raises(SeedError, match="results_starts.npz"):
        table_from_seeds(tmp_path)


def test_per_start_values_round_trip(tmp_path):
    values = np.linspace(0, 1, 6)
    results = {"Stay": {"_starts": {"room": ROOMS, "SoL/s_max": values, "contrast": values * 2}},
               "Oracle": {"_starts": {"room": ROOMS, "SoL/s_max": values + 1, "contrast": values}}}
    path = write_starts(results, tmp_path, STARTS)
    read, rooms, starts = read_starts(path)
    assert np.array_equal(read["Oracle"]["SoL/s_max"], values + 1) and np.array_equal(read["Stay"]["contrast"],
                                                                                        values * 2)
    assert list(rooms) == list(ROOMS) and np.array_equal(starts, STARTS)
    with pytest.raises(ValueError, match="starts"):
        write_starts(results, tmp_path, STARTS[:3])


def test_a_change_of_paper_training_changes_the_run_keys():
    paper = expected_run_keys(load_config("paper"))
    assert set(paper) == set(LEARNED_METHODS) and all("seed" not in k["settings"] for k in paper.values())
    assert expected_run_keys(load_config("paper", ["seeds=1"])) == paper  # the seed is not part of it
    changed = expected_run_keys(load_config("paper", ["il.lr=0.01"]))
    assert changed["IL (RGB)"]["settings"]["lr"] == 0.01 and changed["IL (RGB)"] != paper["IL (RGB)"]


COMMITTED = REPO / "data" / "results" / "paper" / "seeds"


@pytest.mark.parametrize("folder", sorted(COMMITTED.glob("[0-9]*")), ids=lambda p: f"seed {p.name}")
def test_committed_paper_seeds_have_the_run_keys_of_the_current_paper_configuration(folder):
    """A change to paper-preset training (settings, network, checkpoint format) fails here until
    the committed seeds are re-run (README, "Results, paper preset")."""
    assert all((folder / n).is_file() for n in SEED_FILES)
    meta = json.loads((folder / "results_meta.json").read_text())
    wanted = expected_run_keys(load_config("paper", [f"seeds={folder.name}"]))
    assert meta["run_keys"] == wanted, f"seed {folder.name} was trained with other settings: re-run it"


def test_there_are_committed_paper_seeds():
    assert sorted(p.name for p in COMMITTED.glob("[0-9]*")), f"no paper seed folders in {COMMITTED}"


def test_a_seed_folder_records_the_notebooks_its_own_run_executed(tmp_path, monkeypatch):
    """reproduce --only 04 05 06 after a full run: timings.json holds all notebooks, the seed
    folder only the three this run executed (and all of timings.json when it is not told)."""
    import esd_lib.evaluation.seeds as seeds_module

    made = make_seed(tmp_path, 0, 0.0)
    run = tmp_path / "run0"
    for name in ("results.json", "results_extra.json"):
        shutil.copy2(made / name, run / name)
    (run / "results_meta.json").write_text(json.dumps({"seeds": [0], "protocol": "p"}))
    (run / "timings.json").write_text(json.dumps({"notebooks": {"00_environment": {"seconds": 30.0},
                                                                "04_imitation_learning": {"seconds": 9.0}}}))
    monkeypatch.setattr(seeds_module, "recorded_run_keys", lambda run_dir, seed, config: KEYS)
    config = load_config("paper", ["seeds=0"])
    folder = seeds_module.write_seed_folder(run, config, notebook_seconds={"04_imitation_learning": 12.345})
    meta = json.loads((folder / "results_meta.json").read_text())
    assert meta["notebook_seconds"] == {"04_imitation_learning": 12.35} and meta["run_keys"] == KEYS
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["results.json", "results_extra.json", "results_starts.npz", "results_meta.json"])
    meta = json.loads((seeds_module.write_seed_folder(run, config) / "results_meta.json").read_text())
    assert meta["notebook_seconds"] == {"00_environment": 30.0, "04_imitation_learning": 9.0}
