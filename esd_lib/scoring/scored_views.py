"""Scored viewpoints: for every viewpoint its caption U(I), detections O(I) and score(I).

renders -> descriptions and detections -> scores. ``build_scores`` describes every cached view
of a room with a :class:`~esd_lib.captions.describers.Describer`, detects its objects, and scores it:

    score(I) = sim(I, U(I)) + lambda * |O(I)| / N

One file per room under ``cache/scores/``, keyed by the render key, the describer's key (its
weights), the detector config, the word vectors and the score config, so changing any of them
recomputes the scores instead of reusing old ones. Also holds s_max and the best viewpoint.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from esd_lib.captions.words import caption_noun_words, label_words
from esd_lib.config import DetectorConfig, RenderSpec, ScoreConfig
from esd_lib.core.cache import CacheError, cache_root, check_npz, content_key, get_or_build, key_hash, load_npz
from esd_lib.paper import GAMMA
from esd_lib.renders.views import RoomViews, load_views, views_key
from esd_lib.scoring import vectors as vec
from esd_lib.scoring.detector import Detection, detect_views, object_words, pack_detections, unpack_detections
from esd_lib.scoring.matching import dense_weights, resolved_n, viewpoint_score
from esd_lib.sim import get_backend

SCORES_FORMAT = 1
SCORE_ARRAYS = ("captions", "object_words", "noun_words", "sim", "richness", "score")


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
        object_words: (V,) str, O(I) joined by spaces.
        noun_words: (V,) str, W(U(I)) joined by spaces.
        sim, richness, score: float32 (V,); score = sim + richness.
        detections: per view, the detector's list of :class:`Detection`.
    """

    room_id: str
    captions: np.ndarray
    object_words: np.ndarray
    noun_words: np.ndarray
    sim: np.ndarray
    richness: np.ndarray
    score: np.ndarray
    detections: list[list[Detection]]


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
    sims, rich, objs, nouns = [], [], [], []
    for dets, desc in zip(detections, descriptions):
        o_words, n_words, weights = _match_inputs(dets, desc)
        terms = viewpoint_score(o_words, n_words, vectors, config, weights=weights)
        sims.append(terms.sim)
        rich.append(terms.richness)
        objs.append(" ".join(object_words(dets)))
        nouns.append(" ".join(dict.fromkeys(n_words)))
    return {
        "captions": np.array([d.caption for d in descriptions], dtype=str),
        "object_words": np.array(objs, dtype=str),
        "noun_words": np.array(nouns, dtype=str),
        "sim": np.asarray(sims, dtype=np.float32),
        "richness": np.asarray(rich, dtype=np.float32),
        "score": np.asarray(sims, dtype=np.float32) + np.asarray(rich, dtype=np.float32),
        **pack_detections(detections),
    }


def _match_inputs(dets: list[Detection], desc):
    """Object words, noun words and the k(o, w) weights (None unless dense captioning).

    For a plain caption k = 1 (the paper). For dense captions each object word carries the box
    of its detection, each noun the box and confidence of its region, and
    k = IoU(box(o), box(w)) * C(w).
    """
    if not getattr(desc, "regions", None):
        return object_words(dets), caption_noun_words(desc.caption), None
    o_words, o_boxes, n_words, r_boxes, r_conf = [], [], [], [], []
    for d in dets:
        for w in label_words(d.label):
            o_words.append(w)
            o_boxes.append(d.box)
    for box, text, conf in desc.regions:
        for w in caption_noun_words(text):
            n_words.append(w)
            r_boxes.append(box)
            r_conf.append(conf)
    if not o_words or not n_words:
        return o_words, n_words, None
    return o_words, n_words, dense_weights(o_boxes, r_boxes, r_conf)


def scores_key(room_id: str, spec: RenderSpec, describer, detector: DetectorConfig, config: ScoreConfig) -> str:
    return content_key(
        kind="scores", format=SCORES_FORMAT, views=views_key(room_id, spec), describer=describer.key,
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
        key = scores_key(rid, spec, describer, detector, config)
        paths[rid] = scores_path(rid, key, root)
        try:
            check_npz(paths[rid], key, SCORE_ARRAYS)
        except CacheError:
            _load_or_score(rid, describer, spec, detector, config, root)
    return paths


def _load_or_score(room_id, describer, spec, detector, config, root) -> dict[str, np.ndarray]:
    key = scores_key(room_id, spec, describer, detector, config)
    return get_or_build(scores_path(room_id, key, root), key,
                        lambda: score_views(load_views(room_id, spec, root=root), describer, detector, config),
                        what=f"the scores of {room_id}")


def load_scores(room_id: str, describer, spec: RenderSpec = RenderSpec(), detector: DetectorConfig = DetectorConfig(),
                config: ScoreConfig = ScoreConfig(), root: Path | None = None, build: bool = True) -> RoomScores:
    """The scored viewpoints of one room; computes them first when missing or stale and ``build``."""
    if build:
        arrays = _load_or_score(room_id, describer, spec, detector, config, root)
    else:
        key = scores_key(room_id, spec, describer, detector, config)
        arrays = load_npz(scores_path(room_id, key, root), key)
    dets = unpack_detections(arrays)
    keep = ("captions", "object_words", "noun_words", "sim", "richness", "score")
    return RoomScores(room_id=room_id, detections=dets, **{k: arrays[k] for k in keep})
