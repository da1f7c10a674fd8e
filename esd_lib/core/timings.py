"""Where a run's time goes: ``<run>/timings.json``, written by every ``reproduce``.

Three sources, each recorded where the time is spent:

* the notebooks' cells: papermill stores each executed cell's wall time in its metadata
  (``cell.metadata.papermill.duration``), read here from the executed ``<run>/notebooks/*.ipynb``;
* the training jobs of notebooks 04 and 05: :func:`record_training_jobs` adds each finished job's
  seconds (and whether it ran in the notebook's kernel or on a dask worker) to
  ``<run>/training_jobs.json``;
* the machine: its cores and processor, so a time read later says what it was measured on.

:func:`write_timings` merges them into ``timings.json`` (a notebook not run this time keeps its last
entry, so ``--only 04`` after a full run still leaves a whole series) and returns it;
:func:`slowest_cells` gives the cells worth looking at first.
"""
from __future__ import annotations

import datetime as dt
import json
import os
import platform
from pathlib import Path

from esd_lib.core.cache import atomic_write

TIMINGS = "timings.json"
TRAINING_JOBS = "training_jobs.json"


def _write_json(path: Path, data) -> None:
    atomic_write(path, lambda f: f.write((json.dumps(data, indent=1) + "\n").encode()))


def _read_json(path: Path, default):
    """The JSON in ``path``; ``default`` when it is missing or unreadable (timings are a record, never
    a reason to fail a run: a damaged file is replaced by the next write)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return default


def machine() -> dict:
    """The machine a time was measured on: cores, processor, platform."""
    cpu = platform.processor()
    try:  # platform.processor() is often empty on Linux: the model name is in /proc/cpuinfo
        cpu = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                   if line.startswith("model name")) or cpu
    except (OSError, StopIteration):
        pass
    return {"cores": os.cpu_count(), "cpu": cpu, "platform": platform.platform()}


def cell_timings(ipynb: Path | str) -> list[dict]:
    """The code cells of an executed notebook with their wall time: ``[{"cell": i, "seconds": s,
    "source": first line}]`` in notebook order (``i`` counts code cells from 1, as papermill's error
    messages do). Cells without a recorded duration (not reached) are left out."""
    nb = json.loads(Path(ipynb).read_text())
    out, index = [], 0
    for cell in nb.get("cells", []):
        if cell.get("cell_type") != "code":
            continue
        index += 1
        seconds = cell.get("metadata", {}).get("papermill", {}).get("duration")
        if seconds is None:
            continue
        source = "".join(cell.get("source", "")).strip().splitlines()
        lines = [s for s in source if s.strip() and not s.lstrip().startswith("#")] or source or [""]
        out.append({"cell": index, "seconds": round(float(seconds), 2), "source": lines[0][:100]})
    return out


def record_training_jobs(run_dir: Path | str, results: list[dict], where: str) -> None:
    """Add finished training jobs' times to ``<run_dir>/training_jobs.json``, keyed by method and seed.

    Args:
        results: :func:`esd_lib.pipeline.run_training_job`'s dicts (``method``, ``seed``, ``seconds``;
            one with ``reused`` True was finished already and keeps its recorded training time).
        where: ``"kernel"`` (the notebook's own loop) or ``"worker"`` (a dask worker process).
    """
    path = Path(run_dir) / TRAINING_JOBS
    jobs = _read_json(path, {})
    if not isinstance(jobs, dict):
        jobs = {}
    for r in results:
        key = f"{r['method']} / seed {r['seed']}"
        if r.get("reused") and key in jobs:  # loaded, not trained: the record keeps what training took
            continue
        jobs[key] = {
            "method": r["method"], "seed": r["seed"], "seconds": round(float(r["seconds"]), 2), "where": where,
            "finished": dt.datetime.now().isoformat(timespec="seconds")}
        if "cpu_seconds" in r:  # the job's own CPU time: what it cost, whatever else ran on the machine
            jobs[key]["cpu_seconds"] = round(float(r["cpu_seconds"]), 2)
        if "peak_rss_mib" in r:  # the high-water mark of the process that ran it (kernel or worker)
            jobs[key]["peak_rss_mib"] = round(float(r["peak_rss_mib"]), 1)
    _write_json(path, jobs)


def write_timings(run_dir: Path | str, notebooks: dict[str, float], preset: str) -> dict:
    """Merge this run's notebooks (name -> wall seconds; their cells are read from
    ``<run_dir>/notebooks/<name>.ipynb``) into ``<run_dir>/timings.json`` and return its content."""
    run_dir = Path(run_dir)
    path = run_dir / TIMINGS
    old = _read_json(path, {})
    entries = old.get("notebooks", {}) if isinstance(old, dict) and old.get("preset") == preset else {}
    now = dt.datetime.now().isoformat(timespec="seconds")
    for name, seconds in notebooks.items():
        ipynb = run_dir / "notebooks" / f"{name}.ipynb"
        cells = cell_timings(ipynb) if ipynb.exists() else []
        entries[name] = {"seconds": round(float(seconds), 2), "finished": now, "cells": cells}
    timings = {"preset": preset, "written": now, "machine": machine(),
               "series_seconds": round(sum(e["seconds"] for e in entries.values()), 2),
               "notebooks": dict(sorted(entries.items())),
               "training_jobs": _read_json(run_dir / TRAINING_JOBS, {})}
    _write_json(path, timings)
    return timings


def slowest_cells(timings: dict, n: int = 5) -> list[dict]:
    """The ``n`` slowest cells of a :func:`write_timings` record: ``{"notebook", "cell", "seconds", "source"}``."""
    cells = [{"notebook": name, **c} for name, entry in timings.get("notebooks", {}).items() for c in entry["cells"]]
    return sorted(cells, key=lambda c: -c["seconds"])[:n]
