"""Tests of esd_lib.lexicon: tokens, bag of words, lexicon nouns."""
import pytest

from esd_lib.lexicon import STOP_WORDS, bag_of_words, caption_noun_words, caption_nouns, singularize, tokenize


def test_tokenize():
    assert tokenize("A man's TV-stand, isn't it?") == ["a", "man", "tv", "stand", "isnt", "it"]
    # the captioner's vocabulary is built with the same tokenizer
    assert tokenize("A Living-room, with TWO chairs!") == ["a", "living", "room", "with", "two", "chairs"]


def test_bag_of_words_drops_stop_words_keeps_order_and_repeats():
    assert bag_of_words("A table and a chair next to the table.") == ["table", "chair", "table"]
    assert not set(bag_of_words("the of a an and with")) & STOP_WORDS


def test_plurals():
    assert caption_nouns("two chairs and shelves") == ["chair", "shelf"]
    assert caption_nouns("boxes, vases and curtains") == ["box", "vase", "curtain"]


@pytest.mark.parametrize("word,singular", [
    ("chairs", "chair"), ("shelves", "shelf"), ("boxes", "box"), ("glass", "glass"),
    ("glasses", "glass"), ("has", "has"), ("bus", "bus"), ("this", "this"), ("knives", "knife"),
])
def test_singularize(word, singular):
    assert singularize(word) == singular


def test_multi_word_nouns_matched_first():
    assert caption_nouns("a dining table") == ["dining table"]
    assert caption_nouns("a dining table and a table") == ["dining table", "table"]
    assert caption_nouns("a teddy bear on a tv stand") == ["teddy bear", "tv stand"]
    assert caption_noun_words("a dining table and a table") == ["dining", "table"]


def test_duplicates_removed_in_order():
    assert caption_nouns("a chair, a couch and two chairs") == ["chair", "couch"]


@pytest.mark.parametrize("caption,nouns", [
    ("a living room with a couch and a tv", ["couch", "tv"]),
    ("a kitchen with a refrigerator and a stove", ["refrigerator", "stove"]),
    ("a white wall with a window", ["wall", "window"]),
    ("a bathroom with a toilet and a sink", ["toilet", "sink"]),
    ("a bedroom with a bed and a nightstand", ["bed", "nightstand"]),
    ("a picture of a kitchen with an orange couch", ["couch"]),
    ("a picture on the wall", ["picture", "wall"]),
    ("", []),
])
def test_typical_captions(caption, nouns):
    assert caption_nouns(caption) == nouns


def test_scene_nouns_optional():
    assert caption_nouns("a living room with a couch", include_scene=True) == ["living room", "couch"]
    assert caption_noun_words("a living room with a couch", include_scene=True) == [
        "living", "room", "couch"]


def test_short_plurals():
    from esd_lib.lexicon import caption_nouns, singularize

    assert singularize("tvs") == "tv"
    assert caption_nouns("two tvs on a shelf") == ["tv", "shelf"]


@pytest.mark.parametrize("caption", [None, float("nan"), 3, ["a", "sofa"]])
def test_a_caption_that_is_not_a_string_is_a_type_error_naming_it(caption):
    for function in (caption_nouns, caption_noun_words, tokenize, bag_of_words):
        with pytest.raises(TypeError, match=r"^caption must be a string, got .* of type"):
            function(caption)
