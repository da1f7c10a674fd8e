"""Which reading of the score asks for grounded, rich viewpoints? One JSON line per reading.

    .venv/bin/python benchmarks/bench_score_readings.py [--preset paper]

For each candidate of :func:`esd_lib.evaluation.perception.candidate_readings` (the previous
default, the default, and the default changed in one setting at a time), on the preset's
val/test rooms: the band's grounded fraction, its mean number of visible objects against the
rooms' median, the share of viewpoints that see no object, Stay's and Random's SoL / s_max.
The captions and detections come from the score cache; only the matching is recomputed.
"""
from __future__ import annotations

import argparse
import json
import time

from esd_lib.config import load_config
from esd_lib.evaluation.perception import candidate_readings, reading_figures, truths_of
from esd_lib.pipeline import load_worlds
from esd_lib.renders.views import load_views


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args()
    config = load_config(args.preset)
    start = time.perf_counter()
    worlds = load_worlds(config, "valtest")
    truths = truths_of(worlds, lambda r: load_views(r, config.render))
    for name, reading in candidate_readings(config.score).items():
        t0 = time.perf_counter()
        figures = reading_figures(worlds, truths, reading)
        print(json.dumps({"reading": name, "settings": vars(reading) | {}, **{k: round(v, 4) if isinstance(v, float)
              else v for k, v in figures.items()}, "seconds": round(time.perf_counter() - t0, 1)}), flush=True)
    print(json.dumps({"preset": config.name, "rooms": len(worlds), "seconds": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
