"""Word vectors that bridge the detector's labels and the description's nouns.

The paper uses word2vec (GoogleNews, 3M x 300). The kit ships a subset of the real GloVe 6B
50-d vectors (Pennington, Socher and Manning, Stanford NLP; PDDL licence) in
``data/vectors/`` so nothing is downloaded at run time: the most frequent words plus every
word of the kit's vocabularies (see ``tools/make_vectors.py`` and ``data/README.md``).
:func:`load` reads a user's own word2vec binary or GloVe/word2vec text file instead.

Out-of-vocabulary (OOV) words are handled explicitly and never raise ``KeyError``:
:func:`word_vector` returns ``None`` and :func:`cosine` returns 0.0 ("no evidence"), except
that two identical strings have cosine 1.0 whether or not they are in the vocabulary.
"""
from __future__ import annotations

import functools
import gzip
import json
from pathlib import Path

import numpy as np
from gensim.models import KeyedVectors

from esd_lib.core.cache import REPO, atomic_write_text, file_sha256, key_hash

#: Folder of the shipped subset (repository root / data / vectors).
DEFAULT_DIR = REPO / "data" / "vectors"
#: Stem of the shipped files: ``<stem>.npy`` (float16 matrix, (V, 50)) and ``<stem>.words.txt``.
DEFAULT_STEM = "glove6b50d_subset"

#: Beside the shipped files: their sha256, written by ``tools/make_vectors.py``, checked on every load.
CHECKSUMS = f"{DEFAULT_STEM}.sha256.json"
REMAKE = "regenerate them with `python tools/make_vectors.py` (see data/README.md)"

_BINARY_EXT = (".bin", ".bin.gz")
_TEXT_EXT = (".txt", ".txt.gz", ".vec", ".vec.gz", ".w2v", ".w2v.gz")


def default_paths(directory: Path | str | None = None) -> tuple[Path, Path]:
    """(matrix .npy path, words .txt path) of the shipped subset (in :data:`DEFAULT_DIR` by default)."""
    d = Path(DEFAULT_DIR if directory is None else directory)
    return d / f"{DEFAULT_STEM}.npy", d / f"{DEFAULT_STEM}.words.txt"


def check_matrix(matrix: np.ndarray, words, source: str = "the vectors") -> None:
    """ValueError naming the first words whose vectors hold NaN/inf or are all zero (such a
    vector has no direction, so every cosine with it would be undefined)."""
    bad = ~np.isfinite(matrix).all(axis=1) | ~np.any(matrix != 0, axis=1)
    if bad.any():
        names = [words[i] for i in np.flatnonzero(bad)[:5]]
        raise ValueError(f"{source}: {int(bad.sum())} word vectors are NaN, infinite or all zero "
                         f"(first: {names}); remove those words or fix the file")


def from_arrays(words: list[str], matrix: np.ndarray) -> KeyedVectors:
    """KeyedVectors from V ``words`` and a (V, d) matrix (stored as float32); ValueError for
    NaN, infinite or all-zero rows, and for a word given twice (gensim would keep one of its rows
    and shift every later word onto the wrong vector)."""
    matrix = np.asarray(matrix, dtype=np.float32)
    if matrix.ndim != 2 or matrix.shape[0] != len(words):
        raise ValueError(f"matrix shape {matrix.shape} does not fit {len(words)} words")
    seen: dict[str, int] = {}
    for i, w in enumerate(words):
        if seen.setdefault(w, i) != i:
            raise ValueError(f"word {w!r} is given twice (rows {seen[w]} and {i}): one row per word")
    check_matrix(matrix, list(words))
    kv = KeyedVectors(vector_size=matrix.shape[1])
    kv.add_vectors(list(words), matrix)
    return kv


class VectorsError(ValueError):
    """The shipped word vectors are missing, damaged or not the files their checksums name."""


@functools.lru_cache(maxsize=None)
def load_default() -> KeyedVectors:
    """The shipped GloVe 6B 50-d subset as KeyedVectors (cached: loaded once per process).

    Callers share the returned object; do not modify it.
    """
    return load_shipped()


def load_shipped(directory: Path | str | None = None) -> KeyedVectors:
    """The subset in ``directory`` (default :data:`DEFAULT_DIR`), after checking both files against
    their :data:`CHECKSUMS`: a swapped, duplicated or changed word would otherwise silently move
    every score onto other vectors. VectorsError (or FileNotFoundError) names the file."""
    npy, txt = default_paths(directory)
    for p in (npy, txt):
        if not p.is_file():
            raise FileNotFoundError(f"shipped word vectors missing: {p}; {REMAKE}")
    verify_checksums(directory)
    matrix = _read(npy, lambda: np.load(npy, allow_pickle=False))  # no pickle: the file is plain data
    words = _read(txt, lambda: txt.read_text(encoding="utf-8").split("\n"))
    if words and words[-1] == "":
        words.pop()
    try:
        return from_arrays(words, matrix)
    except ValueError as err:
        raise VectorsError(f"{txt} and {npy}: {err}; {REMAKE}") from None


def _read(path: Path, read):
    """``read()`` of a shipped file; VectorsError naming it when it is not what it should be (files that
    pass their checksums fail here only when the checksums were written for damaged files)."""
    try:
        return read()
    except (ValueError, OSError, EOFError, UnicodeDecodeError) as err:
        raise VectorsError(f"{path} cannot be read ({type(err).__name__}: {err}); {REMAKE}") from None


def write_checksums(directory: Path | str | None = None) -> Path:
    """Write :data:`CHECKSUMS` (each shipped file's sha256) beside the files (``tools/make_vectors.py``)."""
    sums = {p.name: file_sha256(p) for p in default_paths(directory)}
    path = Path(DEFAULT_DIR if directory is None else directory) / CHECKSUMS
    return atomic_write_text(path, json.dumps(sums, indent=1) + "\n")


def verify_checksums(directory: Path | str | None = None) -> None:
    """VectorsError naming the first shipped file whose sha256 is not the one :data:`CHECKSUMS` records."""
    sums_path = Path(DEFAULT_DIR if directory is None else directory) / CHECKSUMS
    try:
        sums = json.loads(sums_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"the word vectors' checksums are missing: {sums_path}; {REMAKE}") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise VectorsError(f"{sums_path} is not a JSON file of checksums ({err}); {REMAKE}") from None
    for p in default_paths(directory):
        expected, actual = sums.get(p.name) if isinstance(sums, dict) else None, file_sha256(p)
        if actual != expected:
            raise VectorsError(f"{p} is damaged or changed: its sha256 {actual[:16]}... is not the "
                               f"{str(expected)[:16]}... that {sums_path.name} records; {REMAKE}")


@functools.lru_cache(maxsize=None)
def default_fingerprint() -> str:
    """``"glove6b50d_subset:<first 12 hex of sha256>"`` of the shipped files, for cache keys."""
    return f"{DEFAULT_STEM}:{key_hash(' '.join(file_sha256(p) for p in default_paths()))}"


def load(path: str | Path, binary: bool | None = None) -> KeyedVectors:
    """Load the user's own vectors with gensim: word2vec binary or a text file.

    ``binary=None`` guesses from the extension: ``.bin``/``.bin.gz`` -> word2vec binary
    (e.g. GoogleNews-vectors-negative300.bin.gz, as the paper used); ``.txt``/``.vec``
    (optionally ``.gz``) -> text. A text file whose first line is not the word2vec header
    "<count> <dim>" is read as GloVe text (``no_header=True``).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"word-vector file not found: {p}")
    name = p.name.lower()
    if binary is None:
        if name.endswith(_BINARY_EXT):
            binary = True
        elif name.endswith(_TEXT_EXT):
            binary = False
        else:
            raise ValueError(f"cannot guess the format of {p.name}: use .bin/.bin.gz for a "
                             "word2vec binary, .txt/.vec for text, or pass binary=True/False")
    try:
        if binary:
            kv = KeyedVectors.load_word2vec_format(str(p), binary=True)
        else:
            kv = KeyedVectors.load_word2vec_format(str(p), binary=False, no_header=not _has_w2v_header(p))
    except (ValueError, TypeError, IndexError, KeyError, EOFError, OSError) as err:
        kind = "word2vec binary" if binary else "word2vec/GloVe text"
        raise ValueError(f"could not read {p} as {kind}: {err}") from err
    check_matrix(kv.vectors, kv.index_to_key, str(p))
    return kv


def _has_w2v_header(path: Path) -> bool:
    """Whether a text vector file starts with word2vec's "<count> <dim>" header line."""
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    with opener(path, "rt", encoding="utf-8", errors="replace") as f:
        first = f.readline().split()
    return len(first) == 2 and all(t.isdigit() for t in first)


# ----------------------------------------------------------------------------- lookups
def word_vector(vectors: KeyedVectors, word: str) -> np.ndarray | None:
    """Unit-length vector of ``word`` (shape (d,), float32), or ``None`` if OOV.

    Tries the word as given, then lower-cased (GloVe is lower-cased; GoogleNews is not).
    """
    for w in (word, word.lower()):
        if w in vectors.key_to_index:
            return vectors.get_vector(w, norm=True)
    return None


def term_vector(vectors: KeyedVectors, term: str) -> np.ndarray | None:
    """Unit vector of a term of one or more words ("coffee table"): the normalised mean of its
    words' unit vectors (out-of-vocabulary words left out); ``None`` when no word is known."""
    words = term.split()
    if len(words) == 1:
        return word_vector(vectors, term)
    known = [v for w in words if (v := word_vector(vectors, w)) is not None]
    if not known:
        return None
    mean = np.mean(known, axis=0)
    return (mean / np.linalg.norm(mean)).astype(np.float32)


def cosine(vectors: KeyedVectors, a: str, b: str) -> float:
    """Cosine similarity of terms ``a`` and ``b`` in [-1, 1] (see :func:`term_vector`).

    Identical strings give 1.0 (even when OOV); otherwise an OOV term gives 0.0: no evidence
    either way, which keeps the score defined for any label or noun.
    """
    if a == b:
        return 1.0
    va, vb = term_vector(vectors, a), term_vector(vectors, b)
    if va is None or vb is None:
        return 0.0
    return float(np.clip(np.dot(va, vb), -1.0, 1.0))


def cosine_matrix(vectors: KeyedVectors, rows: list[str], cols: list[str]) -> np.ndarray:
    """(n, m) float64 matrix of :func:`cosine` between ``rows`` and ``cols`` (same OOV rules)."""
    out = np.zeros((len(rows), len(cols)), dtype=np.float64)
    if not rows or not cols:
        return out
    dim = vectors.vector_size
    zero = np.zeros(dim, dtype=np.float32)  # an OOV word's row: cosine 0 with everything
    a = np.stack([v if (v := term_vector(vectors, w)) is not None else zero for w in rows])
    b = np.stack([v if (v := term_vector(vectors, w)) is not None else zero for w in cols])
    out[:] = np.clip(a.astype(np.float64) @ b.astype(np.float64).T, -1.0, 1.0)
    same = np.array(rows, dtype=object)[:, None] == np.array(cols, dtype=object)[None, :]
    out[same] = 1.0  # string identity: exactly 1, in or out of the vocabulary
    return out
