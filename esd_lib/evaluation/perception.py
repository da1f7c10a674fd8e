"""What the score asks the agent to find, measured: the target band of each reading of the score.

scores -> **perception figures** -> ``DIR/perception.json`` and notebook 02. For a reading of the
score (a :class:`~esd_lib.config.ScoreConfig`) and the rooms of a run (train rooms, where a
reading is chosen, or val/test rooms):

(a) ``band_grounded_fraction``: the share of the target band [gamma s_max, s_max] whose caption
    nouns all name objects really visible in the view (from the renderer's class segmentation:
    at least :data:`MIN_VISIBLE_PIXELS` pixels of a class the noun can name; a caption without
    object nouns is not grounded);
(b) ``band_mean_visible_objects`` against ``room_median_visible_objects``: object instances with
    at least :data:`MIN_VISIBLE_PIXELS` pixels, per view;
(c) ``no_object_share`` and ``no_object_mean_score`` (relative to s_max): viewpoints that see no
    object at all;
(d) ``stay_sol_over_smax`` and ``random_sol_over_smax``: SoL / s_max of an agent that stops at
    once and of the Random baseline from the selection starts (train rooms) or test starts.

Each figure is a mean over the rooms (each room weighs the same).
"""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from esd_lib.agent.episodes import random_baseline
from esd_lib.agent.world import RoomWorld
from esd_lib.config import ScoreConfig
from esd_lib.core.cache import atomic_write
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.lexicon import STRUCTURAL_NOUNS, caption_nouns, noun_classes, object_classes
from esd_lib.perception.segmentation import (
    DEFAULT_SEGMENTER,
    confusion_matrix,
    load_predicted_classes,
    load_segmenter,
    metrics_from_confusion,
    segmenter_sha256,
)
from esd_lib.renders.stats import view_stats
from esd_lib.renders.views import RoomViews, views_file
from esd_lib.scoring.scored_views import rescore
from esd_lib.sim import CLASS_ID, NUM_CLASSES, room_split

#: An object (or a class, for grounding) is visible when it covers at least this many pixels of a
#: 64 x 64 render (0.5 % of the image).
MIN_VISIBLE_PIXELS = 20


#: A reading decided by richness almost alone: sim divided by max(n, m) of label words, lambda = 5.
RICHNESS_LED = "max(n, m), words, lam=5"


@dataclasses.dataclass
class RoomTruth:
    """What a room's views really show: per view, visible classes and the number of visible objects."""

    room_id: str
    visible_classes: list[frozenset[int]]
    visible_objects: np.ndarray  # int64 (V,)

    @classmethod
    def of(cls, views: RoomViews, instance_class) -> RoomTruth:
        pixels, _ = view_stats(views.class_ids, views.instance_ids, len(instance_class))  # structural skipped
        objects = (pixels >= MIN_VISIBLE_PIXELS).sum(axis=1)
        counts = np.stack([np.bincount(c.ravel(), minlength=NUM_CLASSES) for c in views.class_ids])
        visible = [frozenset(np.flatnonzero(row >= MIN_VISIBLE_PIXELS).tolist()) for row in counts]
        return cls(views.room_id, visible, objects.astype(np.int64))


def is_grounded(caption: str, visible: frozenset[int], config: ScoreConfig) -> bool:
    """Whether every object noun of ``caption`` (as ``config`` counts them) names a visible class."""
    counted = object_classes(config)
    nouns = [n for n in caption_nouns(caption) if n not in STRUCTURAL_NOUNS
             or CLASS_ID[STRUCTURAL_NOUNS[n]] in counted]
    known = noun_classes()
    return bool(nouns) and all(known.get(n, frozenset()) & visible for n in nouns)


def reading_figures(worlds: list[RoomWorld], truths: list[RoomTruth], config: ScoreConfig, vectors=None,
                    gamma: float = 0.95, seed: int = 0) -> dict:
    """Figures (a)-(d) of the module docstring for one reading of the score. On train rooms (where
    readings are chosen) Stay and Random start from the held-out selection starts, on val/test
    rooms from the test starts."""
    rescored = [dataclasses.replace(w, score=rescore(w.scores, config, vectors)["score"]) for w in worlds]
    rows = []
    for world, truth in zip(rescored, truths):
        score, s_max = world.score, world.s_max
        band = world.targets(gamma)
        captions = world.scores.captions
        grounded = [is_grounded(str(captions[v]), truth.visible_classes[v], config) for v in band]
        none = truth.visible_objects == 0
        rows.append({
            "band_grounded_fraction": float(np.mean(grounded)),
            "band_mean_visible_objects": float(truth.visible_objects[band].mean()),
            "room_median_visible_objects": float(np.median(truth.visible_objects)),
            "band_size": int(len(band)),
            "no_object_share": float(none.mean()),
            "no_object_mean_score": float((score[none] / s_max).mean()) if none.any() else 0.0,
        })
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["rooms_with_band_above_median"] = int(sum(r["band_mean_visible_objects"] > r["room_median_visible_objects"]
                                                  for r in rows))
    starts = evaluation_starts(rescored, "select" if room_split(rescored[0].room_id) == "train" else "test")
    s_max = np.array([w.s_max for w in rescored])[starts[:, 0]]
    stay = np.array([rescored[w].score[v] for w, v in starts]) / s_max
    rand = random_baseline(rescored, starts, seed=seed)
    out["stay_sol_over_smax"] = float(stay.mean())
    out["random_sol_over_smax"] = float((rand.sol / rand.s_max).mean())
    return out


def candidate_readings(default: ScoreConfig) -> dict[str, ScoreConfig]:
    """The readings notebook 02 and ``benchmarks/bench_score_readings.py`` compare: the default, a
    richness-led reading (sim over max(n, m) of label words, lambda = 5), and the default changed in
    one setting at a time."""
    replace = dataclasses.replace
    out = {"default": default, RICHNESS_LED: ScoreConfig(lam=5.0, normalise="max", units="words")}
    for norm in ("objects", "max", "min", "mean"):
        out[f"normalise={norm}"] = replace(default, normalise=norm)
    out["units=words"] = replace(default, units="words")
    for structural in ("openings", "all"):
        out[f"structural={structural}"] = replace(default, structural=structural)
    for lam in (0.0, 1.0, 2.0, 3.0, 5.0):
        if lam != default.lam:
            out[f"lam={lam:g}"] = replace(default, lam=lam)
    return out


def choose_reading(figures: dict[str, dict], readings: dict[str, ScoreConfig] | None = None,
                   default: str = "default") -> str:
    """The reading chosen from :func:`reading_figures` of each candidate (on train rooms).

    Among the readings whose band sees more objects than the room's median in the most rooms: the
    default, unless another grounds at least one more band viewpoint per room (its grounded
    fraction higher by 1 / the default's mean band size), then the most grounded of those. When the
    default is not among them: the most grounded, readings within one band viewpoint per room of it
    counting as tied, and of tied ones the one changing the fewest settings of the default
    (``readings``) wins.
    """
    most = max(f["rooms_with_band_above_median"] for f in figures.values())
    rich = {n: f["band_grounded_fraction"] for n, f in figures.items() if f["rooms_with_band_above_median"] == most}

    def one_view(name: str) -> float:  # one band viewpoint per room, as a grounded fraction
        return 1.0 / max(figures[name]["band_size"], 1.0)

    if default in rich:
        better = [n for n in rich if rich[n] >= rich[default] + one_view(default)]
        return max(better, key=rich.get) if better else default
    top = max(rich, key=rich.get)
    tied = [n for n in rich if rich[n] > rich[top] - one_view(top)]
    changes = {n: sum(a != b for a, b in zip(dataclasses.astuple(readings[n]), dataclasses.astuple(readings[default])))
               for n in tied} if readings else dict.fromkeys(tied, 0)
    return min(tied, key=lambda n: (changes[n], -rich[n]))


def truths_of(worlds: list[RoomWorld], views_of) -> list[RoomTruth]:
    """:class:`RoomTruth` of every world; ``views_of(room_id)`` gives its :class:`RoomViews`."""
    return [RoomTruth.of(views_of(w.room_id), w.room.instance_class) for w in worlds]


# ----------------------------------------------------------------------------- perception.json
PERCEPTION_FILE = "perception.json"


def write_perception(run_dir, section: str, figures: dict) -> Path:
    """Set ``section`` ("segmentation" or "score") of ``run_dir/perception.json`` (written atomically)."""
    path = Path(run_dir) / PERCEPTION_FILE
    current = json.loads(path.read_text()) if path.exists() else {}
    current[section] = figures
    text = json.dumps(current, indent=1, default=float) + "\n"
    return atomic_write(path, lambda f: f.write(text.encode()))


def segmentation_figures(room_ids, spec, segmenter_path=DEFAULT_SEGMENTER, root=None) -> dict:
    """mIoU, pixel accuracy and per-class IoU of the learned segmenter on every viewpoint of the
    rooms (against the renderer's class maps), with the model's name and file."""
    confusion = None
    for room_id in room_ids:
        views = views_file(room_id, spec, root)
        pred = load_predicted_classes(views, segmenter_path)
        c = confusion_matrix(pred, views.read("class_ids"))
        confusion = c if confusion is None else confusion + c
    _, meta = load_segmenter(segmenter_path)
    return {"model": meta.get("name", "segmenter"), "file": Path(segmenter_path).name,
            "sha256": segmenter_sha256(segmenter_path)[:16], "rooms": len(room_ids),
            **metrics_from_confusion(confusion)}
