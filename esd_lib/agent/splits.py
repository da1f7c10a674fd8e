"""Start points: the paper's validation and test episodes, and the train rooms' own split.

Rooms are split by :func:`esd_lib.sim.room_split` (per category the first 25 rooms train, the
last 5 are shared by validation and test). Start points in a val/test room: the floor grid is cut
into 4 x 4 blocks of grid points,
block ``(ix // 4, iz // 4)`` with ``ix = round(x / 0.25)``, ``iz = round(z / 0.25)``. The point
at the fixed offset :data:`VAL_OFFSET` inside every block is a validation start, the other 15
are test starts; only reachable points count, so validation and test partition the reachable
positions. Everything here is a function of the room alone (no randomness).
"""
from __future__ import annotations

import numpy as np

from esd_lib.paper import GRID_STEP, NUM_HEADINGS, START_BLOCK
from esd_lib.sim import Room, room_split

VAL_OFFSET = (1, 1)  # (ix % 4, iz % 4) of the validation point of each block


def start_split(room: Room) -> tuple[np.ndarray, np.ndarray]:
    """(val int64 (Pv,), test int64 (Pt,)) position indices of the room's reachable positions.

    Purely geometric, so it works on any room; :func:`start_viewpoints` checks the room split.
    """
    ij = np.rint(room.reachable_positions() / GRID_STEP).astype(np.int64)
    is_val = (ij[:, 0] % START_BLOCK == VAL_OFFSET[0]) & (ij[:, 1] % START_BLOCK == VAL_OFFSET[1])
    return np.flatnonzero(is_val), np.flatnonzero(~is_val)


def start_viewpoints(room: Room, which: str) -> np.ndarray:
    """int64 viewpoint indices ``p * 8 + h`` that episodes of a split may start from.

    Every start position comes with all 8 headings. In a training room the block geometry of
    the val/test rooms holds out one position in 16 for checkpoint selection: ``"train"`` gives
    the others (demonstration and REINFORCE starts), ``"select"`` the held-out ones. ``"val"`` /
    ``"test"`` give the validation / test start points of a val/test room. Asking for a split
    the room is not in raises ValueError, so training data never comes from evaluation rooms and
    vice versa.
    """
    split = room_split(room.room_id)
    if which in ("train", "select"):
        if split != "train":
            raise ValueError(f"{room.room_id} is a val/test room; it has no {which} starts")
        positions = start_split(room)[1 if which == "train" else 0]
    elif which in ("val", "test"):
        if split != "valtest":
            raise ValueError(f"{room.room_id} is a training room; it has no {which} starts")
        positions = start_split(room)[0 if which == "val" else 1]
    else:
        raise ValueError(f"which must be 'train', 'select', 'val' or 'test'; got {which!r}")
    return (positions[:, None] * NUM_HEADINGS + np.arange(NUM_HEADINGS)[None, :]).reshape(-1)
