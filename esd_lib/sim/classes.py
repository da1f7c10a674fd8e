"""Object classes of the procedural rooms, named with AI2-THOR's object-type vocabulary.

Each class has a base colour (linear RGB in [0, 1], varied per room by the generator) and a
procedural texture id used by the renderer. Class id 0 is ``Void`` (a ray that hits nothing;
it cannot happen inside a closed room, but keeps the id space honest).

Structural classes (floor, walls, ceiling and the things set into walls) are not "objects" for
the detector of the paper's score; see :data:`STRUCTURAL`.
"""
from __future__ import annotations

import colorsys

import numpy as np

# Texture ids understood by the renderer.
PLAIN, WOOD, TILES, FABRIC, GLASS, METAL, PLASTER = range(7)

# (AI2-THOR type name, base colour RGB 0..1, texture id)
_CLASS_TABLE: tuple[tuple[str, tuple[float, float, float], int], ...] = (
    ("Void", (0.0, 0.0, 0.0), PLAIN),
    # structure
    ("Floor", (0.55, 0.42, 0.30), WOOD),
    ("Wall", (0.86, 0.84, 0.80), PLASTER),
    ("Ceiling", (0.95, 0.95, 0.93), PLAIN),
    ("Window", (0.62, 0.80, 0.95), GLASS),
    ("Door", (0.50, 0.33, 0.20), WOOD),
    ("Painting", (0.80, 0.45, 0.25), PLAIN),
    ("Mirror", (0.78, 0.86, 0.90), GLASS),
    ("Curtains", (0.60, 0.22, 0.25), FABRIC),
    ("LightSwitch", (0.92, 0.92, 0.90), PLAIN),
    # kitchen
    ("CounterTop", (0.72, 0.70, 0.66), TILES),
    ("Cabinet", (0.62, 0.47, 0.32), WOOD),
    ("Fridge", (0.88, 0.89, 0.90), METAL),
    ("StoveBurner", (0.15, 0.15, 0.16), METAL),
    ("Oven", (0.30, 0.30, 0.32), METAL),
    ("Sink", (0.80, 0.82, 0.85), METAL),
    ("Microwave", (0.20, 0.20, 0.22), METAL),
    ("Toaster", (0.75, 0.20, 0.18), METAL),
    ("CoffeeMachine", (0.12, 0.12, 0.12), PLAIN),
    ("DiningTable", (0.58, 0.40, 0.24), WOOD),
    ("Chair", (0.45, 0.30, 0.18), WOOD),
    ("Stool", (0.35, 0.35, 0.38), METAL),
    ("GarbageCan", (0.30, 0.45, 0.35), PLAIN),
    ("Kettle", (0.70, 0.72, 0.75), METAL),
    ("Bowl", (0.90, 0.85, 0.70), PLAIN),
    ("Apple", (0.80, 0.10, 0.10), PLAIN),
    # living room
    ("Sofa", (0.30, 0.38, 0.55), FABRIC),
    ("ArmChair", (0.55, 0.30, 0.28), FABRIC),
    ("Television", (0.06, 0.06, 0.08), PLAIN),
    ("TVStand", (0.35, 0.25, 0.18), WOOD),
    ("CoffeeTable", (0.50, 0.34, 0.20), WOOD),
    ("SideTable", (0.55, 0.38, 0.22), WOOD),
    ("FloorLamp", (0.92, 0.85, 0.60), PLAIN),
    ("HousePlant", (0.20, 0.55, 0.22), FABRIC),
    ("Shelf", (0.60, 0.45, 0.30), WOOD),
    ("Ottoman", (0.45, 0.40, 0.30), FABRIC),
    ("Book", (0.25, 0.35, 0.65), PLAIN),
    ("Vase", (0.30, 0.50, 0.70), PLAIN),
    ("Laptop", (0.55, 0.56, 0.58), METAL),
    ("Pillow", (0.85, 0.80, 0.70), FABRIC),
    # bedroom
    ("Bed", (0.85, 0.85, 0.88), FABRIC),
    ("Dresser", (0.52, 0.36, 0.22), WOOD),
    ("Desk", (0.60, 0.44, 0.28), WOOD),
    ("DeskLamp", (0.90, 0.80, 0.45), METAL),
    ("AlarmClock", (0.85, 0.20, 0.20), PLAIN),
    # bathroom
    ("Toilet", (0.95, 0.95, 0.95), PLAIN),
    ("Bathtub", (0.93, 0.93, 0.92), PLAIN),
    ("ShowerCurtain", (0.55, 0.75, 0.80), FABRIC),
    ("Towel", (0.35, 0.60, 0.75), FABRIC),
    ("ToiletPaper", (0.97, 0.97, 0.95), PLAIN),
    ("SoapBottle", (0.45, 0.75, 0.45), PLAIN),
)

CLASS_NAMES: tuple[str, ...] = tuple(row[0] for row in _CLASS_TABLE)
CLASS_ID: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}
CLASS_COLORS = np.array([row[1] for row in _CLASS_TABLE], dtype=np.float32)  # (C, 3)
CLASS_TEXTURES = np.array([row[2] for row in _CLASS_TABLE], dtype=np.int64)  # (C,)
NUM_CLASSES = len(CLASS_NAMES)

#: Classes of the room itself rather than of its furniture: the shell, the openings set into
#: walls, light switches and Void. Whether openings and the shell count as objects is a setting
#: of the score (``ScoreConfig.structural``).
STRUCTURAL = frozenset(
    CLASS_ID[n] for n in ("Void", "Floor", "Wall", "Ceiling", "Window", "Door", "LightSwitch")
)
#: The openings set into walls (doors and windows).
OPENINGS = frozenset(CLASS_ID[n] for n in ("Window", "Door"))
#: The room shell (walls, floor, ceiling).
SHELL = frozenset(CLASS_ID[n] for n in ("Wall", "Floor", "Ceiling"))
#: Never an object of any reading: nothing hit (Void) and light switches (a few pixels at most).
NEVER_OBJECTS = frozenset(CLASS_ID[n] for n in ("Void", "LightSwitch"))


def segmentation_palette(seed: int = 0) -> np.ndarray:
    """A fixed, well-separated uint8 colour per class id, shape (NUM_CLASSES, 3).

    Used to colourise class segmentation into the 3 extra input channels of the policy (the
    paper's Fig. "visual input"); fixed across rooms so a colour always means the same class.
    """
    rng = np.random.default_rng(seed)
    hues = (np.arange(NUM_CLASSES) * 0.618033988749895) % 1.0  # golden-ratio hues spread evenly
    sat = 0.55 + 0.4 * rng.random(NUM_CLASSES)
    val = 0.6 + 0.4 * rng.random(NUM_CLASSES)
    rgb = np.array([colorsys.hsv_to_rgb(h, s, v) for h, s, v in zip(hues, sat, val)])
    rgb[0] = 0.0
    return (rgb * 255).round().astype(np.uint8)
