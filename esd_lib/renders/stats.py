"""What each render shows of each object: visible pixels and tight boxes per instance.

renders -> **view statistics** -> the detector O(I) (:mod:`esd_lib.perception.detector`) and the
reference captions (:mod:`esd_lib.annotations.references`). By default structural pixels
(floor, walls, windows, doors, ...) are not counted: they are not furniture.
"""
from __future__ import annotations

import numpy as np

from esd_lib.sim import STRUCTURAL


def view_stats(class_ids: np.ndarray, instance_ids: np.ndarray, num_instances: int,
               chunk: int = 128, skip=STRUCTURAL) -> tuple[np.ndarray, np.ndarray]:
    """Visible pixels and tight boxes of every instance in every view.

    Args:
        class_ids: (V, S, S) or (S, S) class ids; pixels of the ``skip`` classes are not counted.
        instance_ids: same shape, ids into an (I,) ``instance_class``.
        num_instances: I.
        chunk: views processed together (bounds the (chunk * I, S) temporaries).
    Returns:
        pixels int64 (V, I) and boxes float32 (V, I, 4) as (x0, y0, x1, y1); boxes of
        instances with no pixels are zeros.
    """
    cls = np.asarray(class_ids)
    inst = np.asarray(instance_ids).astype(np.int64)
    if cls.ndim == 2:
        cls, inst = cls[None], inst[None]
    v_count, size = inst.shape[0], inst.shape[-1]
    if inst.size and (inst.min() < 0 or inst.max() >= num_instances):
        raise ValueError(f"instance ids must lie in [0, {num_instances})")
    structural = np.zeros(max(256, int(cls.max(initial=0)) + 1), dtype=bool)
    structural[list(skip)] = True
    pixels = np.zeros((v_count, num_instances), dtype=np.int64)
    boxes = np.zeros((v_count, num_instances, 4), dtype=np.float32)
    rows = np.broadcast_to(np.arange(size)[:, None], (size, size)).ravel()
    cols = np.broadcast_to(np.arange(size)[None, :], (size, size)).ravel()
    for start in range(0, v_count, chunk):
        stop = min(start + chunk, v_count)
        n = stop - start
        # key of (view in chunk, instance); structural pixels go to a dump key n * I
        key = (np.arange(n)[:, None] * num_instances + inst[start:stop].reshape(n, -1))
        key = np.where(structural[cls[start:stop].reshape(n, -1)], n * num_instances, key)
        key = key.ravel()
        slots = n * num_instances + 1
        pixels[start:stop] = np.bincount(key, minlength=slots)[:-1].reshape(n, num_instances)
        # per (view, instance) which rows / columns hold a pixel: first and last give the box
        for axis, coord in ((1, rows), (0, cols)):
            hit = np.bincount(key * size + np.tile(coord, n), minlength=slots * size)
            hit = hit[:-size].reshape(n, num_instances, size) > 0
            first = hit.argmax(axis=2)
            last = size - hit[:, :, ::-1].argmax(axis=2)
            boxes[start:stop, :, axis] = first  # axis 0 -> x0 (columns), 1 -> y0 (rows)
            boxes[start:stop, :, axis + 2] = last
    boxes[pixels == 0] = 0.0
    return pixels, boxes
