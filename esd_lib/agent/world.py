"""A room as the agent's world: everything the policy sees and the score it is judged by.

scores -> **worlds** -> demonstrations / episodes. A :class:`RoomWorld` gathers, per viewpoint
index ``v = p * 8 + h``, the RGB render, the class segmentation, the caption's bag of words
and the score, plus the transition table of the 72 actions. Episodes, demonstrations, the
gymnasium environment and evaluation all step through these arrays, so no rendering or
captioning happens inside a training loop.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from esd_lib.agent.navigation import nav_graph, transition_table
from esd_lib.config import SEGMENTATIONS, DetectorConfig, RenderSpec, ScoreConfig
from esd_lib.core.cache import LazyArray
from esd_lib.lexicon import COCO_NAMES, SCENE_WORDS, bag_of_words, singularize
from esd_lib.perception.segmentation import ensure_predicted_classes, load_predicted_classes, segmenter_sha256
from esd_lib.renders.views import ViewsFile, build_views, load_spec_room
from esd_lib.scoring.scored_views import RoomScores, ScoreBand, load_scores
from esd_lib.sim import Room

MAX_BOW = 12  # longest bag of words kept per caption


def step_reward(score_before, score_after, rho: float):
    """The paper's reward of one step, r_t = p_t - p_{t-1} for the progress p_t = score(I_t) - rho * t:
    ``score_after - score_before - rho`` (floats, or arrays of one shape). A STOP or a blocked action
    stays put, so its reward is -rho. The environment and REINFORCE both use it."""
    return score_after - score_before - rho


class BowVocabulary:
    """Word ids for the bag of words L_t of a caption (id 0 is padding, 1 is unknown)."""

    def __init__(self, words):
        self.words = ["<pad>", "<unk>"] + sorted(set(words) - {"<pad>", "<unk>"})
        self.index = {w: i for i, w in enumerate(self.words)}

    def __len__(self) -> int:
        return len(self.words)

    def encode(self, caption: str, max_len: int = MAX_BOW) -> np.ndarray:
        """int64 (max_len,) ids of the caption's stop-word-free words, padded with 0."""
        words = dict.fromkeys(singularize(w) for w in bag_of_words(caption))  # "chairs" reads as "chair"
        ids = [self.index.get(w, 1) for w in words][:max_len]
        return np.array(ids + [0] * (max_len - len(ids)), dtype=np.int64)


COLOUR_WORDS = ("black", "white", "gray", "red", "brown", "pink", "orange", "yellow", "green", "blue", "purple")
VIEW_WORDS = ("wall", "floor", "ceiling", "window", "door", "room", "view", "close", "corner", "small", "clean",
              "nice", "modern", "cozy", "bright", "two", "three", "four")


@lru_cache(maxsize=1)
def default_bow_vocabulary() -> BowVocabulary:
    """A fixed vocabulary for W_L: every object and scene name of the reference captions, colour
    and view words. Fixed (not read from a captioner) so a policy works with any describer;
    words outside it map to <unk>."""
    names = [n for forms in COCO_NAMES.values() for n in forms] + list(SCENE_WORDS.values())
    words = {singularize(w) for n in names for w in bag_of_words(n)} | set(COLOUR_WORDS) | set(VIEW_WORDS)
    return BowVocabulary(words)


@dataclass
class RoomWorld(ScoreBand):
    """One room's viewpoints as arrays (V = 8 * reachable positions).

    Attributes:
        room: the room.
        rgb: uint8 (V, S, S, 3) renders (with ``class_ids`` and ``segmentation`` an array, or a
            :class:`~esd_lib.core.cache.LazyArray` read from the cache when first used).
        class_ids: uint8 (V, S, S) the renderer's exact class segmentation (ground truth).
        segmentation: uint8 (V, S, S) the class segmentation the agent sees (the policy's Segm.
            input): the learned segmenter's prediction, or ``class_ids`` itself ("oracle").
        bow: int64 (V, MAX_BOW) bag-of-words ids of each viewpoint's caption.
        score: float32 (V,) score(I) of each viewpoint.
        transitions: int64 (V, 72) next viewpoint of each action, -1 where unavailable.
        scores: the full :class:`RoomScores` (captions, detections, score terms).
    """

    room: Room
    rgb: np.ndarray
    class_ids: np.ndarray
    segmentation: np.ndarray
    bow: np.ndarray
    score: np.ndarray
    transitions: np.ndarray
    scores: RoomScores
    segmentation_source: str = "oracle"
    """Where ``segmentation`` comes from: "oracle", or "segmenter:<sha256 prefix>" of its weights."""
    views_key: str | None = None
    """The key of the render cache the images come from (None for worlds built in memory): with the
    segmentation source it keys the images' derived caches (:class:`~esd_lib.agent.policy.ObservationBank`)."""
    cache_dir: Path | None = None
    """The cache folder the world was read from, where its derived caches go too (None: in memory)."""

    @property
    def room_id(self) -> str:
        return self.room.room_id

    @property
    def num_viewpoints(self) -> int:
        return len(self.score)

    def viewpoint(self, v) -> np.ndarray:
        """(x, z, heading) of viewpoint index v (scalar or array)."""
        return self.room.all_viewpoints()[v]

    def distances_to(self, targets) -> np.ndarray:
        """(V,) fewest steps from every viewpoint to the nearest of ``targets`` (viewpoint ids)."""
        graph = nav_graph(self.room)
        targets = np.asarray(targets)
        v = np.arange(self.num_viewpoints)
        d = graph.viewpoint_distance(v[:, None], targets[None, :])
        return np.asarray(d).min(axis=1)

    @property
    def images_loaded(self) -> bool:
        """Whether the renders are in memory (always, unless they are read lazily from the cache)."""
        return all(getattr(a, "loaded", True) for a in (self.rgb, self.class_ids, self.segmentation))

    def prepare_images(self) -> None:
        """Build the cache files the lazily read images need (the learned segmenter's predictions)
        without keeping them in memory, so that expensive first reads can happen before a caller
        fills a large buffer (see :class:`~esd_lib.agent.policy.ObservationBank`)."""
        for a in (self.rgb, self.class_ids, self.segmentation):
            if isinstance(a, LazyArray):
                a.prepare()

    def release_images(self) -> None:
        """Drop lazily read renders from memory (they are read again when next used)."""
        for a in (self.rgb, self.class_ids, self.segmentation):
            if isinstance(a, LazyArray):
                a.release()


def with_scores(world: RoomWorld, scores: RoomScores, vocab: BowVocabulary | None = None) -> RoomWorld:
    """The same world judged by other scores of its viewpoints (e.g.
    :func:`esd_lib.scoring.scored_views.reference_scores`): ``scores``, ``score`` (float32 (V,))
    and the bag of words of their captions replaced, everything else (renders, transitions) shared.
    s_max, the best viewpoint and the targets follow, being computed from ``score``."""
    if len(scores.score) != world.num_viewpoints:
        raise ValueError(f"{len(scores.score)} scores for the {world.num_viewpoints} viewpoints of {world.room_id}")
    vocab = default_bow_vocabulary() if vocab is None else vocab
    return dataclasses.replace(world, scores=scores, score=scores.score.astype(np.float32),
                               bow=np.stack([vocab.encode(c) for c in scores.captions]))


def load_world(room_id: str, describer, spec: RenderSpec = RenderSpec(), detector: DetectorConfig = DetectorConfig(),
               score: ScoreConfig = ScoreConfig(), segmentation: str = "learned", vocab: BowVocabulary | None = None,
               root=None) -> RoomWorld:
    """A room's world from the caches under ``root`` (default: the cache folder), rendering the
    room first when it is not cached: :func:`world_from_views` of its render file."""
    views = build_views([room_id], spec, root=root, progress=False)[room_id]
    return world_from_views(views, describer, detector, score, segmentation, vocab)


def world_from_views(views: ViewsFile, describer, detector: DetectorConfig = DetectorConfig(),
                     score: ScoreConfig = ScoreConfig(), segmentation: str = "learned",
                     vocab: BowVocabulary | None = None) -> RoomWorld:
    """Assemble a room's world in one pass down the data flow: its render file ``views`` (cached,
    see :func:`esd_lib.renders.views.build_views`; its key keys everything below) -> its
    descriptions, detections and scores -> the world.

    The room comes from ``views.spec.backend`` (procedural by default, or e.g. AI2-THOR); its scores
    from :func:`esd_lib.scoring.scored_views.load_scores` with ``detector`` and ``score``; the
    agent's segmentation from the learned segmenter ("learned", :mod:`esd_lib.perception.segmentation`)
    or the renderer's exact class map ("oracle").
    """
    if segmentation not in SEGMENTATIONS:
        raise ValueError(f"segmentation must be one of {SEGMENTATIONS}, got {segmentation!r}")
    vocab = default_bow_vocabulary() if vocab is None else vocab
    room = load_spec_room(views.room_id, views.spec)
    scores = load_scores(views, describer, detector, score)
    bow = np.stack([vocab.encode(c) for c in scores.captions])
    v, s = len(scores.captions), views.spec.size
    # the images are read when first used and can be dropped again (RoomWorld.release_images):
    # a list of rooms costs their small tables, not their renders
    rgb = LazyArray(lambda: views.read("rgb"), (v, s, s, 3), np.uint8)
    class_ids = LazyArray(lambda: views.read("class_ids"), (v, s, s), np.uint8)
    if segmentation == "oracle":
        seen, source = class_ids, "oracle"
    else:
        seen = LazyArray(lambda: load_predicted_classes(views), (v, s, s), np.uint8,
                         prepare=lambda: ensure_predicted_classes(views))
        source = "segmenter:" + segmenter_sha256()[:16]
    return RoomWorld(room=room, rgb=rgb, class_ids=class_ids, segmentation=seen, bow=bow,
                     score=scores.score.astype(np.float32), transitions=transition_table(room), scores=scores,
                     segmentation_source=source, views_key=views.key, cache_dir=views.root)
