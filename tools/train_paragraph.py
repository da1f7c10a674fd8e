"""Train the kit's image-paragraph describer and write the shipped weights and report.

    python tools/train_paragraph.py                          # paper preset's train rooms, every 10th view
    python tools/train_paragraph.py --preset quick --epochs 1 --out /tmp/par.pt   # a smoke run

Writes ``data/paragraph/paragraph.pt`` (float16 weights + vocabulary + config + report, loadable
with ``torch.load(weights_only=True)``) and ``data/paragraph/REPORT.md``: BLEU/METEOR/ROUGE_L/CIDEr
of greedy paragraphs of val/test-room views (never trained on) against their 3 reference paragraphs.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from esd_lib.annotations.regions import join_sentences, target_corpus
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.describers.paragraph import ParagraphConfig, paragraph_texts, save_paragraph, train_paragraph
from esd_lib.describers.show_and_tell import DEFAULT_CAPTIONER, load_captioner
from esd_lib.evaluation.caption_metrics import caption_metrics

DEFAULT_OUT = REPO / "data" / "paragraph" / "paragraph.pt"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--stride", type=int, default=10, help="every n-th viewpoint of the train rooms")
    ap.add_argument("--val-stride", type=int, default=20, help="every n-th viewpoint of the val/test rooms")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--init-cnn", type=Path, default=DEFAULT_CAPTIONER,
                    help="captioner file whose CNN the paragraph model starts from ('' for none)")
    ap.add_argument("--train-cnn", action="store_true", help="train the CNN too (default: frozen)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    preset = load_config(args.preset)
    start = time.perf_counter()
    train = target_corpus(preset.rooms("train"), preset.render, stride=args.stride, seed=args.seed)
    val = target_corpus(preset.rooms("valtest"), preset.render, stride=args.val_stride, seed=args.seed)
    print(f"corpus: {len(train)} train views, {len(val)} val/test views", flush=True)
    config = ParagraphConfig(seed=args.seed, freeze_cnn=not args.train_cnn)
    cnn_state = load_captioner(args.init_cnn)[0].cnn.state_dict() if str(args.init_cnn) else None
    if args.epochs is not None:
        config = replace(config, epochs=args.epochs)
    model, history = train_paragraph(train.images, train.paragraphs, config, val=(val.images, val.paragraphs),
                                     cnn_state=cnn_state)
    texts = paragraph_texts(model, val.images)
    keys = [f"{r}/{v}" for r, v in val.index]
    refs = {k: [join_sentences(p) for p in ps] for k, ps in zip(keys, val.paragraphs)}
    scores = caption_metrics(refs, dict(zip(keys, texts)))
    report = {"preset": preset.name, "train_views": len(train), "eval_views": len(val),
              "metrics_on_valtest_views": scores, "history": history,
              "examples": [{"view": k, "paragraph": t, "reference": refs[k][0]}
                           for k, t in list(zip(keys, texts))[::97][:8]],
              "seconds": time.perf_counter() - start,
              "command": "python tools/train_paragraph.py " + " ".join(sys.argv[1:])}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    save_paragraph(args.out, model, report)
    write_report(args.out.with_name("REPORT.md"), report, args.out)
    print(json.dumps({"out": str(args.out), **scores, "train_loss": history["train_loss"],
                      "val_loss": history["val_loss"]}))


def write_report(path: Path, report: dict, weights: Path) -> None:
    m = report["metrics_on_valtest_views"]
    lines = ["# Paragraph describer training report", "",
             f"Made by `{report['command']}` in {report['seconds'] / 60:.1f} min on a shared 2-core CPU "
             "(1 torch thread).",
             f"Trained on {report['train_views']} views of the {report['preset']} preset's train rooms; measured on "
             f"{report['eval_views']} views of its val/test rooms (never seen in training), greedy decoding against "
             "each view's 3 reference paragraphs.", "",
             "| metric | value |", "|---|---|", *[f"| {k} | {v:.4f} |" for k, v in m.items()], "",
             f"Train loss (words + stop) per epoch: {', '.join(f'{x:.3f}' for x in report['history']['train_loss'])}",
             f"Val loss per epoch: {', '.join(f'{x:.3f}' for x in report['history']['val_loss'])}", "",
             "## Examples (val/test views)", "", "| view | paragraph | a reference |", "|---|---|---|",
             *[f"| {e['view']} | {e['paragraph']} | {e['reference']} |" for e in report["examples"]], "",
             f"Weights: `{weights.name}` ({weights.stat().st_size / 2**20:.2f} MiB)."]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
