"""Renderer throughput: every viewpoint of a few rooms of each category, one JSON line out.

    .venv/bin/python benchmarks/bench_render.py [--size 64] [--rooms-per-category 2]

Each room is rendered once untimed (to build its cached tensors and warm torch up), then all
its viewpoints are timed. ``views_per_s`` is total views over total timed seconds.

Measured at 64x64 unless said, on the kit's 2-vCPU development machine (Intel Xeon, AVX-512,
torch 2.13.0 CPU, 2 torch threads, other jobs running beside it: load average 0.6-2):

    default (2 rooms per category, 8 rooms, 11280 views, 73 boxes on average, 139 at most):
        1750-2080 views/s, peak RSS about 410 MB; with --threads 1: 1520-1545 views/s
    --rooms-per-category 30 (all 120 rooms, 161144 views, up to 170 boxes): 1777 views/s
    --size 128 --rooms-per-category 1: 371 views/s

Where the time goes (one thread, 1024 views of FloorPlan201, 0.76 s): shading and textures
35%, slab tests of the culled tiles 25%, projecting boxes to screen 8%, the shell 6%, the camera
rays 5%, candidate lists and tiling 9%; the rest is small per-chunk work. Two threads gain
only about 1.3x: the work is many small tensor operations. Thread oversubscription hurts a
lot: with other busy processes on the two cores, 2 torch threads ran several times slower
than 1.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import time

import torch

from esd_lib.sim import CATEGORY_RANGES, load_room, render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--size", type=int, default=64, help="image side in pixels")
    parser.add_argument("--rooms-per-category", type=int, default=2, help="rooms of each category")
    parser.add_argument("--device", default=None, help="torch device (default: cuda if available)")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    room_ids = [f"FloorPlan{n}" for numbers in CATEGORY_RANGES.values()
                for n in list(numbers)[: args.rooms_per_category]]
    seconds, views, boxes = 0.0, 0, []
    for room_id in room_ids:
        room = load_room(room_id)
        viewpoints = room.all_viewpoints()
        render(room, viewpoints[:8], size=args.size, device=args.device)  # warm-up, untimed
        start = time.perf_counter()
        render(room, viewpoints, size=args.size, device=args.device)
        seconds += time.perf_counter() - start
        views += len(viewpoints)
        boxes.append(len(room.boxes))
    device = args.device or ("cuda" if torch.cuda.is_available() else "cpu")
    print(json.dumps({
        "views_per_s": round(views / seconds, 1),
        "size": args.size,
        "rooms": len(room_ids),
        "views": views,
        "seconds": round(seconds, 3),
        "boxes_mean": round(sum(boxes) / len(boxes), 1),
        "boxes_max": max(boxes),
        "torch_threads": torch.get_num_threads(),
        "device": device,
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "load_avg_1min": os.getloadavg()[0],  # other work on the machine slows the numbers down
    }))


if __name__ == "__main__":
    main()
