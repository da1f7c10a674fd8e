"""The exercises of notebook 02, the score: each a judge registered with its hints."""
from __future__ import annotations

import dataclasses

import numpy as np

from esd_lib.app.exercises_registry import as_float, as_names, exercise
from esd_lib.evaluation.perception import MIN_VISIBLE_PIXELS, is_grounded
from esd_lib.scoring.matching import object_terms
from esd_lib.scoring.scored_views import rescore


def _band(score, gamma=0.95):
    score = np.asarray(score)
    return np.flatnonzero(score >= gamma * score.max())


@exercise("02.1", "the mean band size over the val/test rooms with score.lam=5",
          "the band of a room is its viewpoints scoring at least 0.95 of the room's best; only lam changes, so "
          "the cached captions and detections can be scored again without rebuilding anything",
          "esd_lib.scoring.scored_views.rescore re-scores a world's views under another ScoreConfig, and "
          "dataclasses.replace(config.score, lam=5) is that config; then average the band sizes over the rooms",
          "rescore(w.scores, dataclasses.replace(config.score, lam=5))['score'] per world, then count "
          "score >= 0.95 * max")
def _02_1(answer, worlds, score):
    five = dataclasses.replace(score, lam=5.0)
    sizes = [len(_band(rescore(w.scores, five)["score"])) for w in worlds]
    now = [len(_band(w.score)) for w in worlds]
    if abs(as_float(answer) - np.mean(sizes)) < 1e-6:
        return True, (f"lam=5: {np.mean(sizes):.1f} band viewpoints per room against {np.mean(now):.1f} "
                      f"with lam={score.lam:g}")
    return False, (f"{as_float(answer):.2f} is not the mean band size with lam=5 "
                   f"(lam={score.lam:g} gives {np.mean(now):.1f})")


@exercise("02.2", "the object terms of ['Sofa', 'Window', 'Door', 'Wall'] with score.structural=openings",
          "score.structural decides which structural classes (walls, windows, doors) count as objects; one "
          "function of esd_lib.scoring.matching turns detector labels into the terms the score matches",
          "object_terms(labels, dataclasses.replace(config.score, structural='openings'))")
def _02_2(answer, score, labels=("Sofa", "Window", "Door", "Wall")):
    openings = object_terms(list(labels), dataclasses.replace(score, structural="openings"))
    default = object_terms(list(labels), score)
    if as_names(answer, "{'sofa', ...}") == set(openings):
        extra = sorted(set(openings) - set(default))
        return True, (f"{openings}: {', '.join(extra) or 'nothing'} now count(s) as objects, so a view of a bare "
                      "window or door earns richness and can match a caption's 'window'")
    return False, f"{list(answer)} are not the terms under structural=openings"


@exercise("02.3", "a band viewpoint of the room whose caption names something not visible ('none' if none is)",
          "for v in world.targets(): is_grounded(caption, visible classes of class_ids[v], config.score); "
          "visible = at least MIN_VISIBLE_PIXELS pixels")
def _02_3(answer, world, class_ids, score):
    band = world.targets()

    def wrong(v):
        ids, n = np.unique(class_ids[v], return_counts=True)
        return not is_grounded(str(world.scores.captions[v]), frozenset(ids[n >= MIN_VISIBLE_PIXELS].tolist()), score)

    wrongs = [int(v) for v in band if wrong(v)]
    if isinstance(answer, str):
        if answer == "none" and not wrongs:
            return True, f"every band caption of {world.room_id} is grounded: try another room_index"
        return False, (f"{len(wrongs)} band viewpoint(s) of {world.room_id} have a wrong caption" if wrongs
                       else "answer a viewpoint index or 'none'")
    v = int(answer)
    if v not in band:
        return False, f"v{v} is not in the band of {world.room_id}"
    if v not in wrongs:
        return False, f"v{v}'s caption {str(world.scores.captions[v])!r} names only visible objects"
    objs, _ = world.scores.terms_of(v)
    return True, f"v{v}: caption {str(world.scores.captions[v])!r}; the detector saw {objs}"


@exercise("02.4", "the score of a viewpoint written out: score_of(world, v, config.score) = sim + lam |O| / N",
          "objs, nouns = world.scores.terms_of(v); sim = match(objs, nouns, V, normalise=score.normalise)"
          ".similarity; N = resolved_n(score)")
def _02_4(answer, world, score, views=None):
    views = range(0, world.num_viewpoints, max(1, world.num_viewpoints // 16)) if views is None else views
    bad = [v for v in views if abs(as_float(answer(world, v, score)) - float(world.scores.score[v])) > 1e-5]
    if bad:
        v = bad[0]
        return False, f"v{v}: yours {as_float(answer(world, v, score)):.4f}, the library's {world.scores.score[v]:.4f}"
    return True, f"equal to the library's score on {len(list(views))} viewpoints of {world.room_id}"
