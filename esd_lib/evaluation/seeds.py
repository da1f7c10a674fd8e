"""A training seed as a unit of work, and the table made from the seeds a run folder holds.

A paper seed takes over an hour on a laptop, so each seed is run, finished and kept on its own::

    python -m esd_lib reproduce --preset paper --seeds 1 --out runs/paper   # -> runs/paper/seeds/1/
    python -m esd_lib table runs/paper          # -> runs/paper/results.{json,csv,md} from seeds/*/

A seed folder is complete or absent: :func:`write_seed_folder` assembles it in a temporary folder
and renames it into place once the series has run. It holds

* ``results.json`` / ``results_extra.json``: that seed's rows on the test starts;
* ``results_starts.npz``: each row's per-start SoL / s_max and contrast, the starts and their
  rooms (for paired comparisons across seeds);
* ``results_meta.json``: the commit, preset, each learned row's run key, each training job's
  seconds and peak memory, each notebook's seconds, and notebook 06's own record.

:func:`table_from_seeds` refuses seeds whose run keys differ (other training settings, network or
checkpoint format) and reports each row as the mean ± sd over the seeds that have it, with paired
intervals over the (start, seed) pairs clustered by room.
"""
from __future__ import annotations

import datetime as dt
import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esd_lib.config import RunConfig
from esd_lib.core.cache import REPO, CacheError, atomic_savez, atomic_write_text, load_npz
from esd_lib.core.checkpoints import differences, load_checkpoint
from esd_lib.evaluation.methods import LEARNED_METHODS, REGISTRY, TABLE_METHODS, YARDSTICKS
from esd_lib.evaluation.statistics import clustered_se
from esd_lib.evaluation.table import PAIRED_KEYS, compare, judge_orderings, public, write_results
from esd_lib.evaluation.trained import check_trained, expected_policy, trainer_settings
from esd_lib.train import il, lookahead, rl

#: What a complete seed folder holds.
SEED_FILES = ("results.json", "results_extra.json", "results_starts.npz", "results_meta.json")
STARTS_FILE = "results_starts.npz"
#: The key of ``results_starts.npz`` (bumped when its layout changes).
STARTS_KEY = "per-start values, format 1"
#: Each trainer's checkpoint format: part of a row's run key, so a change of training code that
#: bumps it makes committed seeds stale.
FORMATS = {"il": il.CHECKPOINT_FORMAT, "lookahead": lookahead.CHECKPOINT_FORMAT, "rl": rl.RL_FORMAT,
           "il+rl": rl.RL_FORMAT}


class SeedError(ValueError):
    """A seed folder is incomplete or damaged, or seeds that cannot be pooled."""


# ----------------------------------------------------------------------------- run keys
def _plain(d):
    return json.loads(json.dumps(d))


def expected_run_keys(config: RunConfig) -> dict[str, dict]:
    """``{learned row: run key}`` that ``config`` gives, the seed left out: the trainer's settings,
    the network and the checkpoint format (what must be equal for seeds to be pooled)."""
    out = {}
    for m in LEARNED_METHODS:
        settings = trainer_settings(config, m, 0).run_key()
        settings.pop("seed")
        out[m] = _plain({"settings": settings, "policy": expected_policy(config, m),
                         "format": FORMATS[REGISTRY[m].training]})
    return out


def recorded_run_keys(run_dir: Path, seed: int, config: RunConfig) -> dict[str, dict]:
    """``{learned row: run key}`` as the checkpoints of ``seed`` in ``run_dir`` record it (the seed
    left out); each must be a finished run of ``config`` (TrainedMismatch naming what differs)."""
    out = {}
    for m in LEARNED_METHODS:
        folder = Path(run_dir) / "checkpoints" / REGISTRY[m].folder / f"seed{seed}"  # pipeline.checkpoint_dir
        check_trained(folder, m, seed, config)
        meta = load_checkpoint(folder / ("best.pt" if (folder / "best.pt").is_file() else "last.pt"))[1]
        settings = dict(meta["run_key"]["config"])
        settings.pop("seed", None)
        out[m] = _plain({"settings": settings, "policy": meta["run_key"]["policy"], "format": meta.get("format")})
    return out


def key_differences(a: dict, b: dict) -> list[str]:
    """"row: dotted.key" for every entry in which two ``{row: run key}`` differ."""
    out = []
    for m in sorted(set(a) | set(b)):
        out += [f"{m}: {d}" for d in differences(a.get(m), b.get(m))]
    return out


# ----------------------------------------------------------------------------- per-start values
def write_starts(results: dict[str, dict], out_dir: Path | str, starts: np.ndarray) -> Path:
    """``out_dir/results_starts.npz``: for every row of ``results`` with per-start values
    (:func:`~esd_lib.evaluation.table.evaluate_runs`), its ``SoL/s_max`` and ``contrast`` (N,) on the
    test ``starts`` (N, 2) (world index, viewpoint), and the starts' rooms (N,)."""
    rows = [m for m, r in results.items() if "_starts" in r]
    if not rows:
        raise ValueError("no row has per-start values: pass the rows of evaluate_runs")
    rooms = results[rows[0]]["_starts"]["room"]
    starts = np.asarray(starts, np.int64).reshape(-1, 2)
    if len(starts) != len(rooms):
        raise ValueError(f"{len(starts)} starts for {len(rooms)} per-start values")
    arrays = {"rows": np.array(rows), "room": np.asarray(rooms).astype(str), "start": starts}
    for i, m in enumerate(rows):
        if not np.array_equal(results[m]["_starts"]["room"], rooms):
            raise ValueError(f"row {m!r} was not run on the same starts as {rows[0]!r}")
        for k in PAIRED_KEYS:
            arrays[f"{i}/{k}"] = np.asarray(results[m]["_starts"][k], np.float64)
    return atomic_savez(Path(out_dir) / STARTS_FILE, STARTS_KEY, arrays)


def read_starts(path: Path | str) -> tuple[dict[str, dict[str, np.ndarray]], np.ndarray, np.ndarray]:
    """(``{row: {"SoL/s_max", "contrast"}}``, rooms (N,), starts (N, 2)) of a ``results_starts.npz``;
    SeedError naming the file when it is missing, damaged or of another format."""
    try:
        arrays = load_npz(Path(path), STARTS_KEY)
        rows = [str(m) for m in arrays["rows"]]
        values = {m: {k: arrays[f"{i}/{k}"] for k in PAIRED_KEYS} for i, m in enumerate(rows)}
        return values, arrays["room"], arrays["start"]
    except (CacheError, KeyError) as err:
        raise SeedError(f"{path}: {err}; rerun the seed's notebook 06") from None


# ----------------------------------------------------------------------------- seed folders
def git_commit(repo: Path = REPO) -> str:
    """The repository's commit (``+changes`` when the work tree differs from it), or "unknown"."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=30,
                              check=True).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        return commit + ("+changes" if git("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _read(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise SeedError(f"{path} cannot be read ({err})") from None


def write_seed_folder(run_dir: Path | str, config: RunConfig,
                      notebook_seconds: dict[str, float] | None = None) -> Path:
    """``run_dir/seeds/<seed>/`` from what the run of one seed left in ``run_dir`` (notebook 06's
    table and per-start values, the training jobs' records, the checkpoints' run keys), written
    whole or not at all: assembled beside it, then renamed into place (an older one is replaced).
    ``notebook_seconds``: the notebooks this seed's run executed and their seconds (default: all of
    ``run_dir/timings.json``, which also holds notebooks an earlier ``--only`` run executed)."""
    run_dir = Path(run_dir)
    if len(config.seeds) != 1:
        raise SeedError(f"a seed folder holds one seed; this run has seeds {list(config.seeds)}")
    seed = config.seeds[0]
    for name in ("results.json", "results_extra.json", STARTS_FILE, "results_meta.json"):
        if not (run_dir / name).is_file():
            raise SeedError(f"{run_dir / name} is missing: run notebook 06 for seed {seed} first")
    read_starts(run_dir / STARTS_FILE)  # refuse a damaged file now, not when the table is made
    table = _read(run_dir / "results_meta.json")
    if table.get("seeds") != [seed]:
        raise SeedError(f"{run_dir / 'results_meta.json'} is the table of seeds {table.get('seeds')}, not of seed "
                        f"{seed}: run notebook 06 for seed {seed} first")
    jobs = _read(run_dir / "training_jobs.json") if (run_dir / "training_jobs.json").is_file() else {}
    timings = _read(run_dir / "timings.json") if (run_dir / "timings.json").is_file() else {}
    meta = {"seed": seed, "preset": config.name, "commit": git_commit(), "made": dt.datetime.now().isoformat(
            timespec="seconds"), "run_keys": recorded_run_keys(run_dir, seed, config),
            "training_jobs": {k: v for k, v in jobs.items() if v.get("seed") == seed},
            "notebook_seconds": ({k: round(float(v), 2) for k, v in notebook_seconds.items()}
                                 if notebook_seconds is not None else
                                 {k: v.get("seconds") for k, v in (timings.get("notebooks") or {}).items()}),
            "table": table}
    seeds = run_dir / "seeds"
    seeds.mkdir(parents=True, exist_ok=True)
    tmp, final, old = seeds / f".{seed}.tmp-{os.getpid()}", seeds / str(seed), seeds / f".{seed}.old-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    for name in ("results.json", "results_extra.json", STARTS_FILE):
        shutil.copy2(run_dir / name, tmp / name)
    atomic_write_text(tmp / "results_meta.json", json.dumps(meta, indent=1) + "\n")
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return final


@dataclass
class SeedRun:
    """One seed folder read back."""

    seed: int
    rows: dict[str, dict]
    """Its rows (results.json and results_extra.json)."""
    values: dict[str, dict[str, np.ndarray]]
    """Per-start values of the rows that have them."""
    rooms: np.ndarray
    starts: np.ndarray
    meta: dict


def read_seed(folder: Path) -> SeedRun:
    """A seed folder; SeedError naming what is missing or damaged."""
    missing = [n for n in SEED_FILES if not (folder / n).is_file()]
    if missing:
        raise SeedError(f"seed folder {folder} lacks {missing}: delete it and rerun the seed")
    meta = _read(folder / "results_meta.json")
    values, rooms, starts = read_starts(folder / STARTS_FILE)
    rows = {**_read(folder / "results.json"), **_read(folder / "results_extra.json")}
    if meta.get("seed") != int(folder.name):
        raise SeedError(f"{folder} holds seed {meta.get('seed')}, not {folder.name}")
    return SeedRun(int(folder.name), rows, values, rooms, starts, meta)


def read_seeds(run_dir: Path | str) -> list[SeedRun]:
    """Every ``run_dir/seeds/<n>/``, in seed order; SeedError when there is none."""
    root = Path(run_dir) / "seeds"
    folders = sorted((p for p in root.glob("*") if p.is_dir() and p.name.isdigit()), key=lambda p: int(p.name))
    if not folders:
        raise SeedError(f"no seed folders in {root}: run `python -m esd_lib reproduce --preset paper --seeds 0 "
                        f"--out {run_dir}` first")
    return [read_seed(f) for f in folders]


# ----------------------------------------------------------------------------- the table
def check_poolable(seeds: list[SeedRun]) -> None:
    """SeedError unless the seeds share preset, run keys and test starts (naming what differs)."""
    first = seeds[0]
    for s in seeds[1:]:
        if s.meta.get("preset") != first.meta.get("preset"):
            raise SeedError(f"seed {s.seed} is of preset {s.meta.get('preset')!r}, seed {first.seed} of "
                            f"{first.meta.get('preset')!r}")
        differing = key_differences(first.meta.get("run_keys") or {}, s.meta.get("run_keys") or {})
        if differing:
            raise SeedError(f"seeds {first.seed} and {s.seed} were trained with other run keys "
                            f"({'; '.join(differing[:5])}); rerun one of them with the other's code and settings")
        if not (np.array_equal(s.starts, first.starts) and np.array_equal(s.rooms, first.rooms)):
            raise SeedError(f"seeds {first.seed} and {s.seed} were evaluated on other test starts")


def pooled_row(seeds: list[SeedRun], method: str) -> dict:
    """A row over the seeds that have it: each column's mean and ``_std`` (ddof = 1), ``seeds`` (the
    seeds, "0,1,2"), the room-clustered standard error of SoL / s_max over the (start, seed) pairs
    and ``_starts`` (those pairs) when every seed has its per-start values."""
    have = [s for s in seeds if method in s.rows]
    rows = [s.rows[method] for s in have]
    columns = [k for k in rows[0] if not k.endswith("_std") and isinstance(rows[0][k], (int, float))
               and not isinstance(rows[0][k], bool) and k not in ("seeds",)]
    out = {}
    for k in columns:
        vals = np.array([r.get(k, np.nan) for r in rows], np.float64)
        out[k] = float(np.nanmean(vals)) if not np.all(np.isnan(vals)) else float("nan")
        if len(rows) > 1 and not k.endswith("_se") and not k.endswith("_se_rooms"):
            out[f"{k}_std"] = float(np.nanstd(vals, ddof=1)) if np.isfinite(out[k]) else float("nan")
    out["seeds"] = ",".join(str(s.seed) for s in have)
    if len(have) == len(seeds) and all(method in s.values for s in have):
        rooms = np.concatenate([s.rooms for s in have])
        pairs = {k: np.concatenate([s.values[method][k] for s in have]) for k in PAIRED_KEYS}
        out["SoL/s_max_se_rooms"] = clustered_se(pairs["SoL/s_max"], rooms)
        out["_starts"] = {"room": rooms, **pairs}
    return out


def table_from_seeds(run_dir: Path | str, out_dir: Path | str | None = None) -> tuple[dict, dict]:
    """Pool ``run_dir/seeds/*`` into ``out_dir`` (default ``run_dir``): ``results.{json,csv,md}``
    (:data:`~esd_lib.evaluation.methods.TABLE_METHODS`), ``results_extra.json`` and
    ``results_meta.json`` (seeds, commits, run keys, paired comparisons and the paper's orderings
    on the (start, seed) pairs). Returns (rows with per-start pairs, meta)."""
    seeds = read_seeds(run_dir)
    check_poolable(seeds)
    names = list(dict.fromkeys(m for s in seeds for m in s.rows))
    results = {m: pooled_row(seeds, m) for m in names}
    missing = [m for m in TABLE_METHODS if m not in results]
    if missing:
        raise SeedError(f"the seeds lack the rows {missing}: they were made by older code; rerun them")
    learned = [m for m in LEARNED_METHODS if m in TABLE_METHODS and "_starts" in results[m]]
    comparisons = [compare(results, m, y) for m in learned for y in YARDSTICKS if "_starts" in results[y]]
    paired_rows = [m for m, r in results.items() if "_starts" in r]
    orderings = judge_orderings({m: results[m] for m in paired_rows}) if set(TABLE_METHODS) <= set(paired_rows) else []
    first = seeds[0]
    meta = {"preset": first.meta.get("preset"), "seeds": [s.seed for s in seeds],
            "commits": {str(s.seed): s.meta.get("commit") for s in seeds},
            "test starts": int(len(first.starts)), "pairs": int(len(first.starts) * len(seeds)),
            "rooms": int(len(np.unique(first.rooms))), "run_keys": first.meta.get("run_keys"),
            "table_of_each_seed": {str(s.seed): {k: s.meta["table"].get(k) for k in ("protocol", "metrics",
                                                                                    "rl_selection")}
                                   for s in seeds},
            "comparisons": [c.to_dict() for c in comparisons],
            "orderings": {o.name: {"verdict": o.verdict, "pairs": [p.to_dict() for p in o.pairs]}
                          for o in orderings}}
    out_dir = Path(out_dir) if out_dir is not None else Path(run_dir)
    write_results({m: results[m] for m in TABLE_METHODS}, out_dir, meta=meta)
    extra = {m: public(r) for m, r in results.items() if m not in TABLE_METHODS}
    atomic_write_text(out_dir / "results_extra.json", json.dumps(extra, indent=1) + "\n")
    return results, meta
