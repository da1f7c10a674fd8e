"""IL training throughput per policy variant, and what it means for the paper preset. One JSON line.

    .venv/bin/python benchmarks/bench_il.py [--sizes 32] [--steps 8] [--threads N]

What is measured: full imitation-learning optimiser steps exactly as ``esd_lib.train.il.train_il``
runs them (make_batch, the CNN once per distinct viewpoint, LSTM, masked cross-entropy,
backward, gradient clipping, Adam) on batches of ``batch_trajectories`` = 100 demonstration
trajectories (the paper preset's demonstration settings) from two mid-sized rooms rendered at 64 px (their real scores:
the throughput does not depend on the captioner). ``images_per_s`` counts trajectory steps
(each is one image of the loss); ``unique_images_per_s`` counts the CNN's actual inputs. Also
measured: greedy rollout steps per second (validation, batch 256).

The estimate for the paper preset: one epoch = 100 train rooms x ``per_room`` x the mean
demonstration length, taken from the rooms' Floyd-Warshall tables with start and target uniform
over viewpoints, + 1 for STOP (real targets are the top-score band, so this is approximate);
validation = the 20 val rooms'
validation starts x an assumed mean of ``--val-nos`` steps. ``il_minutes`` = ILConfig.epochs x
(epoch + validation).

Measured on the kit's build machine (2 shared CPU cores, torch 2.13 CPU), while a captioner
training and a pip install kept both cores busy (load average 3.7-4.8), so pessimistic:

* 1 thread, 32 px: 1360-2680 trajectory images/s (unique CNN inputs are 61% of them);
  rollouts 2600-4200 steps/s; paper preset estimate 30-60 s per epoch + 9-15 s validation,
  i.e. 10-20 min for ILConfig's 16 epochs, per variant (the 6-channel input costs
  little extra: only the stem convolution sees the extra channels).
* 1 thread, 64 px rgb+segm: 575 images/s, ~47 min for 16 epochs: 32 px is the default.
* 2 threads under the same load: 200-270 images/s (OpenMP oversubscription), hence ILConfig.threads = 1.
* 2 threads on a quiet machine (load ~1, without the per-batch deduplication): 2970 images/s at
  32 px, 1190 at 48, 620 at 64.
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import time

import numpy as np
import torch

from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.agent.episodes import all_starts, run_episodes
from esd_lib.agent.navigation import nav_graph, start_split
from esd_lib.agent.policy import NavPolicy, ObservationBank
from esd_lib.agent.world import load_world
from esd_lib.config import VARIANT_CHANNELS, ILConfig, PolicyConfig, load_config
from esd_lib.core.runtime import seed_everything
from esd_lib.describers.registry import default_describer
from esd_lib.sim import load_room
from esd_lib.train.il import batch_loss, make_batch

ROOMS = ("FloorPlan305", "FloorPlan2")  # a bedroom and a kitchen of about the mean size (168 positions)


def mean_demo_length(room_ids) -> float:
    """E[shortest steps from a uniform start to a uniform target viewpoint] + 1 (STOP)."""
    lengths = []
    for rid in room_ids:
        g = nav_graph(load_room(rid))
        d = g.distances  # positions; a heading change at the same position costs one step
        same = np.eye(len(d), dtype=bool)
        lengths.append(np.where(same, 7 / 8, d).mean() + 1)
    return float(np.mean(lengths))


def time_training(worlds, demos, variant: str, size: int, steps: int, layout: str = "contiguous") -> dict:
    """Seconds per IL optimiser step of 100 trajectories, after one warm-up step. ``layout``
    "channels_last" stores the CNN's weights in that memory format (a candidate speed-up)."""
    seed_everything(0)
    cfg = ILConfig()
    net = NavPolicy(PolicyConfig(variant=variant, image_size=size))
    if layout == "channels_last":
        net.cnn.to(memory_format=torch.channels_last)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    bank = ObservationBank(worlds, variant, size)
    table = np.concatenate([w.transitions for w in worlds])
    order = np.random.default_rng(0).permutation(len(demos))
    images = unique = 0
    seconds = 0.0
    for i in range(steps + 1):
        idx = order[(i * cfg.batch_trajectories) % len(demos):][: cfg.batch_trajectories]
        t0 = time.perf_counter()
        batch = make_batch(demos, idx, bank, table)
        loss = batch_loss(net, bank, batch)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.grad_clip)
        opt.step()
        if i:  # step 0 warms up
            seconds += time.perf_counter() - t0
            images += int(batch["valid"].sum())
            unique += len(np.unique(batch["keys"][batch["valid"]]))
    t0 = time.perf_counter()
    starts = all_starts(worlds, "train")[:256]
    ep = run_episodes(net.eval(), worlds, starts, T=20, observations=bank)
    rollout_steps = int(ep.step_mask.sum())
    return {"images_per_s": images / seconds, "unique_images_per_s": unique / seconds,
            "unique_fraction": unique / images, "rollout_steps_per_s": rollout_steps / (time.perf_counter() - t0)}


def time_train_il(worlds, demos, variant: str, size: int) -> float:
    """Trajectory images/s of one epoch of :func:`esd_lib.train.il.train_il` itself on the same
    demonstrations (its own history's ``images_per_s``: the epoch's optimiser steps, validation
    excluded), to hold the training loop to the rate of the bare steps above."""
    import tempfile

    from esd_lib.train.il import train_il

    cfg = ILConfig(epochs=1, progress=False, val_fraction=0.0)
    with tempfile.TemporaryDirectory() as tmp:
        _, history = train_il(worlds, demos, [], [], cfg, run_dir=tmp, policy=PolicyConfig(variant=variant,
                                                                                            image_size=size))
    return float(history["images_per_s"][0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[PolicyConfig().image_size], help="policy image sizes")
    parser.add_argument("--variants", nargs="+", default=list(VARIANT_CHANNELS))
    parser.add_argument("--steps", type=int, default=8, help="timed optimiser steps per variant")
    parser.add_argument("--threads", type=int, default=ILConfig().threads, help="torch threads (default: ILConfig's)")
    parser.add_argument("--val-nos", type=float, default=20.0, help="assumed mean NoS of validation rollouts")
    parser.add_argument("--layouts", nargs="+", default=["contiguous"], choices=["contiguous", "channels_last"],
                        help="memory layouts of the CNN to time, in turn, in this run")
    parser.add_argument("--train-epoch", action="store_true",
                        help="also time one epoch of train_il on the same demonstrations (steps_over_train_il: "
                             "the bare steps' images/s over the training loop's; issue 32 asks for at most 1.3)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    paper = load_config("paper")
    worlds = [load_world(r, default_describer(), paper.render, paper.detector, paper.score) for r in ROOMS]
    demo_cfg, il_cfg = paper.demos, paper.il
    demos = make_demonstrations(worlds, demo_cfg)
    train_rooms, val_rooms = paper.rooms("train"), paper.rooms("valtest")
    length = mean_demo_length(train_rooms)
    epoch_images = len(train_rooms) * demo_cfg.per_room * length
    val_starts = sum(len(start_split(load_room(r))[0]) for r in val_rooms)  # one start per position, as IL validates
    results = {}
    for size in args.sizes:
        for variant, layout in itertools.product(args.variants, dict.fromkeys(args.layouts)):
            r = time_training(worlds, demos, variant, size, args.steps, layout)
            if args.train_epoch and layout == "contiguous":
                r["train_il_images_per_s"] = time_train_il(worlds, demos, variant, size)
                r["steps_over_train_il"] = r["images_per_s"] / r["train_il_images_per_s"]
            epoch_s = epoch_images / r["images_per_s"]
            val_s = val_starts * args.val_nos / r["rollout_steps_per_s"]
            name = f"{variant}@{size}" + ("" if layout == "contiguous" else f" {layout}")
            results[name] = {
                **{k: round(v, 3) for k, v in r.items()}, "epoch_s": round(epoch_s, 1), "val_s": round(val_s, 1),
                "il_minutes": round(il_cfg.epochs * (epoch_s + val_s) / 60, 1)}
    print(json.dumps({
        "bench": "il", "torch_threads": torch.get_num_threads(), "cpus": os.cpu_count(),
        "load_avg": round(os.getloadavg()[0], 2), "bench_rooms": list(ROOMS),
        "bench_mean_demo_len": round(float(demos.lengths.mean()), 2),
        "paper": {"train_rooms": len(train_rooms), "per_room": demo_cfg.per_room, "mean_demo_len": round(length, 2),
                  "epoch_images": int(epoch_images), "val_starts": val_starts, "epochs": il_cfg.epochs},
        "results": results,
    }))


if __name__ == "__main__":
    main()
