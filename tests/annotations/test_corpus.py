"""Tests of the captioner corpus's report of typical mistakes (esd_lib.annotations.corpus)."""
from __future__ import annotations

import numpy as np

from esd_lib.annotations.corpus import CaptionCorpus, mistake_kind, mistakes

TOILET_VIEW = ["a toilet and a sink", "a white toilet next to a sink by a wall on a floor"]


def hand_made_corpus(captions_and_references: list[tuple[str, list[str]]]) -> tuple[CaptionCorpus, list[str]]:
    """A corpus of blank images, one per (caption, references), with the captions as candidates."""
    n = len(captions_and_references)
    corpus = CaptionCorpus(np.zeros((n, 2, 2, 3), np.uint8), [refs for _, refs in captions_and_references],
                           [("FloorPlan401", i) for i in range(n)])
    return corpus, [cap for cap, _ in captions_and_references]


def test_mistake_kind_of_single_captions():
    assert mistake_kind(TOILET_VIEW, "a toaster on a counter") == ("hallucination", ["counter", "toaster"])
    assert mistake_kind(TOILET_VIEW, "a toilet and a bathtub") == ("hallucination", ["bathtub"])
    assert mistake_kind(TOILET_VIEW, "a white wall") == ("omission", [])  # names none of the objects
    assert mistake_kind(TOILET_VIEW, "a toilet") == (None, [])
    assert mistake_kind(["a white wall", "a wall and a floor"], "a white wall") == (None, [])  # a bare view


def test_hallucinations_past_the_limit_are_not_filed_as_omissions():
    """Eight hallucinations that also miss every reference noun, then two true omissions: with
    limit 5, five hallucinations (each with its wrong nouns) and the two omissions come back."""
    wrong_nouns = ["toaster", "bed", "television", "laptop", "couch", "microwave", "oven", "refrigerator"]
    cases = [(f"a {noun} in a room", TOILET_VIEW) for noun in wrong_nouns]
    cases += [("a white wall", TOILET_VIEW), ("a wall and a floor", TOILET_VIEW)]
    corpus, captions = hand_made_corpus(cases)
    found = mistakes(corpus, captions, limit=5)
    kinds = [m["kind"] for m in found]
    assert kinds == ["hallucination"] * 5 + ["omission"] * 2, found
    for m in found[:5]:
        assert m["wrong"] == [m["caption"].split()[1]] and m["wrong"][0] in wrong_nouns, m
    assert {m["caption"] for m in found[5:]} == {"a white wall", "a wall and a floor"}, found
    assert all(m["wrong"] == [] and m["reference"] == TOILET_VIEW[0] for m in found[5:]), found
