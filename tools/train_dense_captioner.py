"""Train the kit's dense captioner and write the shipped weights and report.

    python tools/train_dense_captioner.py                    # paper preset's train rooms, every 10th view
    python tools/train_dense_captioner.py --preset quick --epochs 1 --out /tmp/dense.pt   # a smoke run

Writes ``data/dense_captioner/dense_captioner.pt`` (float16 weights + vocabulary + config + report,
loadable with ``torch.load(weights_only=True)``) and ``data/dense_captioner/REPORT.md``: the
DenseCap-style mean AP (:mod:`esd_lib.evaluation.dense_metrics`) on val/test-room views (never
trained on), beside the trivial whole-view baseline.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import torch

from esd_lib.annotations.regions import target_corpus
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.describers.dense import DenseConfig, dense_regions, save_dense, train_dense
from esd_lib.evaluation.dense_metrics import dense_ap, whole_view_baseline

DEFAULT_OUT = REPO / "data" / "dense_captioner" / "dense_captioner.pt"
#: AP is measured on every region above this confidence (the describer keeps fewer, see describers)
AP_MIN_CONFIDENCE = 0.05


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--stride", type=int, default=10, help="every n-th viewpoint of the train rooms")
    ap.add_argument("--val-stride", type=int, default=20, help="every n-th viewpoint of the val/test rooms")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    preset = load_config(args.preset)
    start = time.perf_counter()
    train = target_corpus(preset.rooms("train"), preset.render, stride=args.stride, seed=args.seed)
    val = target_corpus(preset.rooms("valtest"), preset.render, stride=args.val_stride, seed=args.seed)
    print(f"corpus: {len(train)} train views, {len(val)} val/test views", flush=True)
    config = DenseConfig(seed=args.seed)
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    model, history = train_dense(train.images, train.regions, config, val=(val.images, val.regions))
    preds = dense_regions(model, val.images, min_confidence=AP_MIN_CONFIDENCE)
    common = Counter(r.phrases[0] for regs in train.regions for r in regs).most_common(1)[0][0]
    result = dense_ap(preds, val.regions)
    baseline = dense_ap(whole_view_baseline(len(val), common, preset.render.size), val.regions)
    report = {"preset": preset.name, "train_views": len(train), "eval_views": len(val),
              "ap_on_valtest_views": result, "baseline": {"phrase": common, **baseline}, "history": history,
              "ap_min_confidence": AP_MIN_CONFIDENCE, "seconds": time.perf_counter() - start,
              "command": "python tools/train_dense_captioner.py " + " ".join(sys.argv[1:])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_dense(args.out, model, json.loads(json.dumps(report, default=str)))
    write_report(args.out.with_name("REPORT.md"), report, args.out)
    print(json.dumps({"out": str(args.out), "mAP": result["mAP"], "per_criterion": result["per_criterion"],
                      "baseline_mAP": baseline["mAP"], "train_loss": history["train_loss"],
                      "val_loss": history["val_loss"]}))


def write_report(path: Path, report: dict, weights: Path) -> None:
    r, b = report["ap_on_valtest_views"], report["baseline"]
    rows = [f"| {c} | " + " | ".join(f"{v:.3f}" for v in r["AP"][c].values()) + f" | {r['per_criterion'][c]:.3f} "
            f"| {b['per_criterion'][c]:.3f} |" for c in r["AP"]]
    thresholds = " | ".join(f"IoU {t}" for t in next(iter(r["AP"].values())))
    h = report["history"]
    lines = ["# Dense captioner training report", "",
             f"Made by `{report['command']}` in {report['seconds'] / 60:.1f} min on a shared 2-core CPU "
             "(1 torch thread).",
             f"Trained on the true regions of {report['train_views']} views of the {report['preset']} preset's train "
             f"rooms; measured on {report['eval_views']} views of its val/test rooms (never seen in training), "
             f"{r['n_true']} true regions, {r['n_predicted']} predicted regions (confidence >= "
             f"{report['ap_min_confidence']}).", "",
             f"**mean AP {r['mAP']:.3f}** (trivial baseline, the whole view as one region called "
             f"\"{b['phrase']}\": {b['mAP']:.3f}).", "",
             f"| text criterion | {thresholds} | mean | baseline mean |",
             "|---" * (len(r['AP']['any']) + 3) + "|", *rows, "",
             f"Train loss (objectness + box + phrase) per epoch: {', '.join(f'{x:.3f}' for x in h['train_loss'])}",
             f"Val loss per epoch: {', '.join(f'{x:.3f}' for x in h['val_loss'])}", "",
             f"Weights: `{weights.name}` ({weights.stat().st_size / 2**20:.2f} MiB)."]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
