r"""The paper's viewpoint score: matching detected objects with the description's nouns.

Section "Matching between scene image and description" of the paper:

.. math::

    R(o_i, w_j) = k(o_i, w_j)\,\cos\langle o_i, w_j\rangle, \qquad
    score(I) = sim(I, U(I)) + \lambda\,\frac{|O(I)|}{N}

where O(I) = {o_1..o_n} are the detected objects, W(U(I)) = {w_1..w_m} the nouns of the
description, and sim is the maximum one-to-one matching (Hungarian algorithm) between the two
sets under weights R, "normalized to [0, 1]". k = 1 for captions and paragraphs;
k = IoU(BB(o), BB(w)) * C(w) for dense captions (:func:`dense_weights`).

What the paper leaves open is a setting of :class:`esd_lib.config.ScoreConfig` (notebook 02
measures every reading on the val/test rooms and shows why the defaults were chosen):

* **Terms** (``units``): ``"classes"`` (default): a detected class is one term ("coffee table")
  and a caption noun is one term ("dining table", "tv"); a two-word term's vector is the mean
  of its words' unit vectors, so "floor lamp" is one object, never the word "floor".
  ``"words"``: every word of a label is a term of its own (CoffeeTable -> coffee, table), N and
  |O(I)| count words.
* **Structural classes** (``structural``): ``"none"`` (default): walls, floor, ceiling, doors
  and windows are neither detected objects nor object nouns; ``"openings"``: doors and windows
  are objects on both sides; ``"all"``: walls, floor and ceiling too.
* **Normalisation** of the matched total T (R in [0, 1]): ``"nouns"`` (default) T / m, the
  share of the caption's nouns that name a detected object (a caption whose nouns are really
  there scores 1); ``"objects"`` T / n; ``"max"`` T / max(n, m); ``"min"`` T / min(n, m);
  ``"mean"`` T / ((n + m) / 2).
* **Negative cosines are clipped to 0**: a negative cosine is no evidence of a match, and the
  Hungarian algorithm on a rectangular matrix always pairs min(n, m) items.
* **Sets**: without dense weights the term lists are deduplicated (O(I) and W(U(I)) are sets);
  with dense weights each row/column is one term of one box, aligned with the weights.
* **Out-of-vocabulary words** (:mod:`esd_lib.scoring.vectors`): cosine 0 with everything except
  the identical string (cosine 1), so sim is always defined and identical sets give exactly 1.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from gensim.models import KeyedVectors
from scipy.optimize import linear_sum_assignment

from esd_lib.config import NORMALISATIONS, ScoreConfig
from esd_lib.lexicon import STRUCTURAL_NOUNS, caption_nouns, label_term, label_words, object_classes, require_text
from esd_lib.scoring.vectors import cosine_matrix
from esd_lib.sim.classes import CLASS_ID, CLASS_NAMES


# ----------------------------------------------------------------------------- terms
def check_terms(name: str, terms) -> list[str]:
    """``terms`` as a list of non-empty strings; TypeError naming the argument for a string (not a list)
    or a non-string entry (None, NaN from a table's empty cell)."""
    if isinstance(terms, str):
        raise TypeError(f"{name} must be a list of terms, got the string {terms!r}")
    try:
        terms = list(terms)
    except TypeError:
        raise TypeError(f"{name} must be a list of terms, got {terms!r} of type {type(terms).__name__}") from None
    for i, t in enumerate(terms):
        if not isinstance(t, str):
            raise TypeError(f"{name}[{i}] must be a string term, got {t!r} of type {type(t).__name__}")
    return terms


def object_terms(labels, config: ScoreConfig) -> list[str]:
    """O(I): the terms of the detected labels that count as objects, deduplicated in order; ValueError for
    a label that is not a class name."""
    labels = check_terms("labels", labels)
    unknown = [lb for lb in labels if lb not in CLASS_ID]
    if unknown:
        raise ValueError(f"labels {unknown[:5]} are not class names of esd_lib.sim.CLASS_NAMES (e.g. 'CoffeeTable')")
    counted = object_classes(config)
    kept = [lb for lb in labels if CLASS_ID[lb] in counted]
    if config.units == "words":
        return list(dict.fromkeys(w for lb in kept for w in label_words(lb)))
    return list(dict.fromkeys(label_term(lb) for lb in kept))


def noun_terms(text: str, config: ScoreConfig) -> list[str]:
    """W(U(I)): the object nouns of a description, deduplicated in order.

    Nouns of structural things (wall, floor, door, ...) count only when their class does.
    """
    counted = object_classes(config)
    nouns = [n for n in caption_nouns(require_text("text", text))
             if n not in STRUCTURAL_NOUNS or CLASS_ID[STRUCTURAL_NOUNS[n]] in counted]
    if config.units == "words":
        return list(dict.fromkeys(w for n in nouns for w in n.split()))
    return nouns


def resolved_n(config: ScoreConfig) -> int:
    """N of the paper: ``config.num_objects``, else the number of terms the detector can report."""
    if config.num_objects is not None:
        return config.num_objects
    labels = [CLASS_NAMES[c] for c in sorted(object_classes(config))]
    return len(object_terms(labels, config))


# ----------------------------------------------------------------------------- matching
@dataclass
class Matching:
    """A maximum one-to-one matching between object terms (rows) and noun terms (columns).

    ``R`` has shape (n, m); ``pairs`` are the (i, j) index pairs with R > 0 (zero-weight pairs
    the assignment was forced to make carry no evidence and are left out); ``total`` is the sum
    of R over ``pairs`` and ``similarity`` the normalised total in [0, 1].
    """

    object_terms: list[str]
    noun_terms: list[str]
    R: np.ndarray
    pairs: list[tuple[int, int]] = field(default_factory=list)
    total: float = 0.0
    similarity: float = 0.0
    normalise: str = "nouns"

    def word_pairs(self) -> list[tuple[str, str, float]]:
        """Matched (object term, noun term, R) triples, for drawing the bipartite graph."""
        return [(self.object_terms[i], self.noun_terms[j], float(self.R[i, j])) for i, j in self.pairs]


def denominator(n: int, m: int, normalise: str) -> float:
    """Normaliser of the matched total for set sizes n, m (both > 0)."""
    table = {"max": max(n, m), "min": min(n, m), "mean": (n + m) / 2.0, "objects": n, "nouns": m}
    if normalise not in table:
        raise ValueError(f"normalise must be one of {NORMALISATIONS}, got {normalise!r}")
    return float(table[normalise])


def match(object_words, noun_words, vectors: KeyedVectors, weights=None, normalise: str = "nouns",
          clip_negative: bool = True) -> Matching:
    """Maximum matching of ``object_words`` (n terms) and ``noun_words`` (m terms) with R = k * cos.

    ``weights`` is an optional (n, m) array of k(o, w) in [0, 1] aligned with the lists as
    given (see :func:`dense_weights`); ``None`` means k = 1 and deduplicated term sets.
    Empty sets give similarity 0. A word list must be a list of strings, not a string.
    """
    objs, nouns = check_terms("object_words", object_words), check_terms("noun_words", noun_words)
    if weights is None:
        objs, nouns = list(dict.fromkeys(objs)), list(dict.fromkeys(nouns))
    n, m = len(objs), len(nouns)
    cos = cosine_matrix(vectors, objs, nouns)
    if clip_negative:
        cos = np.maximum(cos, 0.0)
    R = cos
    if weights is not None:
        k = np.asarray(weights, dtype=np.float64)
        if k.shape != (n, m):
            raise ValueError(f"weights shape {k.shape} != (len(object_words), len(noun_words)) = {(n, m)}")
        R = k * cos
    if n == 0 or m == 0:
        return Matching(objs, nouns, R, normalise=normalise)
    rows, cols = linear_sum_assignment(R, maximize=True)
    pairs = [(int(i), int(j)) for i, j in zip(rows, cols) if R[i, j] > 0]
    total = float(sum(R[i, j] for i, j in pairs))
    sim = float(np.clip(total / denominator(n, m, normalise), 0.0, 1.0))
    return Matching(objs, nouns, R, pairs, total, sim, normalise)


def match_similarity(object_words, noun_words, vectors: KeyedVectors, weights=None, normalise: str = "nouns",
                     clip_negative: bool = True) -> float:
    """sim(I, U(I)) in [0, 1]: the normalised maximum matching of :func:`match`."""
    return match(object_words, noun_words, vectors, weights, normalise, clip_negative).similarity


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

    Rows are object terms, columns noun terms: give each term the box of the detection or
    region it came from. ``region_confidences`` (m,) must be probabilities in [0, 1].
    """
    conf = np.asarray(region_confidences, dtype=np.float64).reshape(-1)
    if conf.size and (not np.all(np.isfinite(conf)) or conf.min() < 0 or conf.max() > 1):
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
    """lam * |O(I)| / N."""
    score: float
    """sim + richness."""

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def viewpoint_score(object_words, noun_words, vectors: KeyedVectors, config: ScoreConfig = ScoreConfig(),
                    weights=None) -> ScoreTerms:
    """score(I) = sim(I, U(I)) + lam * |O(I)| / N (the paper's Eq. "score") of given term lists.

    |O(I)| counts distinct object terms; N is :func:`resolved_n`.
    """
    object_words = check_terms("object_words", object_words)
    sim = match_similarity(object_words, noun_words, vectors, weights, config.normalise, config.clip_negative)
    richness = float(config.lam) * len(set(object_words)) / resolved_n(config)
    return ScoreTerms(sim=sim, richness=richness, score=sim + richness)
