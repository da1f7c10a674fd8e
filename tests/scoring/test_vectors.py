"""Tests of esd_lib.scoring.vectors: the shipped GloVe subset, user files, OOV handling."""
import hashlib

import numpy as np
import pytest
from gensim.models import KeyedVectors

from esd_lib.lexicon import ALL_NOUNS, label_words
from esd_lib.scoring import vectors
from esd_lib.scoring.vectors import cosine, cosine_matrix, load, load_default, word_vector
from esd_lib.sim.classes import CLASS_NAMES


@pytest.fixture(scope="module")
def v():
    return load_default()


def test_load_default_is_cached_and_sized(v):
    assert load_default() is v
    assert v.vector_size == 50
    assert 30_000 <= len(v) <= 32_000


def test_readme_sha256_matches_files():
    readme = (vectors.DEFAULT_DIR.parent / "README.md").read_text()
    for p in vectors.default_paths():
        assert hashlib.sha256(p.read_bytes()).hexdigest() in readme, p.name


@pytest.mark.parametrize("a,b,expected", [
    ("sofa", "couch", 0.70), ("tv", "television", 0.96),
    ("refrigerator", "fridge", 0.88), ("desk", "banana", 0.10), ("desk", "table", 0.56),
])
def test_known_glove_cosines(v, a, b, expected):
    assert cosine(v, a, b) == pytest.approx(expected, abs=0.02)


def test_kit_vocabulary_is_covered(v):
    for name in CLASS_NAMES:
        for w in label_words(name):
            assert word_vector(v, w) is not None, (name, w)
    for noun in ALL_NOUNS:
        for w in noun.split():
            assert w in v.key_to_index, w


@pytest.mark.parametrize("label,words", [
    ("CoffeeTable", ["coffee", "table"]), ("TVStand", ["tv", "stand"]), ("Sofa", ["sofa"]),
    ("StoveBurner", ["stove", "burner"]), ("Curtains", ["curtain"]), ("HousePlant", ["house", "plant"]),
])
def test_label_words(label, words):
    assert label_words(label) == words


def test_label_words_raw_keeps_plural():
    assert label_words("Curtains", singular=False) == ["curtains"]


def test_oov_never_raises(v):
    assert word_vector(v, "qwzxvbnm") is None
    assert cosine(v, "qwzxvbnm", "sofa") == 0.0
    assert cosine(v, "qwzxvbnm", "qwzxvbnm") == 1.0
    m = cosine_matrix(v, ["qwzxvbnm", "sofa"], ["sofa", "qwzxvbnm", "couch"])
    assert m.shape == (2, 3)
    np.testing.assert_allclose(m[0], [0.0, 1.0, 0.0])
    assert m[1, 0] == 1.0 and m[1, 2] == pytest.approx(0.70, abs=0.02)


def test_word_vector_is_unit_and_case_insensitive_fallback(v):
    vec = word_vector(v, "Sofa")
    assert vec is not None and np.linalg.norm(vec) == pytest.approx(1.0, abs=1e-5)


def _small_kv():
    rng = np.random.default_rng(0)
    return vectors.from_arrays(["sofa", "couch", "tv"], rng.normal(size=(3, 8)))


@pytest.mark.parametrize("suffix,binary", [(".bin", True), (".txt", False), (".vec", False)])
def test_load_word2vec_files(tmp_path, suffix, binary):
    kv = _small_kv()
    path = tmp_path / f"vecs{suffix}"
    kv.save_word2vec_format(str(path), binary=binary)
    got = load(path)
    assert list(got.index_to_key) == ["sofa", "couch", "tv"]
    np.testing.assert_allclose(got["couch"], kv["couch"], rtol=1e-5)


def test_load_glove_text_without_header(tmp_path):
    path = tmp_path / "glove.txt"
    path.write_text("sofa 0.1 0.2 0.3\ncouch 0.1 0.25 0.3\n")
    got = load(path)
    assert got.vector_size == 3 and cosine(got, "sofa", "couch") > 0.99


def test_load_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "missing.bin")
    odd = tmp_path / "vecs.dat"
    odd.write_text("x")
    with pytest.raises(ValueError, match="guess"):
        load(odd)
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\x00\x01garbage")
    with pytest.raises(ValueError, match="could not read"):
        load(bad)
    empty = tmp_path / "empty.txt"
    empty.write_text("")
    with pytest.raises(ValueError, match="could not read"):
        load(empty)


def test_from_arrays_checks_shape():
    with pytest.raises(ValueError):
        vectors.from_arrays(["a"], np.zeros((2, 3)))
    assert isinstance(vectors.from_arrays(["a"], np.ones((1, 3))), KeyedVectors)


def test_fingerprint_is_stable_and_follows_the_files(tmp_path, monkeypatch):
    fp = vectors.default_fingerprint()
    assert fp.startswith("glove6b50d_subset:") and len(fp.split(":")[1]) == 12
    vectors.default_fingerprint.cache_clear()
    assert vectors.default_fingerprint() == fp  # recomputed from the files: the same
    npy, txt = vectors.default_paths()
    copy = tmp_path / "vectors"
    copy.mkdir()
    (copy / npy.name).write_bytes(npy.read_bytes())
    (copy / txt.name).write_bytes(txt.read_bytes().replace(b"sofa", b"sofx", 1))  # one word changed
    monkeypatch.setattr(vectors, "DEFAULT_DIR", copy)
    vectors.default_fingerprint.cache_clear()
    try:
        assert vectors.default_fingerprint() != fp
    finally:
        vectors.default_fingerprint.cache_clear()


@pytest.mark.parametrize("row", [[np.nan, 1.0, 0.0], [0.0, 0.0, 0.0], [np.inf, 0.0, 1.0]])
def test_vectors_with_nan_or_zero_rows_are_refused_on_load(tmp_path, row):
    matrix = np.array([[1.0, 0.0, 0.0], row], dtype=np.float32)
    with pytest.raises(ValueError, match=r"1 word vectors are NaN, infinite or all zero \(first: \['bad'\]\)"):
        vectors.from_arrays(["good", "bad"], matrix)
    text = tmp_path / "vecs.txt"
    text.write_text("good 1 0 0\nbad " + " ".join(str(x) for x in row) + "\n")
    with pytest.raises(ValueError, match="NaN, infinite or all zero"):
        load(text)
