"""A simulated off-the-shelf object detector: O(I) of the paper's matching score.

The paper runs a real detector on each view and keeps "all appeared words in the category
labels of all detected objects". The kit has exact instance segmentation from its renderer, so
it simulates a detector from it, with the imperfections a real one has:

* **misses** - an object with fewer than ``min_pixels`` visible pixels is never found; above
  that the detection probability is a logistic in log(area):
  ``logit p = slope * log(area / area_half) - truncation_weight * truncation
  - occlusion_weight * (1 - fill)``, where ``slope`` makes ``p(area_for_sure) = sure_prob``,
  ``truncation`` is the share of the box's four sides lying on the image border (cut off by the
  frame) and ``fill`` = pixels / box area is an occlusion proxy (an object seen through or
  behind another breaks into a sparse mask). The penalties act on the logit, not on p, so a
  close-up that fills the frame (truncated on all sides) is still found almost surely;
* **confusions** - a detected object of a class in the confusion table gets a similar class's
  label with probability ``confusion_prob`` (Sofa -> ArmChair, Television -> Laptop, ...);
* **confidence** - p_detect of the box, jittered, lower when the label was confused.

Boxes are exact (the tight box of the visible mask): the dense-captioning k(o, w) uses them
as the detector's box. Every class is detected the same way, the room's own structure too
(walls, floor, doors, windows): which classes count as objects is a reading of the score
(``ScoreConfig.structural``, :func:`esd_lib.lexicon.object_classes`); only Void and
light switches are never detected. The noise of a view is a hash of
(``config.seed``, a stable CRC-32 of the viewpoint key, instance id), so a view
always yields the same detections and one object's fate does not depend on the others
(counter-based uniforms, :func:`view_uniforms`; a whole room is decided in a few array ops).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from esd_lib.config import DetectorConfig
from esd_lib.renders.stats import view_stats
from esd_lib.sim import CLASS_ID, CLASS_NAMES
from esd_lib.sim.classes import NEVER_OBJECTS


@dataclass
class Detection:
    """One detected object of one view."""

    label: str
    """AI2-THOR type name the detector reports (may be a confusion of the true class)."""
    class_id: int
    """Id of ``label`` in :data:`esd_lib.sim.CLASS_NAMES`."""
    instance_id: int
    """The instance the box belongs to (ground truth, kept for analysis)."""
    box: tuple[float, float, float, float]
    """(x0, y0, x1, y1) in pixels, x = column; the visible mask covers [x0, x1) x [y0, y1)."""
    confidence: float
    """In (0, 1]; higher for big, whole, unoccluded objects."""
    pixels: int
    """Visible pixels of the instance."""


def detection_probability(pixels: np.ndarray, boxes: np.ndarray, size: int,
                          config: DetectorConfig) -> np.ndarray:
    """p_detect of each (view, instance) from its pixels (...,) and boxes (..., 4); 0 below min."""
    pixels = np.asarray(pixels, dtype=np.float64)
    area = np.maximum(pixels, 0.5) / float(size * size)
    box_w = boxes[..., 2] - boxes[..., 0]
    box_h = boxes[..., 3] - boxes[..., 1]
    fill = pixels / np.maximum(box_w * box_h, 1.0)
    sides = ((boxes[..., 0] <= 0).astype(np.float64) + (boxes[..., 1] <= 0)
             + (boxes[..., 2] >= size) + (boxes[..., 3] >= size))
    logit = (config.slope * np.log(area / config.area_half)
             - config.truncation_weight * sides / 4.0
             - config.occlusion_weight * (1.0 - np.clip(fill, 0.0, 1.0)))
    p = 1.0 / (1.0 + np.exp(-logit))
    return np.where(pixels >= config.min_pixels, p, 0.0)


# ----------------------------------------------------------------------------- detection
_STREAMS = 4  # uniforms per (view, instance): detect, confuse, which label, confidence jitter


def view_key_hash(viewpoint_key) -> int:
    """Stable 32-bit hash of a viewpoint key such as ("FloorPlan201", 17): CRC-32 of its text.

    Python's hash() of a string changes between runs, so it must not seed anything.
    """
    parts = viewpoint_key if isinstance(viewpoint_key, tuple) else (viewpoint_key,)
    text = "\x1f".join(str(int(p)) if isinstance(p, (int, np.integer)) else str(p) for p in parts)
    return zlib.crc32(text.encode("utf-8"))


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser on uint64 arrays (wrapping arithmetic): a good integer hash."""
    with np.errstate(over="ignore"):
        x = (x + np.uint64(0x9E3779B97F4A7C15))
        x = ((x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9))
        x = ((x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB))
        return x ^ (x >> np.uint64(31))


def view_uniforms(key_hashes: np.ndarray, num_instances: int, seed: int = 0) -> np.ndarray:
    """Uniforms in [0, 1) of shape (V, I, 4), a pure function of (seed, view hash, instance).

    Counter-based (a hash of the indices, not a stateful generator), so every view's and every
    instance's draws are fixed whatever else is in the batch, and a whole room is one array op.
    """
    h = np.asarray(key_hashes, dtype=np.uint64).reshape(-1, 1, 1)
    inst = np.arange(num_instances, dtype=np.uint64).reshape(1, -1, 1)
    stream = np.arange(_STREAMS, dtype=np.uint64).reshape(1, 1, -1)
    with np.errstate(over="ignore"):
        x = _splitmix64(np.uint64(int(seed) & 0xFFFFFFFF) * np.uint64(0x100000001B3) ^ h)
        x = _splitmix64(x ^ (inst << np.uint64(8)) ^ stream)
    return (x >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def _confusion_matrix(config: DetectorConfig) -> tuple[np.ndarray, np.ndarray]:
    """(C, A) table of alternative class ids (padded with -1) and (C,) number of them."""
    table = np.full((len(CLASS_NAMES), max([len(a) for _, a in config.confusions] + [1])), -1)
    for name, alts in config.confusions:
        table[CLASS_ID[name], :len(alts)] = [CLASS_ID[x] for x in alts]
    return table, (table >= 0).sum(1)


def _decide(pixels, boxes, instance_class, key_hashes, size, config):
    """Vectorised detector over (V, I): returns detected mask, reported class, confidence."""
    prob = detection_probability(pixels, boxes, size, config)
    prob[:, np.isin(instance_class, list(NEVER_OBJECTS))] = 0.0
    true_cls = np.broadcast_to(instance_class[None, :], prob.shape)
    if not config.noise:
        return prob > 0, true_cls.copy(), prob
    u = view_uniforms(key_hashes, len(instance_class), config.seed)
    detected = u[..., 0] < prob
    conf = prob * (1.0 - config.confidence_jitter * u[..., 3])
    table, counts = _confusion_matrix(config)
    n_alt = counts[true_cls]
    confused = detected & (n_alt > 0) & (u[..., 1] < config.confusion_prob)
    pick = np.minimum((u[..., 2] * np.maximum(n_alt, 1)).astype(np.int64), np.maximum(n_alt - 1, 0))
    cls = np.where(confused, table[true_cls, pick], true_cls)
    conf = np.where(confused, conf * config.confusion_confidence, conf)
    return detected, cls, np.clip(conf, 1e-6, 1.0)


def _to_lists(detected, cls, conf, pixels, boxes) -> list[list[Detection]]:
    """Detection lists per view from (V, I) decisions, biggest first (then by instance id)."""
    v_idx, i_idx = np.nonzero(detected)
    order = np.lexsort((i_idx, -pixels[v_idx, i_idx], v_idx))
    v_idx, i_idx = v_idx[order], i_idx[order]
    out: list[list[Detection]] = [[] for _ in range(detected.shape[0])]
    box_rows = boxes[v_idx, i_idx].tolist()
    for v, i, c, p, k, bx in zip(v_idx.tolist(), i_idx.tolist(), cls[v_idx, i_idx].tolist(),
                                 conf[v_idx, i_idx].tolist(), pixels[v_idx, i_idx].tolist(),
                                 box_rows):
        out[v].append(Detection(CLASS_NAMES[c], c, i, tuple(bx), p, k))
    return out


def detect(class_ids: np.ndarray, instance_ids: np.ndarray, instance_class: np.ndarray,
           viewpoint_key, config: DetectorConfig = DetectorConfig()) -> list[Detection]:
    """Detections of one view, biggest first.

    Args:
        class_ids: (S, S) class ids of the view.
        instance_ids: (S, S) instance ids into ``instance_class``.
        instance_class: (I,) class id of each instance id.
        viewpoint_key: e.g. ``(room_id, viewpoint_index)``; seeds the view's noise.
        config: the detector's error model.
    """
    instance_class = np.asarray(instance_class, dtype=np.int64)
    size = np.asarray(instance_ids).shape[-1]
    pixels, boxes = view_stats(class_ids, instance_ids, len(instance_class), skip=NEVER_OBJECTS)
    decided = _decide(pixels, boxes, instance_class, [view_key_hash(viewpoint_key)], size, config)
    return _to_lists(*decided, pixels, boxes)[0]


def detect_views(views, room, config: DetectorConfig = DetectorConfig()) -> list[list[Detection]]:
    """Detections of every view of a room (``RoomViews``); view v is keyed (room_id, v)."""
    instance_class = np.asarray(room.instance_class, dtype=np.int64)
    size = views.instance_ids.shape[-1]
    pixels, boxes = view_stats(views.class_ids, views.instance_ids, len(instance_class), skip=NEVER_OBJECTS)
    hashes = [view_key_hash((views.room_id, v)) for v in range(len(pixels))]
    decided = _decide(pixels, boxes, instance_class, hashes, size, config)
    return _to_lists(*decided, pixels, boxes)


# ----------------------------------------------------------------------------- storage
_COLUMNS = {"class_id": np.int16, "instance_id": np.int32, "box": np.float32,
            "confidence": np.float32, "pixels": np.int32}


def pack_detections(per_view: list[list[Detection]], prefix: str = "det_") -> dict[str, np.ndarray]:
    """Flat arrays for an .npz (no pickle): ``offsets`` (V + 1,) and per-detection columns.

    Detections of view v are rows ``offsets[v]:offsets[v + 1]`` of ``class_id`` (D,),
    ``instance_id`` (D,), ``box`` (D, 4), ``confidence`` (D,), ``pixels`` (D,). Labels are
    recovered from class ids.
    """
    flat = [d for dets in per_view for d in dets]
    offsets = np.zeros(len(per_view) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([len(dets) for dets in per_view])
    out = {prefix + "offsets": offsets}
    for name, dtype in _COLUMNS.items():
        values = [getattr(d, name) for d in flat]
        shape = (len(flat), 4) if name == "box" else (len(flat),)
        out[prefix + name] = np.asarray(values, dtype=dtype).reshape(shape)
    return out


class PackedDetections:
    """The detections of every view of a room, kept as the flat arrays of :func:`pack_detections`
    (a room's hundreds of thousands of detections as a few arrays, not as Python objects).

    ``packed[v]`` is the list of :class:`Detection` of view v; ``class_ids(v)`` its class ids.
    """

    def __init__(self, arrays, prefix: str = "det_"):
        self.offsets = np.asarray(arrays[prefix + "offsets"])
        self.columns = {name: np.asarray(arrays[prefix + name]) for name in _COLUMNS}

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def class_ids(self, v: int) -> np.ndarray:
        return self.columns["class_id"][self.offsets[v]:self.offsets[v + 1]]

    def __getitem__(self, v: int) -> list[Detection]:
        if not -len(self) <= v < len(self):
            raise IndexError(f"view {v} of {len(self)}")
        v %= len(self)
        cols = self.columns
        return [Detection(label=CLASS_NAMES[int(cols["class_id"][j])], class_id=int(cols["class_id"][j]),
                          instance_id=int(cols["instance_id"][j]), box=tuple(float(b) for b in cols["box"][j]),
                          confidence=float(cols["confidence"][j]), pixels=int(cols["pixels"][j]))
                for j in range(self.offsets[v], self.offsets[v + 1])]

    def __iter__(self):
        return (self[v] for v in range(len(self)))


def unpack_detections(arrays, prefix: str = "det_") -> list[list[Detection]]:
    """Inverse of :func:`pack_detections` (confidence and box come back as float32 values)."""
    return list(PackedDetections(arrays, prefix))
