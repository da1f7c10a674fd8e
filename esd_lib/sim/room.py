"""The :class:`Room` data structure, room ids, and viewpoint validation.

Conventions follow AI2-THOR: y is up, the agent stands at (x, z) on the floor (y = 0), and a
heading is the rotation about y in degrees, 0 facing +z and 90 facing +x. The floor spans
[0, width] x [0, depth]; reachable positions lie on a grid of step ``GRID_STEP`` metres and
headings come in multiples of ``ROTATION_STEP`` degrees (:mod:`esd_lib.paper`).

A *viewpoint* is a triple (x, z, heading). Inside a room a viewpoint is also addressed by an
integer index ``v = p * 8 + h`` where ``p`` indexes :meth:`Room.reachable_positions` and
``h = heading / 45``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import ndimage

from esd_lib.paper import GRID_STEP, NUM_HEADINGS, NUM_TRAIN_PER_CATEGORY, ROTATION_STEP
from esd_lib.sim.classes import CLASS_ID

AGENT_RADIUS = 0.2  # metres; about AI2-THOR's agent
AGENT_HEIGHT = 1.8  # metres; parts lower than this (and above the floor) block the agent

CATEGORY_RANGES: dict[str, range] = {
    "kitchen": range(1, 31),
    "living_room": range(201, 231),
    "bedroom": range(301, 331),
    "bathroom": range(401, 431),
}
ROOM_IDS: tuple[str, ...] = tuple(f"FloorPlan{n}" for r in CATEGORY_RANGES.values() for n in r)


#: Prefix of the extra procedural training rooms, an extension beyond the paper's 100 train rooms:
#: ``Extra-<category>-<k>`` (k = 1, 2, ...). They are never val/test rooms.
EXTRA_PREFIX = "Extra-"


def extra_room_id(category: str, k: int) -> str:
    """Id of the k-th extra procedural training room of a category ("Extra-kitchen-3")."""
    if category not in CATEGORY_RANGES or int(k) < 1:
        raise ValueError(f"need a category of {tuple(CATEGORY_RANGES)} and k >= 1, got {category!r}, {k!r}")
    return f"{EXTRA_PREFIX}{category}-{int(k)}"


def room_category(room_id: str) -> str:
    """Category of an AI2-THOR iTHOR id (or of an extra room id); ValueError listing the valid ids."""
    if isinstance(room_id, str) and room_id.startswith("FloorPlan") and room_id[9:].isdigit():
        number = int(room_id[9:])
        for category, numbers in CATEGORY_RANGES.items():
            if number in numbers and str(number) == room_id[9:]:
                return category
    if isinstance(room_id, str) and room_id.startswith(EXTRA_PREFIX):
        category, _, k = room_id[len(EXTRA_PREFIX):].rpartition("-")
        if category in CATEGORY_RANGES and k.isdigit() and int(k) >= 1 and str(int(k)) == k:
            return category
    raise ValueError(
        f"unknown room id {room_id!r}: valid ids are FloorPlan1..FloorPlan30 (kitchens), "
        "FloorPlan201..FloorPlan230 (living rooms), FloorPlan301..FloorPlan330 (bedrooms) and "
        "FloorPlan401..FloorPlan430 (bathrooms), and the extra training rooms Extra-<category>-<k>"
    )


def room_split(room_id: str) -> str:
    """``"train"`` for the first 25 rooms of a category (and every extra room), ``"valtest"`` for
    the last 5 (the paper's split)."""
    category = room_category(room_id)  # ValueError for unknown ids
    if room_id.startswith(EXTRA_PREFIX):
        return "train"
    first = CATEGORY_RANGES[category].start
    return "train" if int(room_id[len("FloorPlan"):]) - first < NUM_TRAIN_PER_CATEGORY else "valtest"


def rooms_of(split: str, categories=None, per_category: int | None = None, extra_per_category: int = 0
             ) -> tuple[str, ...]:
    """Room ids of a split, category by category in id order.

    Args:
        split: ``"train"``, or ``"valtest"`` (also accepted as ``"val"`` or ``"test"``, which use
            the same rooms and differ only in their start points).
        categories: iterable of category names (default all four).
        per_category: keep only the first n rooms of each category (small presets).
        extra_per_category: add this many extra procedural rooms per category (train only).
    """
    if split in ("val", "test"):
        split = "valtest"
    if split not in ("train", "valtest"):
        raise ValueError(f"split must be 'train', 'valtest', 'val' or 'test'; got {split!r}")
    categories = tuple(CATEGORY_RANGES) if categories is None else tuple(categories)
    out = []
    for category in categories:
        if category not in CATEGORY_RANGES:
            raise ValueError(f"unknown category {category!r}; expected one of {tuple(CATEGORY_RANGES)}")
        ids = [r for r in (f"FloorPlan{n}" for n in CATEGORY_RANGES[category]) if room_split(r) == split]
        out.extend(ids if per_category is None else ids[:per_category])
        if split == "train":
            out.extend(extra_room_id(category, k) for k in range(1, extra_per_category + 1))
    return tuple(out)

@dataclass(frozen=True, eq=False)
class Room:
    """A furnished room made of axis-aligned boxes.

    Attributes:
        room_id: AI2-THOR id such as ``"FloorPlan201"``.
        category: ``"kitchen"``, ``"living_room"``, ``"bedroom"`` or ``"bathroom"``.
        width, depth, height: extent of the floor in x and z and the ceiling height, metres.
        boxes: float32 (K, 2, 3), min and max corner (x, y, z) of every box a ray can hit.
        box_class: int64 (K,), class id into :data:`esd_lib.sim.CLASS_NAMES`.
        box_instance: int64 (K,), instance id; all parts of one object share it.
        box_color: float32 (K, 3), albedo in [0, 1] (class colour with per-room variation).
        box_texture: int64 (K,), texture id (see :mod:`esd_lib.sim.classes`).
        instance_class: int64 (I,), class id of every instance id.
        seed: the seed the generator used.
    """

    room_id: str
    category: str
    width: float
    depth: float
    height: float
    boxes: np.ndarray
    box_class: np.ndarray
    box_instance: np.ndarray
    box_color: np.ndarray
    box_texture: np.ndarray
    instance_class: np.ndarray
    seed: int = 0

    # The floor grid below is a pure function of the room (it is immutable), computed on first use
    # and kept as long as the room; tables of later stages (navigation, the renderer's tensors)
    # live in bounded caches of those stages, not on the room.

    @property
    def num_instances(self) -> int:
        return len(self.instance_class)

    def occupancy_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Free grid points: returns (xs (NX,), zs (NZ,), free bool (NX, NZ)).

        A point is free when a disc of radius :data:`AGENT_RADIUS` around it stays inside the
        walls and clear of every box that blocks the agent (above the floor, below its height).
        """
        return self._occupancy

    @cached_property
    def _occupancy(self):
        xs = np.arange(1, int(round(self.width / GRID_STEP))) * GRID_STEP
        zs = np.arange(1, int(round(self.depth / GRID_STEP))) * GRID_STEP
        px, pz = np.meshgrid(xs, zs, indexing="ij")
        free = (px >= AGENT_RADIUS) & (px <= self.width - AGENT_RADIUS)
        free &= (pz >= AGENT_RADIUS) & (pz <= self.depth - AGENT_RADIUS)
        structure = {CLASS_ID[n] for n in ("Floor", "Ceiling", "Wall")}
        for box, cls in zip(self.boxes, self.box_class):
            if int(cls) in structure or box[0, 1] > AGENT_HEIGHT or box[1, 1] <= 0.02:
                continue
            # distance from the point to the box's footprint rectangle
            dx = np.maximum(np.maximum(box[0, 0] - px, px - box[1, 0]), 0.0)
            dz = np.maximum(np.maximum(box[0, 2] - pz, pz - box[1, 2]), 0.0)
            free &= dx * dx + dz * dz >= AGENT_RADIUS**2
        return xs, zs, free

    def reachable_positions(self) -> np.ndarray:
        """(P, 2) float32 array of reachable (x, z) grid points, row-major in (x, z).

        As AI2-THOR's GetReachablePositions, this is the connected free area: the largest
        4-connected component of free grid points, so every position can reach every other.
        """
        return self._reachable

    @cached_property
    def _reachable(self) -> np.ndarray:
        xs, zs, free = self.occupancy_grid()
        labels, count = ndimage.label(free)  # 4-connectivity by default
        if count == 0:
            raise RuntimeError(f"{self.room_id}: no free floor")
        sizes = ndimage.sum(free, labels, index=np.arange(1, count + 1))
        keep = labels == (1 + int(np.argmax(sizes)))
        ix, iz = np.nonzero(keep)
        return np.stack([xs[ix], zs[iz]], axis=1).astype(np.float32)

    def position_index(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Index into :meth:`reachable_positions` of each (x, z); -1 where not reachable."""
        table = self._position_table
        ix = np.rint(np.asarray(x, dtype=np.float64) / GRID_STEP).astype(np.int64)
        iz = np.rint(np.asarray(z, dtype=np.float64) / GRID_STEP).astype(np.int64)
        inside = (ix >= 0) & (ix < table.shape[0]) & (iz >= 0) & (iz < table.shape[1])
        out = np.full(ix.shape, -1, dtype=np.int64)
        out[inside] = table[ix[inside], iz[inside]]
        return out

    @cached_property
    def _position_table(self) -> np.ndarray:
        nx = int(round(self.width / GRID_STEP)) + 1
        nz = int(round(self.depth / GRID_STEP)) + 1
        table = np.full((nx, nz), -1, dtype=np.int64)
        pos = self.reachable_positions()
        ij = np.rint(pos / GRID_STEP).astype(np.int64)
        table[ij[:, 0], ij[:, 1]] = np.arange(len(pos))
        return table

    def all_viewpoints(self) -> np.ndarray:
        """(P * 8, 3) float32 viewpoints (x, z, heading), index ``p * 8 + h``."""
        pos = self.reachable_positions()
        headings = np.arange(NUM_HEADINGS, dtype=np.float32) * ROTATION_STEP
        out = np.empty((len(pos), NUM_HEADINGS, 3), dtype=np.float32)
        out[:, :, :2] = pos[:, None, :]
        out[:, :, 2] = headings[None, :]
        return out.reshape(-1, 3)


def check_viewpoints(room: Room, viewpoints) -> np.ndarray:
    """Validate viewpoints (x, z, heading) against a room; returns them as float32 (V, 3).

    Raises ValueError naming the first bad viewpoint: off the 0.25 m grid, not a reachable
    position of the room, or a heading that is not a multiple of 45 degrees.
    """
    vp = np.asarray(viewpoints, dtype=np.float64)
    if vp.ndim == 1:
        vp = vp[None]
    if vp.ndim != 2 or vp.shape[1] != 3:
        raise ValueError(f"viewpoints must have shape (V, 3) as (x, z, heading); got {vp.shape}")
    if not np.all(np.isfinite(vp)):
        raise ValueError("viewpoints contain NaN or infinity")
    off_grid = np.abs(vp[:, :2] / GRID_STEP - np.rint(vp[:, :2] / GRID_STEP)).max(axis=1) > 1e-4
    if off_grid.any():
        i = int(np.argmax(off_grid))
        raise ValueError(
            f"viewpoint {tuple(vp[i])} is off the {GRID_STEP} m grid of {room.room_id}"
        )
    bad_heading = np.abs(vp[:, 2] / ROTATION_STEP - np.rint(vp[:, 2] / ROTATION_STEP)) > 1e-4
    if bad_heading.any():
        i = int(np.argmax(bad_heading))
        raise ValueError(
            f"viewpoint {tuple(vp[i])}: heading {vp[i, 2]} is not a multiple of {ROTATION_STEP} degrees"
        )
    unreachable = room.position_index(vp[:, 0], vp[:, 1]) < 0
    if unreachable.any():
        i = int(np.argmax(unreachable))
        raise ValueError(
            f"viewpoint {tuple(vp[i])} is not a reachable position of {room.room_id} "
            f"(inside furniture, a wall, or outside the room)"
        )
    out = vp.astype(np.float32)
    out[:, 2] = np.mod(np.rint(vp[:, 2] / ROTATION_STEP) * ROTATION_STEP, 360.0)
    return out
