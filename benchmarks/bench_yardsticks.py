"""The rows that need no training, on a preset's val/test rooms: Stay, Random, the yardsticks, Oracle.

    .venv/bin/python benchmarks/bench_yardsticks.py [--preset paper] [--seeds 0] [--no-meteor]
        [--out benchmarks/results/yardsticks_paper.json]

Runs :func:`esd_lib.evaluation.table.baseline_runs` on the preset's test and validation starts
(exactly the rows notebook 06 puts beside the learned ones) and prints one JSON line per row with
SoL/s_max, its standard errors over starts and clustered by room, the behaviour columns and NoS;
then how far each yardstick lies above Stay, with its paired room-clustered 95 % interval. Needs
only the score caches (``reproduce --only 00 01 02`` builds them), no checkpoint.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.caption_metrics import ALL_METRICS
from esd_lib.evaluation.table import BEHAVIOUR_COLUMNS, baseline_runs, compare, evaluate_runs, public
from esd_lib.pipeline import load_worlds

KEYS = ("SoL/s_max", "SoL/s_max_se", "SoL/s_max_se_rooms", "NoS", "stop_rate", *BEHAVIOUR_COLUMNS, "CIDEr", "METEOR")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--seeds", type=int, nargs="*", default=None, help="Random's seeds (default: the preset's)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--no-meteor", action="store_true")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    overrides = args.overrides + ([f"seeds={','.join(map(str, args.seeds))}"] if args.seeds else [])
    config = load_config(args.preset, overrides)
    t0 = time.perf_counter()
    worlds = load_worlds(config, "valtest")
    metrics = tuple(m for m in ALL_METRICS if m != "METEOR" or not args.no_meteor)
    rows = evaluate_runs(baseline_runs(worlds, config.seeds), metrics=metrics)
    out = {"preset": config.name, "describer": config.describer, "rooms": len(worlds),
           "test_starts": len(rows["Stay"]["_starts"]["room"]), "seeds": list(config.seeds), "rows": {}}
    for name, row in rows.items():
        out["rows"][name] = public(row)
        print(json.dumps({"method": name, **{k: round(row[k], 4) for k in KEYS if k in row}}), flush=True)
    out["over_stay"] = [compare(rows, name, "Stay").to_dict() for name in rows if name != "Stay"]
    for c in out["over_stay"]:
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in c.items()}), flush=True)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    path = args.out or REPO / "benchmarks" / "results" / f"yardsticks_{config.name}.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({"out": str(path), "seconds": out["seconds"]}))


if __name__ == "__main__":
    main()
