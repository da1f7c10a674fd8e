"""Solutions of notebook 08's exercises (dense captioning and paragraphs)."""
import numpy as np

from esd_lib.describers.dense import DenseDescriber
from esd_lib.describers.interface import Description
from esd_lib.lexicon import caption_nouns
from esd_lib.scoring.matching import noun_terms
from esd_lib.scoring.scored_views import score_description


def ex_08_1(images, min_confidence=0.6):
    return [len(d.regions) for d in DenseDescriber(min_confidence=min_confidence).describe(images)]


def ex_08_2(detections, descriptions, score, vectors):
    return [score_description(list(de), Description(d.caption), score, vectors)[0].sim
            for de, d in zip(detections, descriptions)]


def ex_08_3(paragraphs, regions, score):
    for i, (text, regs) in enumerate(zip(paragraphs, regions)):
        there = {n for t in regs for p in t.phrases for n in caption_nouns(p)}
        if set(noun_terms(text, score)) - there:
            return i
    return None


def k_matrix(object_boxes, region_boxes, confidences):
    """k(o, w) = IoU(BB(o), BB(w)) * C(w), (n objects, m regions)."""
    a, b = np.asarray(object_boxes, float)[:, None], np.asarray(region_boxes, float)[None]
    w = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    h = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = w * h
    def area(x):
        return (x[..., 2] - x[..., 0]) * (x[..., 3] - x[..., 1])

    return inter / (area(a) + area(b) - inter) * np.asarray(confidences, float)[None]


def ex_08_4():
    return k_matrix
