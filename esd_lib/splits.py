"""Train / validation / test splits of the paper.

Rooms: per category the first 25 rooms (FloorPlan1-25, 201-225, 301-325, 401-425) train and
the last 5 (26-30, 226-230, ...) are shared by validation and test.

Start points in a val/test room: the floor grid is cut into 4 x 4 blocks of grid points,
block ``(ix // 4, iz // 4)`` with ``ix = round(x / 0.25)``, ``iz = round(z / 0.25)``. The point
at the fixed offset :data:`VAL_OFFSET` inside every block is a validation start, the other 15
are test starts; only reachable points count, so validation and test partition the reachable
positions. Everything here is a function of the room alone (no randomness).
"""
from __future__ import annotations

import numpy as np

from .sim.room import CATEGORY_RANGES, GRID_STEP, NUM_HEADINGS, Room, room_category

NUM_TRAIN_PER_CATEGORY = 25
BLOCK = 4  # 4 x 4 grid points per block
VAL_OFFSET = (1, 1)  # (ix % 4, iz % 4) of the validation point of each block
SPLITS = ("train", "valtest")


def room_split(room_id: str) -> str:
    """``"train"`` for the first 25 rooms of a category, ``"valtest"`` for the last 5."""
    first = CATEGORY_RANGES[room_category(room_id)].start  # ValueError for unknown ids
    number = int(room_id[len("FloorPlan"):])
    return "train" if number - first < NUM_TRAIN_PER_CATEGORY else "valtest"


def rooms_of(
    split: str, categories=None, per_category: int | None = None
) -> tuple[str, ...]:
    """Room ids of a split, category by category in id order.

    Args:
        split: ``"train"``, or ``"valtest"`` (also accepted as ``"val"`` or ``"test"``, which use
            the same rooms and differ only in their start points).
        categories: iterable of category names (default all four).
        per_category: keep only the first n rooms of each category (small presets).
    """
    split = _room_split_name(split)
    categories = tuple(CATEGORY_RANGES) if categories is None else tuple(categories)
    out = []
    for category in categories:
        if category not in CATEGORY_RANGES:
            raise ValueError(f"unknown category {category!r}; expected one of {tuple(CATEGORY_RANGES)}")
        ids = [f"FloorPlan{n}" for n in CATEGORY_RANGES[category]]
        ids = [r for r in ids if room_split(r) == split]
        out.extend(ids if per_category is None else ids[:per_category])
    return tuple(out)


def start_split(room: Room) -> tuple[np.ndarray, np.ndarray]:
    """(val int64 (Pv,), test int64 (Pt,)) position indices of the room's reachable positions.

    Purely geometric, so it works on any room; :func:`start_viewpoints` checks the room split.
    """
    ij = np.rint(room.reachable_positions() / GRID_STEP).astype(np.int64)
    is_val = (ij[:, 0] % BLOCK == VAL_OFFSET[0]) & (ij[:, 1] % BLOCK == VAL_OFFSET[1])
    return np.flatnonzero(is_val), np.flatnonzero(~is_val)


def start_viewpoints(room: Room, which: str) -> np.ndarray:
    """int64 viewpoint indices ``p * 8 + h`` that episodes of a split may start from.

    Every start position comes with all 8 headings. ``which="train"`` gives every viewpoint of
    a training room; ``"val"`` / ``"test"`` give the validation / test start points of a
    val/test room. Asking for a split the room is not in raises ValueError, so training data
    never comes from evaluation rooms and vice versa.
    """
    split = room_split(room.room_id)
    if which == "train":
        if split != "train":
            raise ValueError(f"{room.room_id} is a val/test room; it has no training starts")
        positions = np.arange(len(room.reachable_positions()))
    elif which in ("val", "test"):
        if split != "valtest":
            raise ValueError(f"{room.room_id} is a training room; it has no {which} starts")
        positions = start_split(room)[0 if which == "val" else 1]
    else:
        raise ValueError(f"which must be 'train', 'val' or 'test'; got {which!r}")
    return (positions[:, None] * NUM_HEADINGS + np.arange(NUM_HEADINGS)[None, :]).reshape(-1)


def _room_split_name(split: str) -> str:
    if split in ("val", "test"):
        return "valtest"
    if split not in SPLITS:
        raise ValueError(f"split must be 'train', 'valtest', 'val' or 'test'; got {split!r}")
    return split
