"""Train the kit's segmenter (its PSPNet stand-in) and write the shipped weights and training report.

    python tools/train_segmenter.py                  # paper preset: train rooms only, measured on all val/test views
    python tools/train_segmenter.py --preset quick --epochs 1 --stride 41 --out /tmp/seg.pt   # a smoke run

Trains on every ``--stride``-th viewpoint of the preset's **train** rooms (an odd stride walks through
all 8 headings; viewpoint v = position * 8 + heading), never on val/test rooms. Measures the model on
every ``--eval-stride``-th viewpoint of the preset's val/test rooms (all of them by default) and, as a
subset, on the quick preset's val/test rooms. Writes ``data/segmenter/segmenter.pt`` (float16 weights +
settings + class table + report, loadable with ``torch.load(weights_only=True)``; the reported scores
are those of the float16 weights as stored) and
``data/segmenter/REPORT.md``; prints one JSON line with the val/test mIoU and pixel accuracy.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from esd_lib.config import load_config
from esd_lib.core.cache import file_sha256
from esd_lib.perception.segmentation import (
    DEFAULT_SEGMENTER,
    SegmenterConfig,
    confusion_matrix,
    load_segmenter,
    metrics_from_confusion,
    predict_classes,
    save_segmenter,
)
from esd_lib.perception.segmentation_training import train_segmenter
from esd_lib.renders.views import build_views, load_views
from esd_lib.sim import CLASS_NAMES


def strided_views(rooms, spec, stride: int, offset: int = 0):
    """(rgb, class_ids) of every ``stride``-th viewpoint of each room, rooms concatenated."""
    rgb, cls = [], []
    for rid in rooms:
        v = load_views(rid, spec)
        rgb.append(v.rgb[offset::stride])
        cls.append(v.class_ids[offset::stride])
    return np.concatenate(rgb), np.concatenate(cls)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--stride", type=int, default=None, help="every n-th viewpoint of the train rooms "
                    f"(default SegmenterConfig.view_stride = {SegmenterConfig().view_stride})")
    ap.add_argument("--val-stride", type=int, default=37, help="every n-th val/test viewpoint for the per-epoch mIoU")
    ap.add_argument("--eval-stride", type=int, default=1, help="every n-th val/test viewpoint for the final report")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (1: on shared cores more threads "
                    "were measured slower; 0: torch's default)")
    ap.add_argument("--bf16", action="store_true", help="train under bfloat16 autocast (fast on CPUs with AMX)")
    ap.add_argument("--out", type=Path, default=DEFAULT_SEGMENTER)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    preset = load_config(args.preset)
    spec = preset.render
    train_rooms, eval_rooms = preset.rooms("train"), preset.rooms("valtest")
    assert not set(train_rooms) & set(eval_rooms), "train and val/test rooms overlap"
    config = SegmenterConfig(seed=args.seed)
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    if args.bf16:
        config = replace(config, bf16=True)
    if args.stride is not None:
        config = replace(config, view_stride=args.stride)
    start = time.perf_counter()
    build_views(preset.all_rooms(), spec)
    images, labels = strided_views(train_rooms, spec, config.view_stride)
    val = strided_views(eval_rooms, spec, args.val_stride, offset=args.val_stride // 2)
    print(f"data: {len(images)} train views of {len(train_rooms)} rooms, {len(val[0])} val/test views for the "
          f"per-epoch mIoU ({time.perf_counter() - start:.0f} s)", flush=True)

    t_train = time.perf_counter()
    model, history = train_segmenter(images, labels, config, val=val)
    train_s = time.perf_counter() - t_train
    del images, labels
    # Measure the weights as shipped (float16 in the file), not the float32 model in memory.
    save_segmenter(args.out, model, {"status": "training finished, evaluation pending"})
    model, _ = load_segmenter(args.out)

    t_eval = time.perf_counter()
    per_room, views_of = {}, {}
    for rid in tqdm(eval_rooms, desc="evaluating"):
        v = load_views(rid, spec)
        rgb, true = v.rgb[::args.eval_stride], v.class_ids[::args.eval_stride]
        per_room[rid] = confusion_matrix(predict_classes(model, rgb), true)
        views_of[rid] = len(rgb)
    scores, eval_views = metrics_from_confusion(sum(per_room.values())), sum(views_of.values())
    quick_rooms = [r for r in load_config("quick").rooms("valtest") if r in per_room]
    quick = metrics_from_confusion(sum(per_room[r] for r in quick_rooms)) if quick_rooms else None
    rooms = {r: {"views": views_of[r], **{k: metrics_from_confusion(c)[k] for k in ("mIoU", "pixel_accuracy")}}
             for r, c in per_room.items()}
    report = {
        "preset": preset.name, "seed": args.seed, "config": config.to_json(),
        "train_rooms": len(train_rooms), "train_views": history["num_images"], "train_stride": config.view_stride,
        "eval_rooms": len(eval_rooms), "eval_views": eval_views, "eval_stride": args.eval_stride,
        "val_views_per_epoch": len(val[0]), "valtest": scores, "quick_rooms": quick_rooms, "quick_valtest": quick,
        "per_room": rooms, "history": history, "train_seconds": train_s,
        "eval_seconds": time.perf_counter() - t_eval, "seconds": time.perf_counter() - start,
        "threads": torch.get_num_threads(), "command": "python tools/train_segmenter.py " + " ".join(sys.argv[1:]),
    }
    save_segmenter(args.out, model, report)
    write_report(args.out.with_name("REPORT.md"), report, args.out)
    out = {"out": str(args.out), "mIoU": round(scores["mIoU"], 4), "pixel_accuracy": round(scores["pixel_accuracy"], 4)}
    if quick:
        out.update(quick_mIoU=round(quick["mIoU"], 4), quick_pixel_accuracy=round(quick["pixel_accuracy"], 4))
    print(json.dumps(out))


def nth(n: int) -> str:
    """1 -> "", 11 -> "11th ", 22 -> "22nd " (as in "every 11th viewpoint", "every viewpoint")."""
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix} " if n != 1 else ""


def write_report(path: Path, report: dict, weights: Path) -> None:
    m, q = report["valtest"], report["quick_valtest"]
    worst = sorted(m["per_class_IoU"].items(), key=lambda kv: kv[1])[:5]
    h = report["history"]
    c = report["config"]
    lines = [
        "# Segmenter training report",
        "",
        "The kit's stand-in for the paper's PSPNet: `esd_lib.perception.segmentation.Segmenter`, a small "
        f"fully-convolutional net (4 encoder stages, residual blocks at 1/8 resolution: {c['context_blocks']}, "
        "a pyramid pooling module with "
        f"{'/'.join(map(str, c['ppm_bins']))} bins, a decoder with a skip from each stage), "
        f"{h['num_parameters']:,} parameters, stored in float16.",
        "",
        "## How it was made",
        "",
        f"- Command: `{report['command']}` (seed {report['seed']}), {report['seconds'] / 60:.1f} min in all "
        f"({report['train_seconds'] / 60:.1f} min training, {report['eval_seconds'] / 60:.1f} min evaluating) "
        f"on a shared 2-core CPU (torch threads: {report['threads']}).",
        f"- Data: the {report['preset']} preset's 64 px renders (`python -m esd_lib build-views --preset "
        f"{report['preset']}`). Trained on every {nth(report['train_stride'])}viewpoint of the "
        f"{report['train_rooms']} **train** rooms ({report['train_views']} views); no val/test room is seen "
        "in training.",
        f"- Training: {c['epochs']} epochs, batch {c['batch_size']}, Adam, one-cycle lr peak {c['lr']}, "
        f"cross-entropy with class weights frequency^-{c['class_weight_power']} (clipped at "
        f"{c['max_class_weight']}), random left-right flips"
        f"{', bfloat16 autocast while training (weights float32, stored float16)' if c['bf16'] else ''}.",
        f"- Measured on every {nth(report['eval_stride'])}viewpoint of the {report['eval_rooms']} val/test rooms "
        f"({report['eval_views']} views). mIoU is the mean IoU over the classes present in those views' "
        "ground truth (Void excluded), from one confusion matrix over all their pixels.",
        "",
        "## Results",
        "",
        "| rooms | views | mIoU | pixel accuracy |", "|---|---|---|---|",
        f"| {report['preset']} val/test ({report['eval_rooms']} rooms) | {report['eval_views']} | "
        f"{m['mIoU']:.4f} | {m['pixel_accuracy']:.4f} |",
    ]
    if q:
        views = sum(report["per_room"][r].get("views", 0) for r in report["quick_rooms"]) or ""
        lines.append(f"| quick val/test ({', '.join(report['quick_rooms'])}) | {views} | {q['mIoU']:.4f} | "
                     f"{q['pixel_accuracy']:.4f} |")
    lines += [
        "",
        f"Worst classes: {', '.join(f'{n} ({v:.3f})' for n, v in worst)}.",
        "",
        f"Train loss per epoch: {', '.join(f'{x:.3f}' for x in h['train_loss'])}",
        f"Val mIoU per epoch ({report['val_views_per_epoch']} val/test views): "
        f"{', '.join(f'{x:.3f}' for x in h['val_mIoU'])}",
        "",
        "## Per-class IoU (val/test)",
        "",
        "| class | IoU |", "|---|---|",
        *[f"| {n} | {m['per_class_IoU'][n]:.4f} |" for n in CLASS_NAMES if n in m["per_class_IoU"]],
        "",
        "## Per room (val/test)",
        "",
        "| room | views | mIoU | pixel accuracy |", "|---|---|---|---|",
        *[f"| {r} | {s.get('views', '')} | {s['mIoU']:.4f} | {s['pixel_accuracy']:.4f} |"
          for r, s in report["per_room"].items()],
        "",
        f"Weights: `{weights.name}` ({weights.stat().st_size / 2**20:.2f} MiB, sha256 "
        f"`{file_sha256(weights)[:16]}…`).",
    ]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
