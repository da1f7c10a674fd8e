"""Which reading of the score asks for grounded, rich viewpoints? One JSON line per reading.

    .venv/bin/python benchmarks/bench_score_readings.py [--preset paper] [--rooms train] [--set describer=dense]

For each candidate of :func:`esd_lib.evaluation.perception.candidate_readings` (the default, a
richness-led reading, and the default changed in one setting at a time), on the preset's train
rooms (``--rooms train``, the default: where the reading is chosen, Stay and Random from the
held-out selection starts) or val/test rooms (``--rooms valtest``, reported only, test starts):
the band's grounded fraction, its mean number of visible objects against the rooms' median, the
share of viewpoints that see no object, Stay's and Random's SoL / s_max. The captions and
detections come from the score cache; only the matching is recomputed. The last line names the
reading chosen (on train rooms only) by :func:`esd_lib.evaluation.perception.choose_reading`: among
the readings whose band sees more objects than the room's median in the most rooms, the default,
unless another grounds at least one more band viewpoint per room.
"""
from __future__ import annotations

import argparse
import json
import time

from esd_lib.config import load_config
from esd_lib.evaluation.perception import candidate_readings, choose_reading, reading_figures, truths_of
from esd_lib.pipeline import load_worlds
from esd_lib.renders.views import load_views


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--rooms", choices=("train", "valtest"), default="train")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="e.g. describer=dense")
    args = ap.parse_args()
    config = load_config(args.preset, args.overrides)
    start = time.perf_counter()
    worlds = load_worlds(config, args.rooms)
    truths = truths_of(worlds, lambda r: load_views(r, config.render))
    figures = {}
    readings = candidate_readings(config.score_reading)
    for name, reading in readings.items():
        t0 = time.perf_counter()
        figures[name] = reading_figures(worlds, truths, reading)
        print(json.dumps({"reading": name, "settings": vars(reading) | {}, **{k: round(v, 4) if isinstance(v, float)
              else v for k, v in figures[name].items()}, "seconds": round(time.perf_counter() - t0, 1)}), flush=True)
    chosen = choose_reading(figures, readings)
    print(json.dumps({"preset": config.name, "describer": config.describer, "rooms": args.rooms,
                      "num_rooms": len(worlds), "chosen": chosen if args.rooms == "train" else None,
                      "seconds": round(time.perf_counter() - start, 1)}))


if __name__ == "__main__":
    main()
