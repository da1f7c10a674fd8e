"""Segmenter inference: the memory layouts of the convolutions, timed in one run. One JSON line.

    .venv/bin/python benchmarks/bench_segmenter.py [--room FloorPlan1] [--images 512] [--repeats 3]

What is measured: ``predict_classes`` (the kit's path, channels_last convolutions) against the same
model in the default contiguous layout, on the first ``--images`` 64 px renders of a paper-preset
room, one torch thread (as every training job and dask worker runs), best of ``--repeats``;
``differing_pixels`` counts class ids that differ between the two layouts (float sums in another
order can flip a near-tie). The paper preset's 100 train rooms hold about 250k views, so seconds per
256 images x 1000 is about the minutes a core spends on them.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch

from esd_lib.config import load_config
from esd_lib.perception.segmentation import DEFAULT_SEGMENTER, cached_segmenter, predict_classes, segmenter_sha256
from esd_lib.renders.views import build_views, load_views


@torch.no_grad()
def contiguous_classes(model, rgb, batch: int = 256) -> torch.Tensor:
    """The same prediction without the channels_last layout (the reference)."""
    model.eval()
    x = torch.as_tensor(rgb)
    return torch.cat([model(x[i:i + batch]).argmax(dim=1).to(torch.uint8) for i in range(0, len(x), batch)])


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--room", default="FloorPlan1")
    parser.add_argument("--images", type=int, default=512)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    spec = load_config("paper").render
    build_views([args.room], spec)
    rgb = load_views(args.room, spec).rgb[:args.images]
    model = cached_segmenter(str(Path(DEFAULT_SEGMENTER).resolve()), segmenter_sha256())
    reference = contiguous_classes(model, rgb).numpy()
    kit = predict_classes(model, rgb)
    per_256 = 256 / len(rgb)
    t_contiguous = best_time(lambda: contiguous_classes(model, rgb), args.repeats) * per_256
    t_kit = best_time(lambda: predict_classes(model, rgb), args.repeats) * per_256
    print(json.dumps({"bench": "segmenter", "room": args.room, "images": len(rgb), "torch_threads": 1,
                      "cpus": os.cpu_count(), "load_avg": round(os.getloadavg()[0], 2),
                      "contiguous_s_per_256": round(t_contiguous, 3), "channels_last_s_per_256": round(t_kit, 3),
                      "speedup": round(t_contiguous / t_kit, 2),
                      "differing_pixels": int((reference != kit).sum()), "pixels": int(kit.size)}))


if __name__ == "__main__":
    main()
