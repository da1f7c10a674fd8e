"""How many REINFORCE updates does fine-tuning need, and does the paper's recipe move the policy?

    .venv/bin/python benchmarks/bench_rl_budget.py --init runs/quick/checkpoints/il_rgb+segm/seed0/best.pt \
        [--preset quick] [--updates 120] [--out benchmarks/results/rl_budget.json]

Fine-tunes the given IL checkpoint (notebook 04's IL (RGB+Segm.), seed 0) with each recipe for
``--updates`` updates, validating every 10 on the train rooms' held-out "select" starts (greedy
SoL / s_max, the curve that picks best.pt), and also runs RL from scratch with the paper's
recipe. Prints one JSON line per recipe: the validation curve, seconds per update and the test
SoL / s_max of its best checkpoint on the val/test rooms (beside Stay and Random). The budget of
each preset (``rl.updates``) is read off these curves: where the selection curve has flattened.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from esd_lib.agent.episodes import RandomPolicy, StayPolicy, all_starts, run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import load_worlds
from esd_lib.train.rl import train_rl

RECIPES = {  # name -> (changes of the preset's RLConfig, start from the IL checkpoint?)
    "IL+RL, paper recipe (SGD 1e-3)": ({}, True),
    "IL+RL, SGD 1e-2": ({"lr": 1e-2}, True),
    "IL+RL, Adam 1e-4": ({"optimizer": "adam", "lr": 1e-4}, True),
    # esd_lib.train.rl.literature_recipe: the "entropy + Adam" row of the table
    "IL+RL, Adam 1e-4 + entropy 0.01": ({"optimizer": "adam", "lr": 1e-4, "entropy_coef": 0.01}, True),
    "RL from scratch, paper recipe": ({}, False),
    "RL from scratch, Adam 1e-4": ({"optimizer": "adam", "lr": 1e-4}, False),
}


def relative(episodes) -> float:
    return float((episodes.sol / episodes.s_max).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--init", type=Path, required=True, help="IL checkpoint to fine-tune")
    ap.add_argument("--preset", default="quick")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--updates", type=int, default=120)
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "rl_budget.json")
    args = ap.parse_args()
    config = load_config(args.preset, args.overrides)
    train_worlds, val_worlds = load_worlds(config, "train"), load_worlds(config, "valtest")
    select, test = evaluation_starts(train_worlds, "select"), evaluation_starts(val_worlds, "test")
    rows = {"Stay": relative(run_episodes(StayPolicy(), val_worlds, test)),
            "Random": relative(run_episodes(RandomPolicy(), val_worlds, test, greedy=False, seed=0))}
    print(json.dumps({"baselines": rows}), flush=True)
    results = {}
    for name, (changes, from_il) in RECIPES.items():
        if args.only and name not in args.only:
            continue
        rl = dataclasses.replace(config.rl, updates=args.updates, val_every=10, progress=False, **changes)
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            _, history = train_rl(train_worlds, all_starts(train_worlds, "train"), train_worlds, select, rl,
                                  run_dir=Path(tmp), init=args.init if from_il else None)
            seconds = time.perf_counter() - t0
            best = load_policy(Path(tmp) / "best.pt")
        v = history["val_SoL/s_max"]
        row = {"settings": changes, "from": "IL" if from_il else "scratch", "updates": args.updates,
               "seconds_per_update": round(seconds / args.updates, 2),
               "val_update": history["val_update"], "val_SoL/s_max": [round(x, 4) for x in v],
               "best_update": history["val_update"][int(np.argmax(v))],
               "mean_return_first_last10": [float(np.mean(history["mean_return"][:10])),
                                            float(np.mean(history["mean_return"][-10:]))],
               "test_SoL/s_max_of_best": relative(run_episodes(best, val_worlds, test))}
        results[name] = row
        print(json.dumps({"recipe": name, **row}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"preset": args.preset, "overrides": args.overrides, "init": str(args.init),
                                    "test_starts": len(test), "baselines": rows, "recipes": results}, indent=1) + "\n")
    print(json.dumps({"out": str(args.out)}))


if __name__ == "__main__":
    main()
