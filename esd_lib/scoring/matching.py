r"""The paper's viewpoint score: matching detected objects with description nouns.

Section "Matching between scene image and description" of the paper:

.. math::

    R(o_i, w_j) = k(o_i, w_j)\,\cos\langle o_i, w_j\rangle, \qquad
    score(I) = sim(I, U(I)) + \lambda\,\frac{|O(I)|}{N}

where O(I) = {o_1..o_n} are the words of the detected objects' labels, W(U(I)) = {w_1..w_m}
the noun words of the description, and sim is the maximum one-to-one matching (Hungarian
algorithm) between the two sets under weights R, "normalized to [0, 1]". k = 1 for captions and
paragraphs; k = IoU(BB(o), BB(w)) * C(w) for dense captions (:func:`dense_weights`).

Choices the paper leaves open, made here (see :class:`esd_lib.config.ScoreConfig`):

* **Negative cosines are clipped to 0**: a negative cosine is no evidence of a match, and the
  Hungarian algorithm on a rectangular matrix always pairs min(n, m) items, so without the clip
  a forced pair of unrelated words would subtract from the score.
* **Normalisation** of the matched total T = sum of R over matched pairs, with R in [0, 1]:
  ``"max"`` (default) T / max(n, m): unmatched objects AND unmatched nouns both lower sim; it
  is symmetric in the two sets and exactly 1 when they are identical. ``"min"`` T / min(n, m)
  ignores the surplus of the larger set (a one-noun caption naming one of ten objects scores
  1). ``"mean"`` T / ((n + m) / 2) lies between the two (Dice-like).
* **Sets**: without weights the word lists are deduplicated (first occurrence kept), as O(I)
  and W(U(I)) are sets; with dense weights each row/column is one word of one box, so repeats
  are kept and the weights must be aligned with the lists as given.
* **OOV words** (see :mod:`esd_lib.vectors`): cosine 0 with everything except the identical
  string (cosine 1), so sim is always defined and identical sets give exactly 1.
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field

import numpy as np
from gensim.models import KeyedVectors
from scipy.optimize import linear_sum_assignment

from esd_lib.captions.words import label_words
from esd_lib.config import NORMALISATIONS, ScoreConfig
from esd_lib.scoring.vectors import cosine_matrix
from esd_lib.sim.classes import CLASS_NAMES, STRUCTURAL


@functools.lru_cache(maxsize=None)
def object_vocabulary() -> tuple[str, ...]:
    """Unique words of the kit's detectable (non-structural) class labels, in class order."""
    words = (w for i, name in enumerate(CLASS_NAMES) if i not in STRUCTURAL
             for w in label_words(name))
    return tuple(dict.fromkeys(words))


def num_object_words() -> int:
    """The number of distinct object words the kit's detector can report (the default N)."""
    return len(object_vocabulary())


def resolved_n(config: ScoreConfig) -> int:
    """N of the paper under ``config``: ``config.num_words``, or :func:`num_object_words`."""
    return num_object_words() if config.num_words is None else config.num_words


# ----------------------------------------------------------------------------- matching
@dataclass
class Matching:
    """A maximum one-to-one matching between object words and noun words.

    ``R`` has shape (n, m) (rows = ``object_words``, columns = ``noun_words``, after
    deduplication); ``pairs`` are the (i, j) index pairs with R > 0 (zero-weight pairs the
    assignment was forced to make carry no evidence and are left out); ``total`` is the sum of
    R over ``pairs`` and ``similarity`` the normalised total in [0, 1].
    """

    object_words: list[str]
    noun_words: list[str]
    R: np.ndarray
    pairs: list[tuple[int, int]] = field(default_factory=list)
    total: float = 0.0
    similarity: float = 0.0
    normalise: str = "max"

    def word_pairs(self) -> list[tuple[str, str, float]]:
        """Matched (object word, noun word, R) triples, for drawing the bipartite graph."""
        return [(self.object_words[i], self.noun_words[j], float(self.R[i, j]))
                for i, j in self.pairs]


def _denominator(n: int, m: int, normalise: str) -> float:
    """Normaliser of the matched total for set sizes n, m (both > 0)."""
    if normalise == "max":
        return float(max(n, m))
    if normalise == "min":
        return float(min(n, m))
    if normalise == "mean":
        return (n + m) / 2.0
    raise ValueError(f"normalise must be one of {NORMALISATIONS}, got {normalise!r}")


def match(object_words, noun_words, vectors: KeyedVectors, weights=None,
          normalise: str = "max", clip_negative: bool = True) -> Matching:
    """Maximum matching of ``object_words`` (n) and ``noun_words`` (m) with R = k * cos.

    ``weights`` is an optional (n, m) array of k(o, w) in [0, 1] aligned with the lists as
    given (see :func:`dense_weights`); ``None`` means k = 1 and deduplicated word sets.
    Empty sets give similarity 0.
    """
    objs, nouns = list(object_words), list(noun_words)
    if weights is None:
        objs, nouns = list(dict.fromkeys(objs)), list(dict.fromkeys(nouns))
    n, m = len(objs), len(nouns)
    cos = cosine_matrix(vectors, objs, nouns)
    if clip_negative:
        cos = np.maximum(cos, 0.0)
    if weights is not None:
        k = np.asarray(weights, dtype=np.float64)
        if k.shape != (n, m):
            raise ValueError(f"weights shape {k.shape} != (len(object_words), "
                             f"len(noun_words)) = {(n, m)}")
        R = k * cos
    else:
        R = cos
    if n == 0 or m == 0:
        return Matching(objs, nouns, R, normalise=normalise)
    rows, cols = linear_sum_assignment(R, maximize=True)
    pairs = [(int(i), int(j)) for i, j in zip(rows, cols) if R[i, j] > 0]
    total = float(sum(R[i, j] for i, j in pairs))
    sim = float(np.clip(total / _denominator(n, m, normalise), 0.0, 1.0))
    return Matching(objs, nouns, R, pairs, total, sim, normalise)


def match_similarity(object_words, noun_words, vectors: KeyedVectors, weights=None,
                     normalise: str = "max", clip_negative: bool = True) -> float:
    """sim(I, U(I)) in [0, 1]: the normalised maximum matching of :func:`match`."""
    return match(object_words, noun_words, vectors, weights, normalise,
                 clip_negative).similarity


# ----------------------------------------------------------------------------- dense captions
def box_iou(a, b) -> np.ndarray:
    """IoU of boxes ``a`` (n, 4) and ``b`` (m, 4), given as (x0, y0, x1, y1); shape (n, m)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0.0, None), axis=-1)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0.0, None), axis=-1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0.0, None), axis=-1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def dense_weights(object_boxes, region_boxes, region_confidences) -> np.ndarray:
    """k(o, w) = IoU(BB(o), BB(w)) * C(w) for dense captioning; shape (n, m).

    Rows are object words, columns noun words: give each word the box of the detection or
    region it came from (a "CoffeeTable" detection yields two rows with the same box).
    ``region_confidences`` (m,) must be probabilities in [0, 1] (apply a sigmoid to raw
    logits first) so that R and sim stay in [0, 1].
    """
    conf = np.asarray(region_confidences, dtype=np.float64).reshape(-1)
    if conf.size and (conf.min() < 0 or conf.max() > 1):
        raise ValueError("region_confidences must lie in [0, 1]")
    iou = box_iou(object_boxes, region_boxes)
    if iou.shape[1] != conf.size:
        raise ValueError(f"{iou.shape[1]} region boxes but {conf.size} confidences")
    return iou * conf[None, :]


# ----------------------------------------------------------------------------- score
@dataclass(frozen=True)
class ScoreTerms:
    """The two terms of the viewpoint score and their sum (all floats)."""

    sim: float
    """sim(I, U(I)) in [0, 1]."""
    richness: float
    """lam * |O(I)| / N, |O(I)| the number of distinct object words."""
    score: float
    """sim + richness."""

    def as_dict(self) -> dict[str, float]:
        """The terms as a plain dict (for logging)."""
        return asdict(self)


def viewpoint_score(object_words, noun_words, vectors: KeyedVectors, config: ScoreConfig = ScoreConfig(),
                    weights=None) -> ScoreTerms:
    """score(I) = sim(I, U(I)) + lam * |O(I)| / N (the paper's Eq. "score") under ``config``.

    |O(I)| counts distinct object words; N is :func:`resolved_n`.
    """
    sim = match_similarity(object_words, noun_words, vectors, weights, config.normalise, config.clip_negative)
    richness = float(config.lam) * len(set(object_words)) / resolved_n(config)
    return ScoreTerms(sim=sim, richness=richness, score=sim + richness)
