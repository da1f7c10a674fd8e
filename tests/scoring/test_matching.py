"""Tests of esd_lib.scoring: the matching similarity and the viewpoint score."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esd_lib.captions.words import caption_noun_words
from esd_lib.config import ScoreConfig
from esd_lib.scoring import vectors
from esd_lib.scoring.matching import (
    box_iou,
    dense_weights,
    match,
    match_similarity,
    num_object_words,
    object_vocabulary,
    resolved_n,
    viewpoint_score,
)
from esd_lib.scoring.vectors import load_default

V = load_default()
WORDS = ["sofa", "couch", "tv", "television", "table", "desk", "chair", "bed", "lamp",
         "fridge", "refrigerator", "stove", "wall", "window", "banana", "qwzxvbnm"]
word_lists = st.lists(st.sampled_from(WORDS), max_size=6)
NORMS = st.sampled_from(["max", "min", "mean"])
FAST = settings(max_examples=60, deadline=None)


@FAST
@given(word_lists, word_lists, NORMS)
def test_sim_in_unit_interval(a, b, norm):
    assert 0.0 <= match_similarity(a, b, V, normalise=norm) <= 1.0


@FAST
@given(word_lists, word_lists, st.randoms(use_true_random=False), NORMS)
def test_sim_invariant_to_order(a, b, rnd, norm):
    a2, b2 = a[:], b[:]
    rnd.shuffle(a2)
    rnd.shuffle(b2)
    assert match_similarity(a, b, V, normalise=norm) == pytest.approx(
        match_similarity(a2, b2, V, normalise=norm), abs=1e-9)


@FAST
@given(word_lists, word_lists, NORMS)
def test_sim_symmetric_in_the_two_sets(a, b, norm):
    assert match_similarity(a, b, V, normalise=norm) == pytest.approx(
        match_similarity(b, a, V, normalise=norm), abs=1e-9)


@FAST
@given(st.lists(st.sampled_from(WORDS), min_size=1, max_size=6), NORMS)
def test_identical_sets_give_one(a, norm):
    assert match_similarity(a, list(reversed(a)), V, normalise=norm) == 1.0


@FAST
@given(word_lists)
def test_empty_sets_give_zero(a):
    assert match_similarity(a, [], V) == 0.0
    assert match_similarity([], a, V) == 0.0


def _brute_force(R):
    n, m = R.shape
    if n > m:
        return _brute_force(R.T)
    return max((sum(R[i, p[i]] for i in range(n)) for p in itertools.permutations(range(m), n)),
               default=0.0)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 5), st.integers(1, 5), st.integers(0, 2**31 - 1))
def test_matching_equals_brute_force(n, m, seed):
    rng = np.random.default_rng(seed)
    objs = [f"o{i}" for i in range(n)]
    nouns = [f"w{j}" for j in range(m)]
    kv = vectors.from_arrays(objs + nouns, rng.normal(size=(n + m, 4)))
    k = rng.random((n, m))
    got = match(objs, nouns, kv, weights=k)
    R = np.maximum(vectors.cosine_matrix(kv, objs, nouns), 0) * k
    np.testing.assert_allclose(got.R, R)
    assert got.total == pytest.approx(_brute_force(R), abs=1e-9)
    assert got.similarity == pytest.approx(_brute_force(R) / max(n, m), abs=1e-9)
    assert len({i for i, _ in got.pairs}) == len(got.pairs) == len({j for _, j in got.pairs})


def test_normalisations():
    a, b = ["toilet", "sink", "towel"], ["toilet", "sink"]
    assert match_similarity(a, b, V, normalise="max") == pytest.approx(2 / 3)
    assert match_similarity(a, b, V, normalise="min") == pytest.approx(1.0)
    assert match_similarity(a, b, V, normalise="mean") == pytest.approx(0.8)
    with pytest.raises(ValueError):
        match_similarity(a, b, V, normalise="sum")


def test_negative_cosines_clipped():
    kv = vectors.from_arrays(["a", "b"], np.array([[1.0, 0.0], [-1.0, 0.0]]))
    assert match_similarity(["a"], ["b"], kv) == 0.0
    assert match(["a"], ["b"], kv).pairs == []
    assert match(["a"], ["b"], kv, clip_negative=False).R[0, 0] == pytest.approx(-1.0)
    assert match_similarity(["a"], ["b"], kv, clip_negative=False) == 0.0  # still in [0, 1]


def test_oov_matches_only_itself():
    assert match_similarity(["qwzxvbnm"], ["sofa"], V) == 0.0
    assert match_similarity(["qwzxvbnm"], ["qwzxvbnm"], V) == 1.0


def test_issue_check_caption_vs_wall():
    good = match_similarity(["sofa", "television"],
                            caption_noun_words("a living room with a couch and a tv"), V)
    bad = match_similarity(["sofa", "television"], caption_noun_words("a white wall"), V)
    assert good > 0.75 and good > bad + 0.3


def test_matching_pairs_for_drawing():
    m = match(["sofa", "television"], ["tv", "couch"], V)
    assert sorted(m.word_pairs(), key=lambda t: t[0])[0][:2] == ("sofa", "couch")
    assert m.R.shape == (2, 2)


def test_box_iou_and_dense_weights():
    a = [[0, 0, 10, 10], [20, 20, 30, 30]]
    b = [[0, 0, 10, 10], [5, 0, 15, 10], [0, 0, 0, 0]]
    iou = box_iou(a, b)
    np.testing.assert_allclose(iou, [[1, 1 / 3, 0], [0, 0, 0]])
    k = dense_weights(a, b, [0.5, 1.0, 1.0])
    np.testing.assert_allclose(k, [[0.5, 1 / 3, 0], [0, 0, 0]])
    with pytest.raises(ValueError):
        dense_weights(a, b, [2.0, 1.0, 1.0])
    sim = match_similarity(["sofa", "tv"], ["couch", "television", "tv"], V, weights=k)
    assert 0.0 <= sim <= 1.0
    with pytest.raises(ValueError):
        match_similarity(["sofa"], ["couch"], V, weights=k)


def test_num_object_words():
    vocab = object_vocabulary()
    assert num_object_words() == len(vocab) == len(set(vocab))
    assert {"coffee", "table", "tv", "stand", "sofa"} <= set(vocab)
    assert not {"wall", "window", "door", "ceiling", "void"} & set(vocab)


def test_viewpoint_score_terms():
    t = viewpoint_score(["sofa", "television", "sofa"], ["couch", "tv"], V, ScoreConfig(lam=1.0, num_words=50))
    assert t.richness == pytest.approx(2 / 50)
    assert t.score == pytest.approx(t.sim + t.richness)
    assert viewpoint_score([], [], V).score == 0.0


def test_score_config():
    cfg = ScoreConfig()
    assert cfg.lam == 5.0 and cfg.normalise == "max" and cfg.clip_negative
    assert resolved_n(cfg) == num_object_words() and resolved_n(ScoreConfig(num_words=7)) == 7
    assert viewpoint_score(["sofa"], ["couch"], V, cfg).richness == pytest.approx(5.0 / num_object_words())
    with pytest.raises(ValueError):
        ScoreConfig(normalise="sum")
