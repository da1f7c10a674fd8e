"""Describe-and-score throughput: captions, detections and scores of every viewpoint of some rooms.

    .venv/bin/python benchmarks/bench_scoring.py [--rooms-per-category 2]

Loads the cached renders first (untimed; rendered when missing), then times
``esd_lib.scoring.scored_views.score_views`` per room: the shipped captioner's greedy decoding (batched torch),
the detector over the instance segmentation, caption nouns and the Hungarian matching of every
view. Prints one JSON line with ``views_per_s`` and the split between describing and the rest.

Measured on the kit's 2-vCPU development machine (torch 2.13.0 CPU, 2 threads, idle, the shipped
captioner): 2446 views/s over 8 rooms (11,280 views: describing 2.5 s, detecting 1.0 s, nouns and
matching 1.1 s), so the 161,144 viewpoints of the paper preset take about 66 s.
"""
from __future__ import annotations

import argparse
import json
import resource
import time

from esd_lib.config import DetectorConfig, RenderSpec
from esd_lib.describers.registry import default_describer
from esd_lib.perception.detector import detect_views
from esd_lib.renders.views import load_views
from esd_lib.scoring.scored_views import score_views
from esd_lib.sim import CATEGORY_RANGES, ROOM_IDS, load_room


class _TimedDescriber:
    """Wraps a describer to measure the time spent captioning."""

    def __init__(self, inner):
        self.inner, self.name, self.key, self.dense, self.seconds = inner, inner.name, inner.key, inner.dense, 0.0

    def describe(self, images):
        start = time.perf_counter()
        out = self.inner.describe(images)
        self.seconds += time.perf_counter() - start
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rooms-per-category", type=int, default=2)
    args = ap.parse_args()
    room_ids = [f"FloorPlan{n}" for r in CATEGORY_RANGES.values() for n in list(r)[: args.rooms_per_category]]
    spec = RenderSpec()
    views = [load_views(r, spec) for r in room_ids]  # untimed: the renders come from the cache
    describer = _TimedDescriber(default_describer())
    describer.describe(views[0].rgb[:8])
    describer.seconds = 0.0
    start = time.perf_counter()
    n = 0
    for v in views:
        score_views(v, describer)
        n += len(v)
    total = time.perf_counter() - start
    paper_views = sum(8 * len(load_room(r).reachable_positions()) for r in ROOM_IDS)
    det_start = time.perf_counter()
    for v in views:
        detect_views(v, load_room(v.room_id), DetectorConfig())
    detect_s = time.perf_counter() - det_start
    print(json.dumps({
        "views_per_s": round(n / total, 1), "views": n, "rooms": len(room_ids), "seconds": round(total, 2),
        "describe_s": round(describer.seconds, 2), "detect_s": round(detect_s, 2),
        "match_and_rest_s": round(total - describer.seconds - detect_s, 2), "describer": describer.name,
        "paper_preset_views": paper_views, "paper_preset_estimate_s": round(paper_views / (n / total), 0),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }))


if __name__ == "__main__":
    main()
