"""The exercises of notebook 08, other description tasks: each a judge registered with its hints."""
from __future__ import annotations

import numpy as np

from esd_lib.app.exercises_registry import close_to, exercise
from esd_lib.describers.dense import DenseDescriber
from esd_lib.describers.interface import Description
from esd_lib.lexicon import caption_nouns
from esd_lib.scoring.matching import dense_weights, noun_terms
from esd_lib.scoring.scored_views import score_description


@exercise("08.1", "the number of regions DenseDescriber(min_confidence=0.6) keeps for each of the given views",
          "DenseDescriber(min_confidence=0.6).describe(images): len(d.regions) per view")
def _08_1(answer, images, min_confidence=0.6):
    strict = [len(d.regions) for d in DenseDescriber(min_confidence=min_confidence).describe(images)]
    loose = [len(d.regions) for d in DenseDescriber().describe(images)]
    if [int(x) for x in answer] == strict:
        return True, (f"{sum(strict)} regions at {min_confidence} against {sum(loose)} at the default "
                      f"{DenseDescriber().min_confidence}: fewer phrases, each weighted by its C(w)")
    return False, "not the region counts at min_confidence=0.6"


@exercise("08.2", "sim with k = 1 (boxes dropped) for the given detections and dense descriptions",
          "score_description(dets, Description(d.caption), config.score, V)[0].sim per view")
def _08_2(answer, detections, descriptions, score, vectors):
    plain = [score_description(list(de), Description(d.caption), score, vectors)[0].sim
             for de, d in zip(detections, descriptions)]
    dense = [score_description(list(de), d, score, vectors)[0].sim for de, d in zip(detections, descriptions)]
    if close_to(answer, plain, 1e-5):
        return True, f"mean sim {np.mean(plain):.3f} with k = 1 against {np.mean(dense):.3f} with k = IoU * C"
    return False, "not the k = 1 similarities"


@exercise("08.3", "the index of a view whose paragraph names an object no true region names (a hallucination)",
          "set(caption_nouns(paragraph)) - nouns of corpus.regions[i]'s phrases; keep object nouns (noun_terms)")
def _08_3(answer, paragraphs, regions, score):

    def invented(i):
        there = {n for t in regions[i] for p in t.phrases for n in caption_nouns(p)}
        return sorted(set(noun_terms(paragraphs[i], score)) - there)

    i = int(answer)
    extra = invented(i)
    if extra:
        n = sum(bool(invented(j)) for j in range(len(paragraphs)))
        return True, (f"view {i}'s paragraph names {extra}, which no true region names "
                      f"({n} of {len(paragraphs)} views do)")
    return False, f"every object noun of view {i}'s paragraph names a true region"


@exercise("08.4", "k(o, w) = IoU(BB(o), BB(w)) * C(w) written out: k(object_boxes, region_boxes, confidences)",
          "boxes are (x0, y0, x1, y1); intersection = max(0, min(x1) - max(x0)) * max(0, min(y1) - max(y0))")
def _08_4(answer):
    rng = np.random.default_rng(0)

    def boxes(n):
        a = rng.uniform(0, 48, (n, 2))
        return np.concatenate([a, a + rng.uniform(1, 16, (n, 2))], 1)

    obj, reg, conf = boxes(5), boxes(4), rng.uniform(0.3, 1, 4)
    kit = dense_weights(obj, reg, conf)
    if close_to(answer(obj, reg, conf), kit, 1e-6):
        return True, "equal to esd_lib.scoring.matching.dense_weights on 5 objects x 4 regions"
    return False, "differs from dense_weights on random boxes"
