"""Resident memory of the heaviest step of a preset's series: imitation learning. One JSON line.

    .venv/bin/python benchmarks/bench_memory.py [--preset paper] [--epochs 1]

What is measured: the process's resident set size (RSS, from /proc) after each stage that
notebook 04 runs, in the order it runs them: the train worlds with the learned and the oracle
segmentation (as notebook 04 holds them: one load, the oracle list sharing its tables), the
demonstrations, then ``train_il`` of IL (RGB+Segm.) (the 6-channel input, the largest observation
bank) for ``--epochs`` epochs in a temporary run folder, validating on the train rooms' held-out
starts as the series does.
``peak_rss_mb`` is the kernel's high-water mark (``ru_maxrss``) at the end. The whole series'
peak is measured by ``/usr/bin/time -v python -m esd_lib reproduce ...`` (docs/benchmarks.md);
this script says which stage holds the memory.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import tempfile
import time
from pathlib import Path

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.config import load_config
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import load_worlds_by_segmentation
from esd_lib.train.il import train_il


def rss_mb() -> float:
    """Current resident set size of this process in MiB (Linux /proc)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status (Linux only)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--epochs", type=int, default=1)
    args = parser.parse_args()
    config = load_config(args.preset)
    out, t0 = {"preset": config.name, "stages": {}}, time.perf_counter()

    def stage(name: str) -> None:
        out["stages"][name] = {"rss_mb": round(rss_mb(), 1), "seconds": round(time.perf_counter() - t0, 1)}

    stage("start")
    worlds = load_worlds_by_segmentation(config, "train", ("learned", "oracle"))
    stage("train worlds, learned and oracle segmentation")
    train_worlds = worlds["learned"]
    demos = load_demonstrations(train_worlds, config.demos)
    select = evaluation_starts(train_worlds, "select")
    stage("demonstrations")
    il = dataclasses.replace(config.il, epochs=args.epochs, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        train_il(train_worlds, demos, train_worlds, select, il, run_dir=Path(tmp) / "il",
                 policy=dataclasses.replace(config.policy, variant="rgb+segm"))
    stage(f"IL (RGB+Segm.), {args.epochs} epoch(s)")
    out.update(train_rooms=len(train_worlds), viewpoints=sum(w.num_viewpoints for w in train_worlds),
               demonstrations=len(demos),
               peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
