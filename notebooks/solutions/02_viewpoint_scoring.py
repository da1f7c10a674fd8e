"""Solutions of notebook 02's exercises (the viewpoint score)."""
import dataclasses

import numpy as np

from esd_lib.evaluation.perception import MIN_VISIBLE_PIXELS, is_grounded
from esd_lib.scoring import vectors
from esd_lib.scoring.matching import match, object_terms, resolved_n
from esd_lib.scoring.scored_views import rescore


def ex_02_1(worlds, score):
    five = dataclasses.replace(score, lam=5.0)
    sizes = []
    for w in worlds:
        s = rescore(w.scores, five)["score"]
        sizes.append(int((s >= 0.95 * s.max()).sum()))
    return float(np.mean(sizes))


def ex_02_2(score, labels=("Sofa", "Window", "Door", "Wall")):
    return object_terms(list(labels), dataclasses.replace(score, structural="openings"))


def ex_02_3(world, class_ids, score):
    for v in world.targets():
        ids, n = np.unique(class_ids[v], return_counts=True)
        visible = frozenset(ids[n >= MIN_VISIBLE_PIXELS].tolist())
        if not is_grounded(str(world.scores.captions[v]), visible, score):
            return int(v)
    return "none"


def score_of(world, v, score):
    """sim (the matching over the caption's nouns) + lam * |O(I)| / N."""
    objs, nouns = world.scores.terms_of(v)
    sim = match(objs, nouns, vectors.load_default(), normalise=score.normalise).similarity
    return sim + score.lam * len(set(objs)) / resolved_n(score)


def ex_02_4(world, score, views=None):
    return score_of
