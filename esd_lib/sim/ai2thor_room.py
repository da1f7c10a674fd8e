"""An AI2-THOR scene as a kit room: grid-mapped reachable positions and an instance table.

Pure functions of what AI2-THOR reports (no simulator needed), used by
:mod:`esd_lib.sim.ai2thor_backend`:

* AI2-THOR's reachable positions lie on a 0.25 m lattice whose origin is wherever the scene
  puts it (x = -1.37, -1.12, ... is common). The kit's navigation wants grid points at
  non-negative multiples of 0.25 m, so a :class:`ThorRoom` keeps positions in a *local* frame,
  ``local = world - origin``, with ``origin`` chosen so the reachable lattice lands on multiples
  of 0.25 and the whole scene (its bounds) on non-negative coordinates. The exact world
  coordinates are kept for teleporting. Headings are AI2-THOR's rotation y unchanged (0 faces
  +z, 90 faces +x, the kit's convention too).
* Every object id of the scene (sim objects from ``metadata["objects"]`` and every name of
  ``color_to_object_id``, walls and door frames included, but not the objectType names that
  colour semantic segmentation) gets an instance index, sorted, so a room loaded twice has the
  same table whatever colours AI2-THOR draws; index 0 is "unknown colour". Types are mapped onto the
  kit's :data:`~esd_lib.sim.CLASS_NAMES` (see :func:`thor_class_id`).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import ndimage

from esd_lib.paper import GRID_STEP
from esd_lib.sim.classes import CLASS_COLORS, CLASS_ID, CLASS_TEXTURES
from esd_lib.sim.room import Room, room_category

#: AI2-THOR object types that are not kit classes but near-synonyms of one. Any other type
#: outside :data:`~esd_lib.sim.CLASS_NAMES` (Pen, Mug, RemoteControl, ...) maps to ``Void``
#: (id 0): the detector ignores it (Void is structural) and segmentation shows it black. The
#: real type is kept in :attr:`ThorRoom.object_types`.
THOR_ALIASES: dict[str, str] = {
    "BathtubBasin": "Bathtub", "SinkBasin": "Sink", "ShelvingUnit": "Shelf", "Blinds": "Curtains",
    "Footstool": "Ottoman", "HandTowel": "Towel", "Poster": "Painting", "Drawer": "Cabinet",
    "AppleSliced": "Apple",
}
# Names that are not sim objects (walls, door frames, "FP212:StandardDoorFrame1|..."): the
# first keyword found in the name, case-insensitively, gives the class.
_STRUCTURE_WORDS = (("ceiling", "Ceiling"), ("floor", "Floor"), ("wall", "Wall"),
                    ("window", "Window"), ("door", "Door"))
UNKNOWN = ""  # object id of instance 0: a colour that no name maps to


def thor_class_id(object_type: str) -> int:
    """Kit class id of an AI2-THOR objectType: the same name, an alias, else 0 (Void)."""
    name = THOR_ALIASES.get(object_type, object_type)
    return CLASS_ID.get(name, 0)


def name_class_id(name: str) -> int:
    """Class id of an object id that is not in ``metadata["objects"]``, e.g. "Wall|-1|0|-1.05".

    The part before "|" (and after any "FP212:" scene prefix) is tried as an objectType, then
    the structure keywords (ceiling, floor, wall, window, door); otherwise 0 (Void).
    """
    prefix = name.split("|")[0].split(":")[-1].strip()
    cls = thor_class_id(prefix)
    if cls:
        return cls
    low = name.lower()
    return next((CLASS_ID[c] for word, c in _STRUCTURE_WORDS if word in low), 0)


@dataclass(frozen=True, eq=False)
class ThorRoom(Room):
    """A :class:`Room` read from AI2-THOR: the pipeline's room interface without the geometry.

    Coordinates are local (see the module docstring). ``boxes`` are the objects' axis-aligned
    bounding boxes (for maps only, the scene is not ray cast); ``width`` x ``depth`` covers the
    scene's bounds. Extra attributes:

        origin: (2,) float64 world (x, z) of local (0, 0).
        positions: float32 (P, 2) local reachable (x, z), row-major in (x, z).
        world_positions: float64 (P, 3) AI2-THOR's own (x, y, z) of each position, y the agent's.
        object_ids: (I,) str, AI2-THOR id of each instance ("" for instance 0).
        object_types: (I,) str, AI2-THOR objectType (or the name's prefix for non-objects).
    """

    origin: tuple = (0.0, 0.0)
    positions: np.ndarray | None = None
    world_positions: np.ndarray | None = None
    object_ids: tuple = ()
    object_types: tuple = ()

    def reachable_positions(self) -> np.ndarray:
        return self.positions

    def occupancy_grid(self):
        """(xs, zs, free): the grid with the reachable positions free (AI2-THOR says no more)."""
        return self._positions_grid

    @cached_property
    def _positions_grid(self):
        xs = np.arange(int(round(self.width / GRID_STEP)) + 1) * GRID_STEP
        zs = np.arange(int(round(self.depth / GRID_STEP)) + 1) * GRID_STEP
        free = np.zeros((len(xs), len(zs)), dtype=bool)
        ij = np.rint(self.positions / GRID_STEP).astype(np.int64)
        free[ij[:, 0], ij[:, 1]] = True
        return xs, zs, free

    @cached_property
    def instance_index(self) -> dict[str, int]:
        """AI2-THOR object id -> instance index."""
        return {name: i for i, name in enumerate(self.object_ids)}

    def to_world(self, x, z) -> tuple[np.ndarray, np.ndarray]:
        """World (x, z) of local coordinates (arrays broadcast)."""
        return np.asarray(x, np.float64) + self.origin[0], np.asarray(z, np.float64) + self.origin[1]


def _vec(d: dict) -> np.ndarray:
    return np.array([d["x"], d["y"], d["z"]], dtype=np.float64)


def snap_positions(reachable: list[dict], tolerance: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """AI2-THOR positions -> (world (P, 3) float64, lattice indices (P, 2) int64 from the minimum).

    Positions more than ``tolerance`` metres off the 0.25 m lattice through the minimum x and z
    are dropped (with a warning), duplicates merged, and only the largest 4-connected component
    is kept, as for the procedural rooms, so every position can reach every other. Rows are
    sorted row-major in (x, z).
    """
    if not reachable:
        raise ValueError("AI2-THOR returned no reachable positions")
    xyz = np.stack([_vec(p) for p in reachable])
    xz = xyz[:, [0, 2]]
    k = (xz - xz.min(axis=0)) / GRID_STEP
    ij = np.rint(k).astype(np.int64)
    on_grid = np.abs(k - ij).max(axis=1) * GRID_STEP <= tolerance
    if not on_grid.all():
        warnings.warn(f"dropping {int((~on_grid).sum())} of {len(xyz)} reachable positions that are "
                      f"off the {GRID_STEP} m grid by more than {tolerance} m", stacklevel=3)
    xyz, ij = xyz[on_grid], ij[on_grid]
    ij, first = np.unique(ij, axis=0, return_index=True)  # sorted row-major, duplicates merged
    xyz = xyz[first]
    ij -= ij.min(axis=0)
    grid = np.zeros(ij.max(axis=0) + 1, dtype=bool)
    grid[ij[:, 0], ij[:, 1]] = True
    labels, count = ndimage.label(grid)  # 4-connectivity
    sizes = ndimage.sum(grid, labels, index=np.arange(1, count + 1))
    keep = labels[ij[:, 0], ij[:, 1]] == 1 + int(np.argmax(sizes))
    if not keep.all():
        warnings.warn(f"keeping the largest connected area: {int(keep.sum())} of {len(ij)} positions",
                      stacklevel=3)
    return xyz[keep], ij[keep]


def thor_room(room_id: str, info: dict, tolerance: float = 0.01) -> ThorRoom:
    """Build a :class:`ThorRoom` from a scene description.

    Args:
        info: ``reachable`` (list of dicts x, y, z from GetReachablePositions), ``objects``
            (list of dicts with objectId, objectType and optionally axisAlignedBoundingBox
            {center, size}), ``names`` (every object id of ``color_to_object_id``) and optionally
            ``bounds`` (``metadata["sceneBounds"]``: center, size).
    """
    world, ij = snap_positions(info["reachable"], tolerance)
    bounds = info.get("bounds")
    # world (x, z) of lattice index (0, 0), averaged over all positions to cancel float noise
    lattice_min = (world[:, [0, 2]] - ij * GRID_STEP).mean(axis=0)
    if bounds:
        lo = _vec(bounds["center"]) - _vec(bounds["size"]) / 2
        hi = _vec(bounds["center"]) + _vec(bounds["size"]) / 2
        # whole cells between the scene's edge and the first lattice line, at least one
        margin = np.maximum(1, np.ceil((lattice_min - lo[[0, 2]]) / GRID_STEP - 1e-6)).astype(np.int64)
        floor_y, height = lo[1], float(hi[1] - lo[1])
    else:
        margin, floor_y, height, hi = np.array([1, 1]), 0.0, 3.0, None
    origin = lattice_min - margin * GRID_STEP
    local_ij = ij + margin
    extent = (local_ij.max(axis=0) + 1) * GRID_STEP  # one cell beyond the last position
    if hi is not None:
        extent = np.maximum(extent, hi[[0, 2]] - origin)
    width, depth = (math.ceil(e / GRID_STEP - 1e-6) * GRID_STEP for e in extent)

    types = {o["objectId"]: o["objectType"] for o in info["objects"]}
    # a colour name equal to an objectType is that type's semantic-segmentation colour, no instance
    names = {n for n in info.get("names", ()) if n not in set(types.values())}
    ids = (UNKNOWN,) + tuple(sorted((set(types) | names) - {UNKNOWN}))
    classes = [0] + [thor_class_id(types[n]) if n in types else name_class_id(n) for n in ids[1:]]
    obj_types = ("",) + tuple(types.get(n, n.split("|")[0].split(":")[-1].strip()) for n in ids[1:])

    box_rows, box_inst = [], []
    index = {n: i for i, n in enumerate(ids)}
    for o in info["objects"]:
        aabb = o.get("axisAlignedBoundingBox")
        if not aabb or "center" not in aabb:
            continue
        c, s = _vec(aabb["center"]), _vec(aabb["size"])
        shift = np.array([origin[0], floor_y, origin[1]])
        box_rows.append(np.stack([c - s / 2 - shift, c + s / 2 - shift]))
        box_inst.append(index[o["objectId"]])
    box_inst = np.asarray(box_inst, dtype=np.int64)
    box_class = np.asarray(classes, dtype=np.int64)[box_inst]
    category = room_category(room_id) if _is_ithor(room_id) else "unknown"
    return ThorRoom(
        room_id=room_id, category=category, width=float(width), depth=float(depth), height=height,
        boxes=np.asarray(box_rows, dtype=np.float32).reshape(-1, 2, 3), box_class=box_class,
        box_instance=box_inst, box_color=CLASS_COLORS[box_class], box_texture=CLASS_TEXTURES[box_class],
        instance_class=np.asarray(classes, dtype=np.int64),
        origin=(float(origin[0]), float(origin[1])),
        positions=(local_ij * GRID_STEP).astype(np.float32), world_positions=world,
        object_ids=ids, object_types=obj_types,
    )


def _is_ithor(room_id: str) -> bool:
    try:
        room_category(room_id)
        return True
    except ValueError:
        return False
