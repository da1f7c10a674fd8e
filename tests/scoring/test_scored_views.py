"""Scored viewpoints: captions, detections and scores per view, cached and invalidated."""
import numpy as np
import pytest

from esd_lib.annotations.references import references_for_views
from esd_lib.config import DetectorConfig, RenderSpec, ScoreConfig
from esd_lib.renders.views import load_spec_room, load_views, views_file
from esd_lib.scoring.matching import resolved_n
from esd_lib.scoring.scored_views import (
    build_scores,
    load_scores,
    reference_scores,
    rescore,
    scores_key,
    scores_path,
    split_terms,
)

from worlds import MeanColourDescriber

ROOM = "FloorPlan401"
SPEC = RenderSpec(size=16)


def test_scores_cover_every_view_and_are_consistent(tmp_path):
    scores = load_scores(views_file(ROOM, SPEC, tmp_path), MeanColourDescriber())
    views = load_views(ROOM, SPEC, root=tmp_path)
    assert len(scores.score) == len(scores.captions) == len(scores.detections) == len(views)
    np.testing.assert_allclose(scores.score, scores.sim + scores.richness, rtol=1e-6)
    assert 0 <= scores.sim.min() and scores.sim.max() <= 1
    assert scores.best == int(np.argmax(scores.score)) and scores.s_max == pytest.approx(scores.score.max())
    band = scores.targets()
    assert scores.best in band and np.all(scores.score[band] >= 0.95 * scores.s_max)
    # a view whose caption names a detected toilet scores above one described as a wall
    terms = [scores.terms_of(v) for v in range(len(scores.captions))]
    toilet = [v for v, (objs, nouns) in enumerate(terms) if "toilet" in objs and "toilet" in nouns]
    wall = [v for v, c in enumerate(scores.captions) if c == "a white wall" and "toilet" in terms[v][0]]
    assert toilet and wall
    assert scores.sim[toilet].mean() > scores.sim[wall].mean()


def test_cached_scores_are_reused_and_invalidated(tmp_path):
    d = MeanColourDescriber()
    build_scores([ROOM], d, SPEC, root=tmp_path, progress=False)
    calls = d.calls
    build_scores([ROOM], d, SPEC, root=tmp_path, progress=False)
    assert d.calls == calls, "a valid cache must not be recomputed"
    keys = {
        scores_key(views_file(ROOM, SPEC), d, DetectorConfig(), ScoreConfig()),
        scores_key(views_file(ROOM, SPEC), MeanColourDescriber("other-weights"), DetectorConfig(), ScoreConfig()),
        scores_key(views_file(ROOM, SPEC), d, DetectorConfig(noise=False), ScoreConfig()),
        scores_key(views_file(ROOM, SPEC), d, DetectorConfig(), ScoreConfig(lam=2.0)),
        scores_key(views_file(ROOM, RenderSpec(size=32)), d, DetectorConfig(), ScoreConfig()),
    }
    assert len(keys) == 5, "describer, detector, score config and renders all key the file"


def test_corrupt_scores_are_rebuilt(tmp_path):
    d = MeanColourDescriber()
    path = build_scores([ROOM], d, SPEC, root=tmp_path, progress=False)[ROOM]
    good = load_scores(views_file(ROOM, SPEC, tmp_path), d).score
    path.write_bytes(b"not a zip file")
    with pytest.warns(UserWarning, match="rebuilding the scores of"):
        build_scores([ROOM], d, SPEC, root=tmp_path, progress=False)
    np.testing.assert_array_equal(load_scores(views_file(ROOM, SPEC, tmp_path), d, build=False).score, good)
    assert path == scores_path(ROOM, scores_key(views_file(ROOM, SPEC), d, DetectorConfig(), ScoreConfig()), tmp_path)


def test_dense_regions_weight_the_matching(tmp_path):
    plain = load_scores(views_file(ROOM, SPEC, tmp_path), MeanColourDescriber())
    dense = load_scores(views_file(ROOM, SPEC, tmp_path), MeanColourDescriber("dense", regions=True))
    # k = IoU * confidence <= 1 can only lower the matched weights
    assert np.all(dense.sim <= plain.sim + 1e-6)
    assert (dense.sim < plain.sim - 1e-6).any()


def test_rescore_equals_scoring_from_scratch(tmp_path):
    d = MeanColourDescriber()
    scores = load_scores(views_file(ROOM, SPEC, tmp_path), d)
    for config in (ScoreConfig(), ScoreConfig(lam=3.0, normalise="max", units="words"),
                   ScoreConfig(structural="openings")):
        again = rescore(scores, config)
        fresh = load_scores(views_file(ROOM, SPEC, tmp_path), d, config=config)
        np.testing.assert_allclose(again["score"], fresh.score, rtol=1e-6)
        np.testing.assert_allclose(again["sim"], fresh.sim, rtol=1e-6)


def test_rescore_keeps_dense_regions(tmp_path):
    d = MeanColourDescriber("dense", regions=True)
    scores = load_scores(views_file(ROOM, SPEC, tmp_path), d)
    assert scores.regions is not None and any(scores.regions)
    v = next(i for i, r in enumerate(scores.regions) if r)
    assert scores.description(v).regions[0].text == "a toilet"
    for config in (ScoreConfig(), ScoreConfig(lam=3.0, normalise="max")):
        again = rescore(scores, config)
        fresh = load_scores(views_file(ROOM, SPEC, tmp_path), d, config=config)
        np.testing.assert_allclose(again["sim"], fresh.sim, rtol=1e-6)  # k = IoU * C, not 1


def test_reference_scores_score_the_first_reference_caption_by_hand(small_worlds):
    world = small_worlds[0]  # FloorPlan401 at 16 px, scored with the stand-in describer
    views = views_file(world.room_id, SPEC, world.cache_dir).load()
    refs = reference_scores(views, world.scores)
    assert refs.score.shape == world.score.shape and refs.score.dtype == np.float32
    # U(I) is the first of the caption corpus's five references of each view (privileged)
    firsts = [r[0] for r in references_for_views(views, load_spec_room(world.room_id, SPEC), n=5)]
    assert list(refs.captions) == firsts
    # the world's own detections: the same objects, the same richness
    np.testing.assert_array_equal(refs.object_terms, world.scores.object_terms)
    np.testing.assert_allclose(refs.richness, world.scores.richness, rtol=1e-6)
    # by hand: a reference naming exactly the detected objects matches them all (sim = 1), so
    # score = 1 + lambda * |O| / N with lambda = 1, N = 44 (e.g. "a shower curtain next to a
    # bathtub" with a shower curtain and a bathtub detected: 1 + 2 / 44)
    assert resolved_n(ScoreConfig()) == 44
    exact = [v for v in range(len(refs.score))
             if (objs := set(split_terms(refs.object_terms[v]))) and objs == set(split_terms(refs.noun_terms[v]))]
    assert exact
    for v in exact:
        n = len(split_terms(refs.object_terms[v]))
        assert refs.sim[v] == pytest.approx(1.0) and refs.score[v] == pytest.approx(1 + n / 44)
    # a reference naming no object ("a close up of a white wall") matches nothing: score = richness
    bare = [v for v in range(len(refs.score)) if not split_terms(refs.noun_terms[v])]
    assert bare and np.all(refs.sim[bare] == 0) and np.array_equal(refs.score[bare], refs.richness[bare])
    # other references (seed 1) give another score field of the same shape
    other = reference_scores(views, world.scores, seed=1)
    assert other.score.shape == refs.score.shape
    assert (other.captions != refs.captions).any() and (other.score != refs.score).any()
