"""Scored viewpoints: for every viewpoint its caption U(I), detections O(I) and score(I).

renders -> descriptions and detections -> scores. ``build_scores`` describes every cached view
of a room with a :class:`~esd_lib.describers.interface.Describer`, detects its objects, and scores it:

    score(I) = sim(I, U(I)) + lambda * |O(I)| / N

One file per room under ``cache/scores/``, keyed by the render key, the describer's key (its
weights), the detector config, the word vectors and the score config, so changing any of them
recomputes the scores instead of reusing old ones. Also holds s_max and the best viewpoint, and
:func:`reference_scores`, the privileged score of every view with its reference caption as U(I).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from esd_lib.annotations.references import references_for_views
from esd_lib.config import DetectorConfig, RenderSpec, ScoreConfig
from esd_lib.core.cache import CacheError, cache_root, check_npz, content_key, get_or_build, key_hash, load_npz
from esd_lib.describers.interface import Description, Region, regions_array, regions_from_arrays
from esd_lib.lexicon import object_classes
from esd_lib.paper import GAMMA
from esd_lib.perception.detector import Detection, PackedDetections, detect_views, pack_detections
from esd_lib.renders.views import RoomViews, ViewsFile, views_file
from esd_lib.scoring import vectors as vec
from esd_lib.scoring.matching import dense_weights, noun_terms, object_terms, resolved_n, viewpoint_score
from esd_lib.sim import get_backend

SCORES_FORMAT = 2  # 2: object and noun terms (not words), every class detected
SCORE_ARRAYS = ("captions", "object_terms", "noun_terms", "sim", "richness", "score")
#: also stored for a dense describer: its regions, so rescoring keeps k = IoU * C
REGION_ARRAYS = ("region_view", "region_boxes", "region_conf", "region_text")


class MissingBoxesError(ValueError):
    """A dense describer's output has text but no region boxes, and k = IoU * C needs them."""


class ScoreBand:
    """s_max, the best viewpoint and the paper's target band of anything with a ``score`` (V,) array
    (a mixin of RoomScores and RoomWorld)."""

    @property
    def s_max(self) -> float:
        return float(self.score.max())

    @property
    def best(self) -> int:
        """Index of the best viewpoint (the first one on ties)."""
        return int(np.argmax(self.score))

    def targets(self, gamma: float = GAMMA) -> np.ndarray:
        """Viewpoint indices with score in [gamma * s_max, s_max] (the paper's target candidates)."""
        return np.nonzero(self.score >= gamma * self.s_max)[0]


@dataclass
class RoomScores(ScoreBand):
    """Descriptions, detections and scores of every viewpoint of one room (index v = p * 8 + h).

    Attributes:
        room_id: the room.
        captions: (V,) str, U(I).
        object_terms: (V,) str, the counted terms of O(I) joined by :data:`TERM_SEP`.
        noun_terms: (V,) str, W(U(I)) joined by :data:`TERM_SEP`.
        sim, richness, score: float32 (V,); score = sim + richness.
        detections: per view, the detector's list of :class:`Detection` (``detections[v]``;
            stored packed, see :class:`~esd_lib.perception.detector.PackedDetections`).
    """

    room_id: str
    captions: np.ndarray
    object_terms: np.ndarray
    noun_terms: np.ndarray
    sim: np.ndarray
    richness: np.ndarray
    score: np.ndarray
    detections: PackedDetections | list[list[Detection]]
    regions: list[list[Region]] | None = None
    """per view the dense describer's regions (None for captions and paragraphs)"""

    def description(self, v: int) -> Description:
        """The description of viewpoint ``v`` as the describer gave it (regions included)."""
        return Description(str(self.captions[v]), list(self.regions[v]) if self.regions is not None else [])

    def terms_of(self, v: int) -> tuple[list[str], list[str]]:
        """(object terms, noun terms) of viewpoint ``v``."""
        return split_terms(self.object_terms[v]), split_terms(self.noun_terms[v])


TERM_SEP = " | "  # terms may hold spaces ("coffee table")


def split_terms(joined) -> list[str]:
    """The terms of a :data:`TERM_SEP`-joined string ("" gives [])."""
    return [x for x in str(joined).split(TERM_SEP) if x]


def score_description(dets: list[Detection], desc, config: ScoreConfig, vectors, dense: bool | None = None):
    """(ScoreTerms, object terms, noun terms) of one view's detections and description.

    For a plain caption or paragraph k = 1 (the paper). For dense captions each object term
    carries the box of its detection, each noun the box and confidence of its region, and
    k = IoU(box(o), box(w)) * C(w). ``dense``: whether the description comes from a dense
    describer (None: whether it has regions); a dense description whose text names objects
    but has no regions raises :class:`MissingBoxesError` (k cannot be computed without boxes).
    """
    counted = object_classes(config)
    kept = [d for d in dets if d.class_id in counted]
    regions = list(getattr(desc, "regions", None) or [])
    dense = bool(regions) if dense is None else dense
    if dense and not regions and noun_terms(desc.caption, config):
        raise MissingBoxesError(f"a dense description without region boxes ({desc.caption!r}): k = IoU(BB(o), BB(w))"
                                " * C(w) needs a box and a confidence for every phrase")
    if not dense:
        objs, nouns = object_terms([d.label for d in kept], config), noun_terms(desc.caption, config)
        return viewpoint_score(objs, nouns, vectors, config), objs, nouns
    rows, row_boxes, cols, col_boxes, col_conf = [], [], [], [], []
    for d in kept:
        for term in object_terms([d.label], config):
            rows.append(term)
            row_boxes.append(d.box)
    for box, text, conf in regions:
        if len(box) != 4 or not np.all(np.isfinite(np.asarray(box, dtype=float))):
            raise MissingBoxesError(f"region {text!r} has no valid box (x0, y0, x1, y1): {box!r}")
        for term in noun_terms(text, config):
            cols.append(term)
            col_boxes.append(box)
            col_conf.append(conf)
    weights = dense_weights(row_boxes, col_boxes, col_conf) if rows and cols else None
    terms = viewpoint_score(rows, cols, vectors, config, weights=weights)
    return terms, list(dict.fromkeys(rows)), list(dict.fromkeys(cols))


def score_views(views: RoomViews, describer, detector: DetectorConfig = DetectorConfig(),
                config: ScoreConfig = ScoreConfig(), vectors=None, batch: int = 1024) -> dict[str, np.ndarray]:
    """Describe, detect and score every view of a room; arrays as stored in the cache.

    The room (its instance classes, for the detector) comes from the backend that rendered the
    views (``views.backend``).
    """
    vectors = vec.load_default() if vectors is None else vectors
    room = get_backend(views.backend).load_room(views.room_id)
    detections = detect_views(views, room, detector)
    descriptions = []
    for i in range(0, len(views), batch):
        descriptions.extend(describer.describe(views.rgb[i:i + batch]))
    dense = True if describer.dense else None  # None: dense where a description has regions
    rows = [score_description(dets, desc, config, vectors, dense) for dets, desc in zip(detections, descriptions)]
    sim = np.array([r[0].sim for r in rows], dtype=np.float32)
    richness = np.array([r[0].richness for r in rows], dtype=np.float32)
    return {
        "captions": np.array([d.caption for d in descriptions], dtype=str),
        "object_terms": np.array([TERM_SEP.join(r[1]) for r in rows], dtype=str),
        "noun_terms": np.array([TERM_SEP.join(r[2]) for r in rows], dtype=str),
        "sim": sim, "richness": richness, "score": sim + richness,
        **pack_detections(detections),
        **(regions_array(descriptions) if dense or any(d.regions for d in descriptions) else {}),
    }


def rescore(scores: RoomScores, config: ScoreConfig, vectors=None) -> dict[str, np.ndarray]:
    """sim, richness and score (float32 (V,)) of a room's cached descriptions and detections under
    another reading of the score (a dense describer's regions are cached too, so k stays IoU * C)."""
    vectors = vec.load_default() if vectors is None else vectors
    memo: dict = {}
    out = np.zeros((3, len(scores.captions)), dtype=np.float32)
    packed = isinstance(scores.detections, PackedDetections)
    for v, caption in enumerate(scores.captions):
        ids = scores.detections.class_ids(v) if packed else [d.class_id for d in scores.detections[v]]
        dense = scores.regions is not None
        if dense:  # boxes matter: no reuse across views
            terms, _, _ = score_description(scores.detections[v], scores.description(v), config, vectors)
            out[0, v], out[1, v] = terms.sim, terms.richness
            continue
        key = (tuple(sorted(set(int(c) for c in ids))), str(caption))
        if key not in memo:  # captions and detected classes repeat a lot within a room
            terms, _, _ = score_description(scores.detections[v], Description(str(caption)), config, vectors)
            memo[key] = (terms.sim, terms.richness)
        out[0, v], out[1, v] = memo[key]
    out[2] = out[0] + out[1]
    return {"sim": out[0], "richness": out[1], "score": out[2]}


def reference_scores(views: RoomViews, scores: RoomScores, config: ScoreConfig = ScoreConfig(), vectors=None,
                     seed: int = 0) -> RoomScores:
    """The room's scores with each view's reference caption as U(I): **privileged**.

    The reference caption is written from what the view really shows (the renderer's exact
    segmentation and the room's instance classes, :func:`esd_lib.annotations.references.references_for_views`),
    so this is not a describer the agent could run: it is the ground truth's own description, a
    yardstick of the score field a perfect captioner (of the kit's reference style) would give.

    Of the references of a view it takes the first one: references are drawn one after another
    from the view's own generator (``view_rng(room_id, v, seed)``), so the first of one is the first
    of the caption corpus's five (:func:`esd_lib.annotations.corpus.caption_corpus`, same ``seed``),
    deterministic, and one caption per view like any describer's U(I) (averaging the five would
    smooth the field beyond what one caption gives).

    The detections O(I) are ``scores``' own (the same detector output as the world's score) and
    each view is scored by :func:`rescore` (:func:`score_description` with k = 1, references being
    captions), so score = sim + lam * |O(I)| / N as for every describer.

    Args:
        views: the room's renders (class_ids, instance_ids, rgb; :meth:`ViewsFile.load`).
        scores: the room's scores by some describer (their detections are kept).
        config: the score reading (for a caption: the run's ``score``).
        vectors: word vectors (default :func:`esd_lib.scoring.vectors.load_default`).
        seed: the references' seed (0: the caption corpus's).

    Returns:
        RoomScores of the same room and V: captions the (V,) first references, noun_terms theirs,
        object_terms and detections as in ``scores``, regions None, float32 (V,) sim, richness and
        score (score = sim + richness, in the score's units).
    """
    room = get_backend(views.backend).load_room(views.room_id)
    captions = np.array([refs[0] for refs in references_for_views(views, room, n=1, seed=seed)], dtype=str)
    if len(captions) != len(scores.captions):
        raise ValueError(f"{len(captions)} views but {len(scores.captions)} scored viewpoints of {views.room_id}")
    nouns = np.array([TERM_SEP.join(noun_terms(c, config)) for c in captions], dtype=str)
    described = dataclasses.replace(scores, captions=captions, noun_terms=nouns, regions=None)
    return dataclasses.replace(described, **rescore(described, config, vectors))


def scores_key(views: ViewsFile, describer, detector: DetectorConfig, config: ScoreConfig) -> str:
    """The content key of a room's scores: its renders' key and everything that describes and scores them."""
    return content_key(
        kind="scores", format=SCORES_FORMAT, views=views.key, describer=describer.key,
        detector=dataclasses.asdict(detector), score={**dataclasses.asdict(config), "N": resolved_n(config)},
        vectors=vec.default_fingerprint(),
    )


def scores_path(room_id: str, key: str, root: Path | None = None) -> Path:
    root = cache_root() if root is None else Path(root)
    return root / "scores" / f"{room_id}-{key_hash(key)}.npz"


def build_scores(room_ids, describer, spec: RenderSpec = RenderSpec(), detector: DetectorConfig = DetectorConfig(),
                 config: ScoreConfig = ScoreConfig(), root: Path | None = None,
                 progress: bool = True) -> dict[str, Path]:
    """Score every viewpoint of the rooms that are not scored yet (renders them first if needed).

    Runs in this process: describing is a batched torch forward pass that already uses every
    core. A finished room is a complete file, so a killed run resumes with the next room.
    """
    room_ids = list(dict.fromkeys(room_ids))
    paths = {}
    for rid in tqdm(room_ids, desc="describing and scoring", disable=not progress):
        views = views_file(rid, spec, root)
        key = scores_key(views, describer, detector, config)
        paths[rid] = scores_path(rid, key, views.root)
        try:
            check_npz(paths[rid], key, SCORE_ARRAYS + (REGION_ARRAYS if describer.dense else ()))
        except CacheError:
            _load_or_score(views, key, describer, detector, config)
    return paths


def _load_or_score(views: ViewsFile, key: str, describer, detector, config) -> dict[str, np.ndarray]:
    return get_or_build(scores_path(views.room_id, key, views.root), key,
                        lambda: score_views(views.load(), describer, detector, config),
                        what=f"the scores of {views.room_id}")


def load_scores(views: ViewsFile, describer, detector: DetectorConfig = DetectorConfig(),
                config: ScoreConfig = ScoreConfig(), build: bool = True) -> RoomScores:
    """The scored viewpoints of one room (``views``: :func:`esd_lib.renders.views.views_file`);
    computes them first when missing or stale and ``build``."""
    key = scores_key(views, describer, detector, config)
    if build:
        arrays = _load_or_score(views, key, describer, detector, config)
    else:
        arrays = load_npz(scores_path(views.room_id, key, views.root), key)
    dets = PackedDetections(arrays)
    keep = SCORE_ARRAYS
    regions = regions_from_arrays(arrays, len(arrays["captions"])) if "region_view" in arrays else None
    return RoomScores(room_id=views.room_id, detections=dets, regions=regions, **{k: arrays[k] for k in keep})
