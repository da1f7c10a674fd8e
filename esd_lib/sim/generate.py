"""Procedural AI2-THOR-style rooms: ``load_room("FloorPlan201")``.

Every iTHOR id gets a deterministic room of its category. The generator picks a floor size,
puts a door, furniture against the walls (counters, a fridge, a sofa facing a TV, a bed between
nightstands, a toilet, ...), free-standing groups (a dining set, a coffee table in front of the
sofa), then windows, paintings and mirrors on the wall spans left free. Many viewpoints then see
little but a wall, and a few see a rich scene, as in the real rooms.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

import esd_lib.sim.furniture as F
from esd_lib.paper import GRID_STEP
from esd_lib.sim.classes import CLASS_COLORS, CLASS_ID, CLASS_TEXTURES, METAL, TILES, WOOD
from esd_lib.sim.room import Room, room_category

GENERATOR_VERSION = 1  # bump whenever the rooms change; caches key on it

#: floor extent ranges (x, z) in metres per category, about those of iTHOR rooms
ROOM_SIZES = {
    "kitchen": ((3.5, 5.5), (3.5, 6.0)),
    "living_room": ((4.5, 7.0), (4.0, 6.5)),
    "bedroom": ((3.5, 5.0), (3.5, 5.0)),
    "bathroom": ((2.0, 3.0), (2.25, 3.5)),
}
WALL_TINTS = ((0.88, 0.86, 0.82), (0.80, 0.85, 0.88), (0.90, 0.86, 0.74), (0.84, 0.88, 0.80), (0.92, 0.90, 0.88))
FLOORS = {"kitchen": ((0.75, 0.72, 0.68), TILES), "living_room": ((0.55, 0.40, 0.27), WOOD),
          "bedroom": ((0.62, 0.46, 0.30), WOOD), "bathroom": ((0.82, 0.84, 0.86), TILES)}
VIVID = ("Sofa", "ArmChair", "Curtains", "Towel", "Ottoman", "Pillow", "GarbageCan", "Vase")
CLEARANCE = 0.05  # metres kept between footprints


@dataclass
class _Placed:
    item: F.Item
    x: float
    z: float
    facing: int  # degrees, the item's front direction (0 -> +z, 90 -> +x)
    wall: str | None


def _to_world(part_box, x, z, facing):
    """Local (u, y, v) box -> world min/max corners (2, 3); facing is a multiple of 90."""
    u0, y0, v0, u1, y1, v1 = part_box
    h = np.radians(facing)
    f = np.array([np.sin(h), np.cos(h)]).round()
    r = np.array([np.cos(h), -np.sin(h)]).round()
    pts = np.array([[x, z] + u * r + v * f for u in (u0, u1) for v in (v0, v1)])
    lo, hi = pts.min(0), pts.max(0)
    return np.array([[lo[0], y0, lo[1]], [hi[0], y1, hi[1]]])


def _footprint(item, x, z, facing):
    b = _to_world((-item.width / 2, 0, 0, item.width / 2, 0, item.depth), x, z, facing)
    return b[0, 0], b[0, 2], b[1, 0], b[1, 2]


class _Layout:
    """Collects placed items and checks footprints against walls, doors and each other."""

    def __init__(self, rng, width, depth):
        self.rng, self.width, self.depth = rng, width, depth
        self.placed: list[_Placed] = []
        self.rects: list[tuple] = []  # footprints (x0, z0, x1, z1) that nothing may overlap
        self.wall_spans: dict[str, list[tuple[float, float, float]]] = {w: [] for w in "SNWE"}

    def wall_length(self, wall):
        return self.width if wall in "SN" else self.depth

    def wall_origin(self, wall, t):
        return {"S": (t, 0.0, 0), "N": (t, self.depth, 180), "W": (0.0, t, 90), "E": (self.width, t, 270)}[wall]

    def fits(self, rect):
        x0, z0, x1, z1 = rect
        if x0 < -1e-6 or z0 < -1e-6 or x1 > self.width + 1e-6 or z1 > self.depth + 1e-6:
            return False
        return all(x0 >= b[2] + CLEARANCE or x1 <= b[0] - CLEARANCE or z0 >= b[3] + CLEARANCE or z1 <= b[1] - CLEARANCE
                   for b in self.rects)

    def put(self, item, x, z, facing, wall=None, block=True):
        rect = _footprint(item, x, z, facing)
        if block and not self.fits(rect):
            return False
        self.placed.append(_Placed(item, x, z, facing, wall))
        if block:
            self.rects.append(rect)
        if wall is not None:
            t = x if wall in "SN" else z
            self.wall_spans[wall].append((t - item.width / 2, t + item.width / 2, item.height))
        return True

    def on_wall(self, item, walls="SNWE", t=None, tries=40, block=True):
        """Put an item with its back against a random wall; returns (wall, t) or None."""
        for _ in range(tries):
            wall = walls[self.rng.integers(len(walls))]
            length = self.wall_length(wall)
            if length < item.width + 0.1:
                continue
            tt = t if t is not None else self.rng.uniform(item.width / 2 + 0.05, length - item.width / 2 - 0.05)
            x, z, facing = self.wall_origin(wall, tt)
            if self.put(item, x, z, facing, wall, block):
                return wall, tt
        return None

    def in_front(self, anchor: tuple, item, gap, facing_back=False):
        """Put ``item`` in front of a wall item placed at ``anchor`` = (wall, t, depth)."""
        wall, t, depth = anchor
        x, z, facing = self.wall_origin(wall, t)
        f = np.array([np.sin(np.radians(facing)), np.cos(np.radians(facing))]).round()
        x, z = np.array([x, z]) + f * (depth + gap)
        if facing_back:
            x, z = np.array([x, z]) + f * item.depth
            facing = (facing + 180) % 360
        return self.put(item, float(x), float(z), facing)

    def free_wall_span(self, wall, width, y0, tries=30):
        """A position t on ``wall`` where nothing taller than ``y0`` stands within ``width``."""
        length = self.wall_length(wall)
        for _ in range(tries):
            if length < width + 0.4:
                return None
            t = self.rng.uniform(width / 2 + 0.2, length - width / 2 - 0.2)
            if all(t + width / 2 <= a or t - width / 2 >= b or h <= y0 for a, b, h in self.wall_spans[wall]):
                return t
        return None


def _decor(kind, rng, width):
    """Things set into or hung on walls: windows, doors, paintings, mirrors."""
    it = F.Item(kind, width, 0.06)
    w = width / 2
    if kind == "Window":
        it.add("Window", -w, 0.9, 0.0, w, 2.1, 0.03, color=(0.93, 0.93, 0.9), texture=WOOD)
        it.add("Window", -w + 0.06, 0.96, 0.03, w - 0.06, 2.04, 0.04)
        it.add("Curtains", -w - 0.35, 0.75, 0.03, -w + 0.05, 2.3, 0.09, obj=1)
        it.add("Curtains", w - 0.05, 0.75, 0.03, w + 0.35, 2.3, 0.09, obj=1)
        it.width = width + 0.7
    elif kind == "Door":
        it.add("Door", -w - 0.06, 0.0, 0.0, w + 0.06, 2.12, 0.02, shade=0.8)
        it.add("Door", -w, 0.0, 0.02, w, 2.05, 0.05)
        it.add("Door", w - 0.14, 0.95, 0.05, w - 0.06, 1.0, 0.09, color=(0.8, 0.78, 0.7), texture=METAL)
        it.add("LightSwitch", w + 0.15, 1.2, 0.0, w + 0.23, 1.32, 0.02, obj=1)
        it.width = width + 0.5
    elif kind == "Painting":
        it.add("Painting", -w, 1.2, 0.0, w, 1.2 + width * 0.7, 0.03, color=(0.25, 0.18, 0.12), texture=WOOD)
        for _ in range(3):
            a, b = sorted(rng.uniform(-w + 0.05, w - 0.05, 2))
            c, d = sorted(rng.uniform(1.25, 1.15 + width * 0.7, 2))
            it.add("Painting", a, c, 0.03, b, d, 0.035 + 0.002 * _, color=tuple(rng.uniform(0.1, 0.95, 3)))
    elif kind == "Mirror":
        it.add("Mirror", -w, 1.15, 0.0, w, 1.95, 0.03)
        it.add("Mirror", -w - 0.03, 1.12, 0.0, w + 0.03, 1.98, 0.02, color=(0.6, 0.6, 0.62), texture=METAL)
    return it.finish()


def _furnish_kitchen(lay, rng):
    spot = None
    for wall in rng.permutation(list("SNWE")):  # every kitchen has its main counter
        run = F.counter_run(rng, min(lay.wall_length(wall) - 1.0, rng.uniform(2.0, 3.4)))
        spot = lay.on_wall(run, walls=wall)
        if spot:
            break
    if spot:
        lay.on_wall(F.upper_cabinets(run.width), walls=spot[0], t=spot[1], block=False)
    if rng.random() < 0.6:
        lay.on_wall(F.counter_run(rng, rng.uniform(1.2, 2.0), with_sink=False, with_stove=spot is None))
    lay.on_wall(F.fridge(rng))
    if rng.random() < 0.75:
        _dining_set(lay, rng, rng.uniform(1.0, 1.5), rng.uniform(0.75, 0.9), 0.75)
    lay.on_wall(F.garbage_can())
    if rng.random() < 0.4:
        lay.on_wall(F.house_plant(rng))


def _dining_set(lay, rng, w, d, h):
    """A table somewhere in the open floor with chairs on its long sides, facing it."""
    tab = F.table("DiningTable", w, d, h)
    for _ in range(30):
        x = rng.uniform(w / 2 + 0.9, lay.width - w / 2 - 0.9) if lay.width > w + 1.8 else None
        z = rng.uniform(0.9, lay.depth - d - 0.9) if lay.depth > d + 1.8 else None
        if x is None or z is None or not lay.put(tab, x, z, 0):
            continue
        for side in (-1, 1):
            for k in range(1 if w < 1.2 else 2):
                cu = x + (k - (0.5 if w >= 1.2 else 0)) * 0.55
                if side < 0:  # chair south of the table, back to the south, facing +z
                    lay.put(F.chair(), cu, z - 0.6, 0)
                else:
                    lay.put(F.chair(), cu, z + d + 0.6, 180)
        return True
    return False


def _furnish_living_room(lay, rng):
    sofa = F.sofa(rng, rng.uniform(1.6, 2.3))
    spot = lay.on_wall(sofa)
    if spot:
        lay.in_front((spot[0], spot[1], sofa.depth), F.table("CoffeeTable", rng.uniform(0.9, 1.2), 0.55, 0.42), 0.4)
        opposite = {"S": "N", "N": "S", "W": "E", "E": "W"}[spot[0]]
        lay.on_wall(F.tv_set(rng, rng.uniform(1.2, 1.7)), walls=opposite)
    else:
        lay.on_wall(F.tv_set(rng, rng.uniform(1.2, 1.7)))
    for _ in range(rng.integers(1, 3)):
        lay.on_wall(F.sofa(rng, 0.85, cls="ArmChair", d=0.8))
    lay.on_wall(F.floor_lamp())
    lay.on_wall(F.table("SideTable", 0.5, 0.5, 0.6))
    for _ in range(rng.integers(1, 3)):
        lay.on_wall(F.house_plant(rng))
    if rng.random() < 0.6:
        lay.on_wall(F.shelf(rng, rng.uniform(0.8, 1.2)))


def _furnish_bedroom(lay, rng):
    bed = F.bed(rng, rng.choice([1.0, 1.4, 1.6]))
    spot = lay.on_wall(bed)
    if spot:
        wall, t = spot
        for s in (-1, 1):
            lay.on_wall(F.nightstand(rng), walls=wall, t=t + s * (bed.width / 2 + 0.3), tries=1)
    lay.on_wall(F.dresser(rng, rng.uniform(0.9, 1.4)))
    lay.on_wall(F.desk(rng, rng.uniform(1.0, 1.4)))
    if rng.random() < 0.5:
        lay.on_wall(F.house_plant(rng))
    if rng.random() < 0.4:
        lay.on_wall(F.shelf(rng, rng.uniform(0.7, 1.0)))


def _furnish_bathroom(lay, rng):
    lay.on_wall(F.bathtub(rng, w=min(1.7, max(lay.width, lay.depth) - 0.3)))
    lay.on_wall(F.toilet())
    spot = lay.on_wall(F.vanity(rng, rng.uniform(0.6, 0.9)))
    if spot:
        lay.on_wall(_decor("Mirror", rng, 0.6), walls=spot[0], t=spot[1], block=False)
    lay.on_wall(F.towel(rng))
    lay.on_wall(F.garbage_can())


FURNISH = {"kitchen": _furnish_kitchen, "living_room": _furnish_living_room,
           "bedroom": _furnish_bedroom, "bathroom": _furnish_bathroom}


def _snap(rng, lo, hi):
    return float(np.round(rng.uniform(lo, hi) / GRID_STEP) * GRID_STEP)


def _generate(room_id: str, category: str, seed: int) -> Room:
    rng = np.random.default_rng(seed)
    (w0, w1), (d0, d1) = ROOM_SIZES[category]
    width, depth, height = _snap(rng, w0, w1), _snap(rng, d0, d1), float(rng.uniform(2.5, 3.0))
    lay = _Layout(rng, width, depth)
    door = _decor("Door", rng, 0.9)
    spot = lay.on_wall(door, block=False)
    if spot:  # keep the floor in front of the door free
        keep = F.Item("keepout", 1.1, 0.9, [F.Part("Void", (0, 0, 0, 0, 0, 0))])
        x, z, facing = lay.wall_origin(*spot)
        lay.rects.append(_footprint(keep, x, z, facing))
    FURNISH[category](lay, rng)
    for _ in range(rng.integers(1, 3) if category != "bathroom" else rng.integers(0, 2)):
        wall = "SNWE"[rng.integers(4)]
        t = lay.free_wall_span(wall, 2.0, 0.9)
        if t is not None:
            lay.on_wall(_decor("Window", rng, rng.uniform(0.8, 1.3)), walls=wall, t=t, block=False)
    for _ in range(rng.integers(1, 4) if category in ("living_room", "bedroom") else rng.integers(0, 2)):
        wall = "SNWE"[rng.integers(4)]
        size = rng.uniform(0.5, 1.0)
        t = lay.free_wall_span(wall, size, 1.15)
        if t is not None:
            lay.on_wall(_decor("Painting", rng, size), walls=wall, t=t, block=False)
    return _assemble(room_id, category, seed, rng, width, depth, height, lay.placed)


def _assemble(room_id, category, seed, rng, width, depth, height, placed) -> Room:
    """Turn the shell and placed items into the Room's box arrays, colouring each object."""
    boxes, cls, inst, color, tex, inst_cls = [], [], [], [], [], []

    def new_instance(name, base):
        inst_cls.append(CLASS_ID[name])
        if base is None:
            base = CLASS_COLORS[CLASS_ID[name]]
            if name in VIVID:
                base = rng.uniform(0.15, 0.85, 3)
            base = np.clip(base * rng.uniform(0.85, 1.15) + rng.normal(0, 0.03, 3), 0, 1)
        return len(inst_cls) - 1, np.asarray(base, dtype=np.float32)

    def add(box, name, instance, rgb, texture=None):
        boxes.append(box)
        cls.append(CLASS_ID[name])
        inst.append(instance)
        color.append(np.clip(rgb, 0, 1))
        tex.append(CLASS_TEXTURES[CLASS_ID[name]] if texture is None else texture)

    t, wall_rgb = 0.1, np.array(WALL_TINTS[rng.integers(len(WALL_TINTS))])
    floor_rgb, floor_tex = FLOORS[category]
    i, c = new_instance("Floor", np.array(floor_rgb) * rng.uniform(0.85, 1.1))
    add([[0, -t, 0], [width, 0, depth]], "Floor", i, c, floor_tex)
    i, c = new_instance("Ceiling", None)
    add([[0, height, 0], [width, height + t, depth]], "Ceiling", i, c)
    for lo, hi in (([-t, 0, -t], [width + t, height, 0]), ([-t, 0, depth], [width + t, height, depth + t]),
                   ([-t, 0, 0], [0, height, depth]), ([width, 0, 0], [width + t, height, depth])):
        i, c = new_instance("Wall", wall_rgb)
        add([lo, hi], "Wall", i, c)
    for p in placed:
        objects = {}
        for part in p.item.parts:
            if part.obj not in objects:
                objects[part.obj] = new_instance(part.cls, None)
            i, c = objects[part.obj]
            rgb = np.asarray(part.color, dtype=np.float32) if part.color is not None else c * part.shade
            add(_to_world(part.box, p.x, p.z, p.facing), part.cls, i, rgb, part.texture)
    return Room(
        room_id=room_id, category=category, width=width, depth=depth, height=height,
        boxes=np.asarray(boxes, dtype=np.float32), box_class=np.asarray(cls, dtype=np.int64),
        box_instance=np.asarray(inst, dtype=np.int64), box_color=np.asarray(color, dtype=np.float32),
        box_texture=np.asarray(tex, dtype=np.int64), instance_class=np.asarray(inst_cls, dtype=np.int64),
        seed=seed,
    )


@lru_cache(maxsize=256)  # a room is its boxes and floor grid (kilobytes): every room of the kit fits
def load_room(room_id: str) -> Room:
    """The deterministic procedural room of an AI2-THOR iTHOR id.

    Raises ValueError for an id outside FloorPlan1-30, 201-230, 301-330, 401-430. The same id
    always gives the same room (the seed is derived from the id and :data:`GENERATOR_VERSION`).
    Layouts whose free floor is too small or split are redrawn with the next seed.
    """
    category = room_category(room_id)
    base = zlib.crc32(f"{room_id}/v{GENERATOR_VERSION}".encode())
    for attempt in range(50):
        room = _generate(room_id, category, base + attempt)
        _, _, free = room.occupancy_grid()
        reach = len(room.reachable_positions())
        if reach >= 12 and reach >= 0.8 * free.sum():
            return room
    raise RuntimeError(f"could not lay out {room_id}")  # pragma: no cover
