"""Do dask workers pay? Notebooks 04 and 05 with one worker and with two, side by side. One JSON line.

    .venv/bin/python benchmarks/bench_workers.py [--preset quick] [--workers 1 2] [--set KEY=VALUE ...]

What is measured: for each worker count in turn, ``reproduce --only 04 05`` into a fresh run folder
(so every job trains from scratch; the caches are shared and should be built first, e.g. by
``make reproduce``), with the same settings. Per count it prints the two notebooks' wall seconds and
their training-job cells (from the run's ``timings.json``) and each job's seconds and where it ran
(``training_jobs.json``). ``ratio`` is the wall time of notebooks 04 + 05 with the last count over the
first (issue 32 asks for at most 0.7 with 2 workers against 1); ``job_cpu_ratio`` is each job's
CPU seconds on a worker over its CPU seconds in the notebook's own loop (at most 1.1: a job costs
the same wherever it runs), ``job_wall_ratio`` the same in wall seconds, which other load on the
machine inflates (``load_avg``: compare wall times only on an idle machine). The checkpoints of
the two runs are compared too: they must be bitwise equal.
"""
from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import tempfile
import time
from pathlib import Path

from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.core.timings import TIMINGS, TRAINING_JOBS
from esd_lib.reproduce import reproduce


def checkpoint_digests(run_dir: Path) -> dict[str, str]:
    """sha256 of the model weights in every best.pt under the run's checkpoints, by relative path
    (the weights only: the metadata holds each run's own timings)."""
    out = {}
    for p in sorted((run_dir / "checkpoints").rglob("best.pt")):
        state, _ = load_checkpoint(p)
        digest = hashlib.sha256()
        for name, tensor in sorted(state["model"].items()):
            digest.update(name.encode() + tensor.numpy().tobytes())
        out[str(p.relative_to(run_dir))] = digest.hexdigest()[:16]
    return out


def one_count(preset: str, workers: int, overrides: list[str], root: Path) -> dict:
    """Notebooks 04 and 05 with ``workers`` into a fresh folder under ``root``: seconds and jobs."""
    run_dir = root / f"workers-{workers}"
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):  # reproduce prints the table; one JSON line here
        reproduce(preset, run_dir, only=["04", "05"], overrides=overrides, workers=workers)
    wall = time.perf_counter() - t0
    timings = json.loads((run_dir / TIMINGS).read_text())
    jobs = json.loads((run_dir / TRAINING_JOBS).read_text())
    return {"wall_s": round(wall, 1),
            "notebooks_s": {n: e["seconds"] for n, e in timings["notebooks"].items()},
            "slowest_cell_s": {n: max(c["seconds"] for c in e["cells"]) for n, e in timings["notebooks"].items()},
            "jobs_s": {k: j["seconds"] for k, j in jobs.items()},
            "jobs_cpu_s": {k: j["cpu_seconds"] for k, j in jobs.items()},
            "where": sorted({j["where"] for j in jobs.values()}),
            "checkpoints": checkpoint_digests(run_dir)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts, in turn")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--keep", default=None, help="run folders here (kept) instead of a temporary folder")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-workers-") as tmp:
        root = Path(args.keep or tmp)
        runs = {w: one_count(args.preset, w, args.overrides, root) for w in args.workers}
    first, last = runs[args.workers[0]], runs[args.workers[-1]]
    serial, serial_cpu = first["jobs_s"], first["jobs_cpu_s"]
    print(json.dumps({
        "bench": "workers", "preset": args.preset, "overrides": args.overrides, "cpus": os.cpu_count(),
        "load_avg": round(os.getloadavg()[0], 2),
        "runs": {str(w): {k: v for k, v in r.items() if k != "checkpoints"} for w, r in runs.items()},
        "ratio": round(sum(last["notebooks_s"].values()) / sum(first["notebooks_s"].values()), 3),
        "job_wall_ratio": {k: round(s / serial[k], 2) for k, s in last["jobs_s"].items() if serial.get(k)},
        "job_cpu_ratio": {k: round(s / serial_cpu[k], 2) for k, s in last["jobs_cpu_s"].items() if serial_cpu.get(k)},
        "checkpoints_equal": first["checkpoints"] == last["checkpoints"],
    }))


if __name__ == "__main__":
    main()
