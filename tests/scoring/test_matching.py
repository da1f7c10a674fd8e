"""Tests of esd_lib.scoring: the matching similarity and the viewpoint score."""
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esd_lib.config import ScoreConfig
from esd_lib.lexicon import caption_noun_words, object_classes
from esd_lib.scoring import vectors
from esd_lib.scoring.matching import (
    box_iou,
    dense_weights,
    match,
    match_similarity,
    noun_terms,
    object_terms,
    resolved_n,
    viewpoint_score,
)
from esd_lib.scoring.vectors import load_default
from esd_lib.sim import CLASS_ID

V = load_default()
WORDS = ["sofa", "couch", "tv", "television", "table", "desk", "chair", "bed", "lamp",
         "fridge", "refrigerator", "stove", "wall", "window", "banana", "qwzxvbnm"]
word_lists = st.lists(st.sampled_from(WORDS), max_size=6)
NORMS = st.sampled_from(["max", "min", "mean"])  # the symmetric normalisations
ALL_NORMS = st.sampled_from(["nouns", "objects", "max", "min", "mean"])
FAST = settings(max_examples=60, deadline=None)


@FAST
@given(word_lists, word_lists, ALL_NORMS)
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
@given(word_lists, word_lists)
def test_nouns_normalisation_is_objects_seen_from_the_other_side(a, b):
    assert match_similarity(a, b, V, normalise="nouns") == pytest.approx(
        match_similarity(b, a, V, normalise="objects"), abs=1e-9)


@FAST
@given(st.lists(st.sampled_from(WORDS), min_size=1, max_size=6), ALL_NORMS)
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
    got = match(objs, nouns, kv, weights=k, normalise="max")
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
    assert match_similarity(a, b, V, normalise="objects") == pytest.approx(2 / 3)
    assert match_similarity(a, b, V, normalise="nouns") == pytest.approx(1.0)  # every noun is there
    assert match_similarity(b, a + ["bed"], V, normalise="nouns") == pytest.approx(2 / 4)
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


def test_a_label_is_one_term():
    cfg, words = ScoreConfig(), ScoreConfig(units="words")
    assert object_terms(["CoffeeTable", "Sofa", "CoffeeTable"], cfg) == ["coffee table", "sofa"]
    assert object_terms(["CoffeeTable", "Sofa"], words) == ["coffee", "table", "sofa"]
    assert noun_terms("a floor lamp next to a coffee table", cfg) == ["floor lamp", "coffee table"]
    # one object counts once in |O| whatever its label's length
    assert viewpoint_score(["coffee table"], ["coffee table"], V, cfg).richness == pytest.approx(1 / resolved_n(cfg))
    # "floor lamp" is a lamp: the structural noun "floor" is not an object noun, so it cannot match
    assert noun_terms("a floor lamp on the floor", cfg) == ["floor lamp"]
    assert vectors.cosine(V, "floor lamp", "lamp") > vectors.cosine(V, "floor lamp", "sofa")


def test_structural_classes_on_both_sides():
    labels = ["Sofa", "Door", "Window", "Wall"]
    none, openings, every = (ScoreConfig(structural=s) for s in ("none", "openings", "all"))
    assert object_terms(labels, none) == ["sofa"]
    assert object_terms(labels, openings) == ["sofa", "door", "window"]
    assert object_terms(labels, every) == ["sofa", "door", "window", "wall"]
    caption = "a door and a window next to a couch"
    assert noun_terms(caption, none) == ["couch"] and noun_terms(caption, openings) == ["door", "window", "couch"]
    assert resolved_n(none) < resolved_n(openings) < resolved_n(every)
    assert object_classes(none).isdisjoint({CLASS_ID["Door"], CLASS_ID["Wall"], CLASS_ID["Void"]})


def test_n_counts_what_the_detector_can_report():
    n_classes, n_words = resolved_n(ScoreConfig()), resolved_n(ScoreConfig(units="words"))
    assert n_classes == len(object_classes(ScoreConfig())) == 44
    assert n_words > n_classes  # two-word labels count twice in words
    assert resolved_n(ScoreConfig(num_objects=7)) == 7


def test_word_lists_must_be_lists():
    with pytest.raises(TypeError, match="string"):
        viewpoint_score("sofa", "sofa", V)
    with pytest.raises(TypeError, match="string"):
        match(["sofa"], "sofa", V)


def test_viewpoint_score_terms():
    t = viewpoint_score(["sofa", "television", "sofa"], ["couch", "tv"], V, ScoreConfig(lam=1.0, num_objects=50))
    assert t.richness == pytest.approx(2 / 50)
    assert t.score == pytest.approx(t.sim + t.richness)
    assert viewpoint_score([], [], V).score == 0.0


def test_score_config():
    cfg = ScoreConfig()
    assert cfg.normalise == "nouns" and cfg.units == "classes" and cfg.structural == "none" and cfg.clip_negative
    assert viewpoint_score(["sofa"], ["couch"], V, cfg).richness == pytest.approx(cfg.lam / resolved_n(cfg))
    with pytest.raises(ValueError):
        ScoreConfig(normalise="sum")


@pytest.mark.parametrize("call, error, message", [
    (lambda: match(["sofa", None], ["couch"], V), TypeError, r"object_words\[1\] must be a string term, got None"),
    (lambda: match(["sofa"], ["couch", float("nan")], V), TypeError, r"noun_words\[1\] must be a string term, got nan"),
    (lambda: match(["sofa"], None, V), TypeError, "noun_words must be a list of terms, got None"),
    (lambda: viewpoint_score([np.nan], ["couch"], V), TypeError, r"object_words\[0\] must be a string term"),
    (lambda: object_terms(["Sofa", None], ScoreConfig()), TypeError, r"labels\[1\] must be a string term"),
    (lambda: object_terms("Sofa", ScoreConfig()), TypeError, "labels must be a list of terms, got the string"),
    (lambda: object_terms(["Sofa", "Nosuch"], ScoreConfig()), ValueError, r"labels \['Nosuch'\] are not class names"),
    (lambda: noun_terms(None, ScoreConfig()), TypeError, "text must be a string, got None"),
])
def test_none_and_nan_in_word_lists_are_named(call, error, message):
    with pytest.raises(error, match=message):
        call()
