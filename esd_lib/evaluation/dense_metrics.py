"""Dense captioning's own measure: DenseCap-style mean average precision over IoU and text thresholds.

DenseCap (Johnson et al. 2016) counts a predicted region as correct when its box overlaps a
still-unmatched true region by IoU >= t and its phrase is close enough to that region's
references (METEOR >= m), and averages the AP over t in {0.3, 0.4, 0.5, 0.6, 0.7} and six
METEOR thresholds. The kit keeps the IoU thresholds and replaces METEOR by three exact text
criteria, because its phrases come from a closed set of COCO-style names ("a blue couch",
"a sofa") where METEOR on 2-3 word phrases mostly measures the article and needs Java per pair:

* ``"any"``: the box alone (DenseCap's METEOR threshold 0: localisation AP);
* ``"noun"``: the phrase names the region's object: its nouns share one with the reference
  phrases (what the viewpoint score reads from a region);
* ``"exact"``: the phrase is one of the region's reference phrases (colour word included).

``mean_ap`` is the mean of the 5 x 3 APs; AP is the all-point interpolated area under the
precision-recall curve (PASCAL VOC 2010+), predictions of all views ranked by confidence::

    result = dense_ap(predictions, truths)   # {"mAP": .., "AP": {"any": {0.3: ..}}, ...}
"""
from __future__ import annotations

import numpy as np

from esd_lib.lexicon import caption_nouns, tokenize
from esd_lib.scoring.matching import box_iou

IOU_THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7)
TEXT_CRITERIA = ("any", "noun", "exact")


def text_match(phrase: str, references: list[str], criterion: str) -> bool:
    """Whether ``phrase`` passes ``criterion`` ("any", "noun" or "exact") against a region's references."""
    if criterion == "any":
        return True
    if criterion == "noun":
        ref_nouns = {n for r in references for n in caption_nouns(r)}
        return bool(set(caption_nouns(phrase)) & ref_nouns)
    if criterion == "exact":
        return tokenize(phrase) in [tokenize(r) for r in references]
    raise ValueError(f"criterion must be one of {TEXT_CRITERIA}, got {criterion!r}")


def average_precision(tp: np.ndarray, confidence: np.ndarray, n_true: int) -> float:
    """All-point interpolated AP of predictions flagged ``tp`` (bool (P,)) ranked by ``confidence``."""
    if n_true == 0:
        return float("nan")
    order = np.argsort(-np.asarray(confidence), kind="stable")
    hits = np.asarray(tp, dtype=np.float64)[order]
    cum = np.cumsum(hits)
    recall = np.concatenate([[0.0], cum / n_true, [cum[-1] / n_true if len(cum) else 0.0]])
    precision = np.concatenate([[1.0], cum / np.arange(1, len(hits) + 1), [0.0]])
    precision = np.maximum.accumulate(precision[::-1])[::-1]  # the envelope
    return float(np.sum((recall[1:] - recall[:-1]) * precision[1:]))


def dense_ap(predictions, truths, iou_thresholds=IOU_THRESHOLDS, criteria=TEXT_CRITERIA) -> dict:
    """DenseCap-style AP of dense captions.

    Args:
        predictions: per view a list of (box (x0, y0, x1, y1) pixels, phrase, confidence) (or
            :class:`~esd_lib.describers.interface.Region`).
        truths: per view a list of true regions with ``.box`` and ``.phrases``
            (:class:`~esd_lib.annotations.regions.TrueRegion`).

    Each prediction (most confident first, per view) takes the unmatched true region it overlaps
    most; it is a hit when that IoU >= t and its phrase passes the criterion. Returns
    ``{"mAP": mean, "AP": {criterion: {t: AP}}, "n_true": .., "n_predicted": ..}``.
    """
    if len(predictions) != len(truths):
        raise ValueError(f"{len(predictions)} views of predictions but {len(truths)} of truths")
    n_true = sum(len(t) for t in truths)
    table: dict = {c: {} for c in criteria}
    conf_all = np.array([float(p[2]) for preds in predictions for p in preds])
    for t in iou_thresholds:
        flags = {c: [] for c in criteria}
        for preds, trues in zip(predictions, truths):
            if not preds:
                continue
            order = np.argsort(-np.array([float(p[2]) for p in preds]), kind="stable")
            free = np.ones(len(trues), dtype=bool)
            ious = box_iou([preds[i][0] for i in order], [r.box for r in trues]) if trues else None
            hit = {c: np.zeros(len(preds), dtype=bool) for c in criteria}
            for rank, i in enumerate(order):
                if ious is None or not free.any():
                    continue
                j = int(np.argmax(np.where(free, ious[rank], -1.0)))
                if ious[rank, j] < t:
                    continue
                free[j] = False
                for c in criteria:
                    hit[c][i] = text_match(preds[i][1], trues[j].phrases, c)
            for c in criteria:
                flags[c].append(hit[c])
        for c in criteria:
            tp = np.concatenate(flags[c]) if flags[c] else np.zeros(0, dtype=bool)
            table[c][t] = average_precision(tp, conf_all, n_true)
    values = [v for c in criteria for v in table[c].values()]
    return {"mAP": float(np.mean(values)), "AP": table, "n_true": n_true, "n_predicted": int(len(conf_all)),
            "per_criterion": {c: float(np.mean(list(table[c].values()))) for c in criteria}}


def whole_view_baseline(n_views: int, phrase: str, size: int = 64) -> list[list[tuple]]:
    """The trivial dense captioner: one region per view, the whole image, one fixed phrase, confidence 1."""
    return [[((0.0, 0.0, float(size), float(size)), phrase, 1.0)] for _ in range(n_views)]
