"""What limits imitation learning? One IL (RGB+Segm.) training per setting, measured on unseen rooms.

    .venv/bin/python benchmarks/bench_il_study.py [--preset quick] [--out benchmarks/results/il_study.json]

Each variant changes one setting of the preset's run configuration (input size, demonstrations
per room, epochs, the expert's tie-break, the STOP weight, extra procedural training rooms; the
last is an extension beyond the paper's 100 train rooms) and trains IL (RGB+Segm.) with seed 0.
The checkpoint is selected on the train rooms' held-out starts; the figures are on the val/test
rooms' test starts (SoL / s_max, NoS, stop rate), beside Stay and Random on the same starts.
Writes the rows to ``--out`` (JSON) and prints one JSON line per variant. Notebook 04 shows the
table of the committed ``benchmarks/results/il_study.json``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.episodes import RandomPolicy, StayPolicy, run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import load_worlds
from esd_lib.train.il import train_il

VARIANTS = {  # name -> overrides of the preset
    "preset": [],
    "paper's band target (random)": ["demos.target=random"],
    "nearest band target": ["demos.target=nearest"],
    "100 trajectories per step (paper's K)": ["il.batch_trajectories=100"],
    "16 trajectories per step": ["il.batch_trajectories=16"],
    "image 64 px": ["policy.image_size=64"],
    "half the demonstrations": ["demos.per_room=HALF"],
    "twice the demonstrations": ["demos.per_room=TWICE"],
    "half the epochs": ["il.epochs=HALF"],
    "twice the epochs": ["il.epochs=TWICE"],
    "expert keeps its heading": ["demos.expert=keep-heading"],
    "STOP weight 0.3": ["il.stop_weight=0.3"],
    "STOP weight 3": ["il.stop_weight=3"],
    "batch normalisation": ["policy.norm=batch"],
    "+4 extra rooms per category": ["extra_train_per_category=PLUS4"],
}


def resolve(base, overrides):
    """Turn HALF / TWICE / PLUS4 into numbers relative to the preset."""
    out = []
    for item in overrides:
        key, _, value = item.partition("=")
        group, _, field = key.partition(".")
        if value in ("HALF", "TWICE", "PLUS4"):
            current = getattr(getattr(base, group), field) if field else getattr(base, group)
            value = str({"HALF": max(1, current // 2), "TWICE": current * 2, "PLUS4": current + 4}[value])
        out.append(f"{key}={value}")
    return out


def relative(episodes) -> dict:
    rel = episodes.sol / episodes.s_max
    return {"SoL/s_max": float(rel.mean()), "SoL/s_max_se": float(rel.std(ddof=1) / np.sqrt(len(rel))),
            "NoS": float(episodes.nos.mean()), "stop_rate": float(episodes.stopped.mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="applied to every variant")
    ap.add_argument("--only", nargs="*", default=None, help="variants to run (default: all)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "il_study.json")
    args = ap.parse_args()
    base = load_config(args.preset, args.overrides)
    val_worlds = load_worlds(base, "valtest")
    test = evaluation_starts(val_worlds, "test")
    rows = {"Stay": relative(run_episodes(StayPolicy(), val_worlds, test)),
            "Random": relative(run_episodes(RandomPolicy(), val_worlds, test, greedy=False, seed=0))}
    for name, row in rows.items():
        print(json.dumps({"variant": name, **row}), flush=True)
    for name, overrides in VARIANTS.items():
        if args.only and name not in args.only:
            continue
        config = load_config(args.preset, args.overrides + resolve(base, overrides))
        if overrides and config == base:  # e.g. the quick preset already uses this setting
            print(json.dumps({"variant": name, "same_as_preset": True}), flush=True)
            continue
        t0 = time.perf_counter()
        train_worlds = load_worlds(config, "train")
        demos = load_demonstrations(train_worlds, config.demos)
        select = evaluation_starts(train_worlds, "select")
        with tempfile.TemporaryDirectory() as tmp:
            il = config.il.__class__(**{**vars(config.il), "progress": False})
            _, history = train_il(train_worlds, demos, train_worlds, select, il, run_dir=Path(tmp),
                                  policy=config.policy)
            policy = load_policy(Path(tmp) / "best.pt")
        seconds = time.perf_counter() - t0
        selection = [x if x is not None else np.nan for x in history["val_SoL/s_max"]]  # train rooms' held-out starts
        worlds = val_worlds if config.render == base.render else load_worlds(config, "valtest")
        row = {**relative(run_episodes(policy, worlds, test)), "settings": resolve(base, overrides),
               "batch_trajectories": config.il.batch_trajectories, "epochs": config.il.epochs,
               "train_rooms": len(train_worlds), "demonstrations": len(demos), "train_seconds": round(seconds, 1),
               "best_epoch": int(np.nanargmax(selection) + 1), "select_SoL/s_max": float(np.nanmax(selection))}
        rows[name] = row
        print(json.dumps({"variant": name, **row}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"preset": args.preset, "overrides": args.overrides,
                                    "test_starts": len(test), "rows": rows}, indent=1) + "\n")
    print(json.dumps({"out": str(args.out)}))


if __name__ == "__main__":
    main()
