"""Train the kit's Show-and-Tell captioner and write the shipped weights and training report.

    python tools/train_captioner.py                 # paper preset: 100 train rooms, report on 20 val/test rooms
    python tools/train_captioner.py --preset quick --epochs 2 --out /tmp/cap.pt   # a smoke run

Writes ``data/captioner/show_and_tell.pt`` (float16 weights + vocabulary + config + report, loadable
with ``torch.load(weights_only=True)``) and ``data/captioner/REPORT.md``. The report's BLEU-4 and
CIDEr compare greedy captions of val/test-room views with their references (``caption_metrics``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

from esd_lib.annotations.corpus import caption_corpus, mistakes
from esd_lib.config import load_config
from esd_lib.describers.show_and_tell import DEFAULT_CAPTIONER, CaptionerConfig, caption_images, save_captioner
from esd_lib.describers.show_and_tell_training import train_captioner
from esd_lib.evaluation.caption_metrics import caption_metrics
from esd_lib.renders.views import build_views


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--stride", type=int, default=2, help="use every n-th viewpoint of the train rooms")
    ap.add_argument("--val-stride", type=int, default=4, help="every n-th viewpoint of the val/test rooms")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_CAPTIONER)
    args = ap.parse_args()

    preset = load_config(args.preset)
    spec = preset.render
    start = time.perf_counter()
    build_views(preset.all_rooms(), spec)
    train = caption_corpus(preset.rooms("train"), spec, stride=args.stride, seed=args.seed)
    val = caption_corpus(preset.rooms("valtest"), spec, stride=args.val_stride, seed=args.seed)
    print(f"corpus: {len(train)} train views, {len(val)} val/test views "
          f"({time.perf_counter() - start:.0f} s)", flush=True)

    config = CaptionerConfig(seed=args.seed)
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    model, history = train_captioner(train.images, train.references, config,
                                     val=(val.images, val.references))
    candidates = caption_images(model, val.images, method="greedy")
    refs, cands = val.as_dicts(candidates)
    scores = caption_metrics(refs, cands)
    report = {
        "preset": preset.name, "train_rooms": len(preset.rooms("train")), "train_views": len(train),
        "eval_rooms": len(preset.rooms("valtest")), "eval_views": len(val),
        "metrics_on_valtest_views": scores, "history": history,
        "mistakes": mistakes(val, candidates), "seconds": time.perf_counter() - start,
        "command": "python tools/train_captioner.py " + " ".join(sys.argv[1:]),
    }
    save_captioner(args.out, model, report)
    write_report(args.out.with_name("REPORT.md"), report, args.out)
    print(json.dumps({"out": str(args.out), **scores}))


def write_report(path: Path, report: dict, weights: Path) -> None:
    m = report["metrics_on_valtest_views"]
    lines = [
        "# Captioner training report",
        "",
        f"Made by `{report['command']}` in {report['seconds'] / 60:.1f} min on a 2-core CPU.",
        f"Trained on {report['train_views']} views of {report['train_rooms']} train rooms; measured on "
        f"{report['eval_views']} views of the {report['eval_rooms']} val/test rooms (never seen in training), "
        "greedy decoding against each view's 5 references.",
        "",
        "| metric | value |", "|---|---|",
        *[f"| {k} | {v:.4f} |" for k, v in m.items()],
        "",
        f"Train loss per epoch: {', '.join(f'{x:.3f}' for x in report['history']['train_loss'])}",
        f"Val loss per epoch: {', '.join(f'{x:.3f}' for x in report['history'].get('val_loss', []))}",
        "",
        "## Typical mistakes (val/test views)",
        "",
        "| view | caption | a reference | wrong nouns |", "|---|---|---|---|",
        *[f"| {e['view']} | {e['caption']} | {e['reference']} | "
          f"{', '.join(e.get('wrong', [])) or '(names none of the objects)'} |"
          for e in report["mistakes"]],
        "",
        f"Weights: `{weights.name}` ({weights.stat().st_size / 2**20:.2f} MiB).",
    ]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
