"""Ground-truth reference captions of rendered views, in COCO style.

The kit's captioner (Show and Tell) needs captions of what a view really shows, to train on
and to be evaluated against. They are written from the segmentation: the most salient objects
(pixel area, weighted towards the centre of the frame) are named with COCO-style words, which
differ from the detector's AI2-THOR labels on purpose (Sofa -> "couch", Television -> "tv"), as
between a real detector and a real captioner. Three kinds of view get three kinds of caption:

* **rich** views: 1-3 objects named, often with the room, e.g. "a living room with a couch
  and a tv", "a blue couch and a coffee table in a living room", "chairs around a dining table";
* **wall** views (mostly wall, floor or things hung on walls): "a white wall", "a close up of a
  wall", "a window in a white wall", "a wall with a picture on it";
* **close-ups** of one object: "a close up of a refrigerator".

Captions are lower case without a final period, and keep to nouns of the lexicon of
:mod:`esd_lib.text`, so :func:`esd_lib.text.caption_nouns` parses them.
"""
from __future__ import annotations

import colorsys
import zlib
from dataclasses import dataclass, field

import numpy as np

from esd_lib.scoring.detector import view_stats
from esd_lib.sim import CLASS_ID, CLASS_NAMES

#: COCO-style names of each class, most usual first (singular; plurals are made by rule).
COCO_NAMES: dict[str, tuple[str, ...]] = {
    "Painting": ("picture", "painting"), "Mirror": ("mirror",), "Curtains": ("curtains",),
    "CounterTop": ("counter", "countertop"), "Cabinet": ("cabinet", "cupboard"),
    "Fridge": ("refrigerator", "fridge"), "StoveBurner": ("stove", "stovetop"),
    "Oven": ("oven",), "Sink": ("sink",), "Microwave": ("microwave",),
    "Toaster": ("toaster",), "CoffeeMachine": ("coffee maker", "coffee machine"),
    "DiningTable": ("dining table", "table"), "Chair": ("chair",), "Stool": ("stool",),
    "GarbageCan": ("trash can", "garbage can"), "Kettle": ("kettle",), "Bowl": ("bowl",),
    "Apple": ("apple",), "Sofa": ("couch", "sofa"), "ArmChair": ("armchair", "chair"),
    "Television": ("tv", "television"), "TVStand": ("tv stand",),
    "CoffeeTable": ("coffee table",), "SideTable": ("side table", "end table"),
    "FloorLamp": ("lamp", "floor lamp"), "HousePlant": ("potted plant", "plant"),
    "Shelf": ("shelf", "bookshelf"), "Ottoman": ("ottoman",), "Book": ("books",),
    "Vase": ("vase",), "Laptop": ("laptop",), "Pillow": ("pillow",), "Bed": ("bed",),
    "Dresser": ("dresser",), "Desk": ("desk",), "DeskLamp": ("lamp", "desk lamp"),
    "AlarmClock": ("clock", "alarm clock"), "Toilet": ("toilet",),
    "Bathtub": ("bathtub", "tub"), "ShowerCurtain": ("shower curtain",),
    "Towel": ("towel",), "ToiletPaper": ("toilet paper",), "SoapBottle": ("soap", "soap bottle"),
    "Window": ("window",), "Door": ("door",), "Wall": ("wall",), "Floor": ("floor",),
}

#: Names that depend on the room: a side table by a bed is a nightstand.
CATEGORY_NAMES: dict[str, dict[str, tuple[str, ...]]] = {
    "bedroom": {"SideTable": ("nightstand", "night stand")},
    "kitchen": {"DiningTable": ("kitchen table", "dining table", "table")},
}

#: How captions name each room category.
SCENE_WORDS: dict[str, str] = {
    "kitchen": "kitchen", "living_room": "living room", "bedroom": "bedroom",
    "bathroom": "bathroom",
}

#: Names already plural ("books", "curtains"): never take an article or a numeral.
PLURAL_NAMES = frozenset({"books", "curtains"})

#: Irregular plurals and ones the "+s" rule gets wrong ("tvs" is not parsed back to "tv").
_PLURALS = {"couch": "couches", "shelf": "shelves", "bookshelf": "bookshelves",
            "tv": "televisions", "glass": "glasses", "bench": "benches", "box": "boxes"}

#: Classes hung on or set into walls: a view of them and a wall is a "wall" view.
WALL_THINGS = frozenset({"Painting", "Mirror", "Curtains", "Window", "Door", "ShowerCurtain"})

#: Surfaces whose share of the image :func:`view_contents` reports.
SURFACES = ("Wall", "Floor", "Ceiling", "Window", "Door")

#: Classes whose colour is worth saying ("a blue couch"); others ("a black tv") are left plain.
COLOURED = frozenset({"Sofa", "ArmChair", "Chair", "Bed", "Ottoman", "Fridge", "Cabinet",
                      "Dresser", "Towel", "Pillow", "Wall", "Door", "Floor", "Bathtub",
                      "Stool", "GarbageCan", "Vase", "Toaster", "Kettle", "Bowl"})

MIN_INSTANCE_FRACTION = 0.004  # an instance smaller than this (~16 px at 64x64) is not counted
MIN_OBJECT_FRACTION = 0.012  # a class covering less of the image is not named
CLOSEUP_FRACTION = 0.45  # one object covering this much makes a close-up
SPARSE_FRACTION = 0.025  # objects covering less than this in all make a wall/floor view


@dataclass
class ViewObject:
    """One named class in a view (all its counted instances together)."""

    class_name: str
    """AI2-THOR type name."""
    pixel_fraction: float
    """Share of the image its instances cover."""
    bbox: tuple[float, float, float, float]
    """(x0, y0, x1, y1) pixels, x = column: the union of its instances' boxes."""
    count: int = 1
    """Instances of at least MIN_INSTANCE_FRACTION."""
    salience: float = 0.0
    """Pixel fraction weighted by closeness to the image centre: the sort key."""
    colour: str | None = None
    """Colour name of its pixels when rgb was given and the class is in COLOURED."""


@dataclass
class ViewContents:
    """What a view shows: objects by salience and the shares of the room's surfaces."""

    objects: list[ViewObject]
    """Non-structural classes covering at least MIN_OBJECT_FRACTION, most salient first."""
    surfaces: dict[str, float] = field(default_factory=dict)
    """Share of the image of each of SURFACES."""
    surface_colours: dict[str, str] = field(default_factory=dict)
    """Colour names of the wall and floor when rgb was given."""

    @property
    def object_fraction(self) -> float:
        """Share of the image covered by the named objects."""
        return sum(o.pixel_fraction for o in self.objects)


# ----------------------------------------------------------------------------- colours
#: The renderer's lighting dims albedo to about 0.55-0.6 of it (ambient + Lambert, distance
#: falloff); a person names the surface's colour, not its shading, so colours are brightened back.
EXPOSURE = 1.75


def colour_name(rgb) -> str:
    """A basic colour word for a rendered mean sRGB colour (3,) in 0..255 (see EXPOSURE)."""
    r, g, b = (min(float(c) * EXPOSURE / 255.0, 1.0) for c in rgb)
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    hue = h * 360.0
    if v < 0.25:
        return "black"
    if s < 0.2:
        return "white" if v > 0.6 else "gray"
    if hue < 15 or hue >= 340:
        if s > 0.45:
            return "red" if v > 0.4 else "brown"
        return "pink" if v > 0.55 else "brown"
    if hue < 45:  # orange hues: wood reads as brown, pale ones as beige
        return "beige" if s < 0.35 and v > 0.75 else "brown"
    if hue < 70:
        return "yellow" if v > 0.6 and s > 0.4 else "brown"
    if hue < 165:
        return "green"
    if hue < 260:
        return "blue"
    return "purple" if v < 0.6 or s > 0.5 else "pink"


# ----------------------------------------------------------------------------- contents
def _mean_colour(sums: np.ndarray) -> str | None:
    """Colour name of (r, g, b, count) sums (4,); None when no pixel was sampled."""
    return colour_name(sums[:3] / sums[3]) if sums[3] > 0 else None


def _contents_from_stats(pixels, boxes, instance_class, size, surface_pixels,
                         colour_sums=None, surface_sums=None) -> ViewContents:
    """ViewContents of one view from per-instance pixels (I,), boxes (I, 4) and sums."""
    total = float(size * size)
    frac = pixels / total
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2.0 - size / 2.0
    # centrality in [0.5, 1]: an object at the frame's centre counts double one in a corner
    dist = np.hypot(centre[:, 0], centre[:, 1]) / (size / np.sqrt(2.0))
    salience = frac * (1.0 - 0.5 * np.clip(dist, 0.0, 1.0))
    by_class: dict[int, list[int]] = {}
    for i in np.flatnonzero(frac >= MIN_INSTANCE_FRACTION):
        by_class.setdefault(int(instance_class[i]), []).append(int(i))
    objects = []
    for cls, members in by_class.items():
        f = float(frac[members].sum())
        if f < MIN_OBJECT_FRACTION:
            continue
        box = boxes[members]
        bbox = (float(box[:, 0].min()), float(box[:, 1].min()),
                float(box[:, 2].max()), float(box[:, 3].max()))
        name = CLASS_NAMES[cls]
        colour = None
        if colour_sums is not None and name in COLOURED:
            colour = _mean_colour(colour_sums[members].sum(0))
        objects.append(ViewObject(name, f, bbox, len(members), float(salience[members].sum()),
                                  colour))
    objects.sort(key=lambda o: (-o.salience, o.class_name))
    surfaces = {n: float(surface_pixels[CLASS_ID[n]]) / total for n in SURFACES}
    colours = {}
    if surface_sums is not None:
        for n in ("Wall", "Floor"):
            colour = _mean_colour(surface_sums[CLASS_ID[n]])
            if colour:
                colours[n] = colour
    return ViewContents(objects, surfaces, colours)


def _colour_sums(keys: np.ndarray, rgb: np.ndarray, slots: int) -> np.ndarray:
    """(slots, 4) sums of r, g, b and pixel counts per key; keys (N,), rgb (N, 3)."""
    cols = [np.bincount(keys, rgb[:, c], slots) for c in range(3)]
    return np.stack(cols + [np.bincount(keys, minlength=slots).astype(np.float64)], 1)


def _batch_contents(class_ids, instance_ids, instance_class, rgb=None,
                    chunk: int = 256) -> list[ViewContents]:
    """ViewContents of every view: class_ids, instance_ids (V, S, S), rgb (V, S, S, 3) or None."""
    instance_class = np.asarray(instance_class)
    num_i, size = len(instance_class), np.shape(class_ids)[-1]
    out = []
    for start in range(0, len(class_ids), chunk):
        cls = np.asarray(class_ids[start:start + chunk]).astype(np.int64)
        inst = np.asarray(instance_ids[start:start + chunk]).astype(np.int64)
        n = len(cls)
        pixels, boxes = view_stats(cls, inst, num_i)  # skips structural pixels, as objects need
        view = np.arange(n)[:, None, None]
        surf = np.bincount((view * 256 + cls).ravel(), minlength=n * 256).reshape(n, 256)
        obj_sums = surf_sums = [None] * n
        if rgb is not None:
            # a mean colour needs no full resolution: every other row and column is plenty
            sub = np.asarray(rgb[start:start + chunk])[:, ::2, ::2]
            sub = sub.reshape(-1, 3).astype(np.float64)
            sub_view = view[:, :, :1]
            obj_sums = _colour_sums((sub_view * num_i + inst[:, ::2, ::2]).ravel(), sub,
                                    n * num_i).reshape(n, num_i, 4)
            surf_sums = _colour_sums((sub_view * 256 + cls[:, ::2, ::2]).ravel(), sub,
                                     n * 256).reshape(n, 256, 4)
        out += [_contents_from_stats(pixels[v], boxes[v], instance_class, size, surf[v],
                                     obj_sums[v], surf_sums[v]) for v in range(n)]
    return out


def view_contents(class_ids, instance_ids, instance_class, rgb=None) -> ViewContents:
    """What one view shows.

    Args:
        class_ids, instance_ids: (S, S) segmentation of the view.
        instance_class: (I,) class id of each instance id.
        rgb: optional (S, S, 3) uint8 image; gives colour names.
    """
    return _batch_contents(np.asarray(class_ids)[None], np.asarray(instance_ids)[None],
                           np.asarray(instance_class),
                           None if rgb is None else np.asarray(rgb)[None])[0]


# ----------------------------------------------------------------------------- captions
def object_name(class_name: str, category: str | None, rng: np.random.Generator) -> str:
    """A COCO-style name of a class: the usual one mostly, a synonym sometimes."""
    names = CATEGORY_NAMES.get(category or "", {}).get(class_name) or COCO_NAMES[class_name]
    if len(names) == 1 or rng.random() < 0.6:
        return names[0]
    return names[int(rng.integers(1, len(names)))]


def plural(noun: str) -> str:
    """English plural of a (possibly multi-word) noun: the last word is inflected."""
    if noun in PLURAL_NAMES:
        return noun
    head, _, last = noun.rpartition(" ")
    if last in _PLURALS:
        word = _PLURALS[last]
    elif last.endswith(("s", "sh", "ch", "x")):
        word = last + "es"
    else:
        word = last + "s"
    return f"{head} {word}" if head else word


def with_article(phrase: str) -> str:
    """"a couch", "an armchair"; plural phrases stay bare."""
    if phrase.split()[-1] in PLURAL_NAMES:
        return phrase
    return ("an " if phrase[0] in "aeiou" else "a ") + phrase


_NUMERALS = {2: "two", 3: "three", 4: "four"}


def noun_phrase(obj: ViewObject, category: str | None, rng: np.random.Generator,
                colour_prob: float = 0.35) -> str:
    """"a couch", "a blue couch", "two chairs", "chairs", "books" for one ViewObject."""
    name = object_name(obj.class_name, category, rng)
    colour = obj.colour if obj.colour and rng.random() < colour_prob else None
    if obj.count > 1 and name not in PLURAL_NAMES:
        core = plural(name)
        if colour:
            core = f"{colour} {core}"
        if obj.count in _NUMERALS and rng.random() < 0.6:
            return f"{_NUMERALS[obj.count]} {core}"
        return core
    return with_article(f"{colour} {name}" if colour else name)


def view_kind(contents: ViewContents) -> str:
    """"closeup", "wall" or "rich" (see the module docstring)."""
    objs = contents.objects
    if objs and objs[0].pixel_fraction >= CLOSEUP_FRACTION:
        return "closeup"
    if not objs or contents.object_fraction < SPARSE_FRACTION:
        return "wall"
    if all(o.class_name in WALL_THINGS for o in objs) and contents.surfaces["Wall"] >= 0.4:
        return "wall"
    return "rich"


def reference_captions(contents: ViewContents, category: str, rng: np.random.Generator,
                       n: int = 5) -> list[str]:
    """``n`` reference captions of a view, varied in wording, deterministic given ``rng``.

    Args:
        contents: from :func:`view_contents`.
        category: room category ("kitchen", "living_room", "bedroom", "bathroom").
        rng: the view's generator (see :func:`references_for_views`).
        n: how many captions.
    """
    writer = {"closeup": _closeup_caption, "wall": _wall_caption, "rich": _rich_caption}
    make = writer[view_kind(contents)]
    scene = SCENE_WORDS[category]
    out: list[str] = []
    for _ in range(8 * n):  # a few retries buy variety; duplicates allowed if the view is dull
        caption = make(contents, category, scene, rng)
        if caption not in out:
            out.append(caption)
        if len(out) == n:
            return out
    return [out[i % len(out)] for i in range(n)] if n > 0 else []


# ----------------------------------------------------------------------------- templates
#: (thing, support, wording): "{a}" is the thing's phrase, "{b}" the support's. The generator
#: places these things on (or around) their supports, so the relation is true when both show.
RELATIONS: tuple[tuple[str, str, str], ...] = (
    ("Television", "TVStand", "{a} on {b}"), ("Laptop", "Desk", "{a} on {b}"),
    ("Book", "Shelf", "{a} on {b}"), ("Pillow", "Bed", "{b} with {a}"),
    ("Pillow", "Sofa", "{b} with {a}"), ("Chair", "DiningTable", "{a} around {b}"),
    ("DeskLamp", "SideTable", "{a} on {b}"), ("AlarmClock", "SideTable", "{a} on {b}"),
    ("Microwave", "CounterTop", "{a} on {b}"), ("Toaster", "CounterTop", "{a} on {b}"),
    ("CoffeeMachine", "CounterTop", "{a} on {b}"), ("Kettle", "CounterTop", "{a} on {b}"),
)
_ADJECTIVES = ("small", "clean", "nice", "modern", "cozy", "bright")


def _pick(rng: np.random.Generator, options):
    return options[int(rng.integers(len(options)))]


def _join(phrases: list[str]) -> str:
    """"a", "a and b", "a, b and c"."""
    return phrases[0] if len(phrases) == 1 else ", ".join(phrases[:-1]) + " and " + phrases[-1]


def _closeup_caption(contents, category, scene, rng) -> str:
    """"a close up of a refrigerator", "a white refrigerator in a kitchen", ..."""
    objs = contents.objects
    main = noun_phrase(objs[0], category, rng, colour_prob=0.5)
    forms = ["a close up of {m}", "{m} in a {s}", "a close up of {m} in a {s}", "{m}",
             "a large {n}" if objs[0].count == 1 else "{m}"]
    if len(objs) > 1 and objs[1].pixel_fraction >= 0.05:
        forms.append("{m} next to " + noun_phrase(objs[1], category, rng))
    name = object_name(objs[0].class_name, category, rng)
    return _pick(rng, forms).format(m=main, s=scene, n=name)


def _wall_things(contents: ViewContents) -> list[ViewObject]:
    """What a wall view can mention: every object, plus clearly visible windows and doors."""
    things = list(contents.objects)
    for name in ("Window", "Door"):  # set into the wall: surfaces, not objects
        if contents.surfaces.get(name, 0.0) >= 0.03:
            things.append(ViewObject(name, contents.surfaces[name], (0, 0, 0, 0),
                                     salience=contents.surfaces[name]))
    return sorted(things, key=lambda o: -o.salience)


def _wall_caption(contents, category, scene, rng) -> str:
    """"a white wall", "a window in a white wall", "a wall with a picture on it", ..."""
    wall = contents.surface_colours.get("Wall")
    wall_np = with_article(f"{wall} wall") if wall and rng.random() < 0.6 else "a wall"
    things = _wall_things(contents)
    if things and rng.random() < 0.85:
        thing = things[0]
        t = noun_phrase(thing, category, rng)
        if thing.class_name in ("Window", "Door"):
            forms = ["{w} with {t}", "{t} in {w}", "{t} in a {s}", "{w} with {t} in a {s}"]
        elif thing.class_name in WALL_THINGS:
            forms = ["{w} with {t}", "{t} on {w}", "{t} in a {s}", "{w} with {t} in a {s}"]
            if thing.class_name in ("Painting", "Mirror"):
                forms.append("a wall with {t} on it")
        else:  # a small object in front of a wall
            forms = ["{t} next to {w}", "{t} against {w}", "{w} and {t}", "{t} in a {s}"]
        return _pick(rng, forms).format(w=wall_np, t=t, s=scene)
    if contents.surfaces.get("Floor", 0.0) > max(0.5, contents.surfaces.get("Wall", 0.0)):
        floor = contents.surface_colours.get("Floor")
        kind = "wooden" if floor == "brown" else "tiled" if floor else None
        floor_np = f"a {kind} floor" if kind and rng.random() < 0.6 else "a floor"
        forms = ["{f}", "a close up of {f}", "{f} in a {s}", "{f} and {w}"]
        return _pick(rng, forms).format(f=floor_np, w=wall_np, s=scene)
    forms = ["{w}", "a close up of {w}", "a close up of a wall", "{w} in a {s}",
             "the wall of a {s}", "a wall and a floor"]
    if not things:
        forms += ["an empty wall", "a blank wall"]
    return _pick(rng, forms).format(w=wall_np, s=scene)


def _relate(items: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """Merge the first related pair of (class, phrase) items: "a tv on a tv stand"."""
    names, phrase = [n for n, _ in items], dict(items)
    for a, b, wording in RELATIONS:
        # one chair is not "around" a table
        if a in phrase and b in phrase and not (a == "Chair" and phrase[a].startswith("a ")):
            rest = [it for it in items if it[0] not in (a, b)]
            joined = wording.format(a=phrase[a], b=phrase[b])
            rest.insert(min(names.index(a), names.index(b)), (a + b, joined))
            return rest
    return items


def _rich_caption(contents, category, scene, rng) -> str:
    """"a living room with a couch and a tv", "chairs around a dining table", ..."""
    objs = contents.objects
    k = min(len(objs), int(rng.choice([1, 2, 3], p=[0.25, 0.45, 0.30])))
    chosen = objs[:k]
    if k == 3 and rng.random() < 0.3:  # the second and third are often about equally salient
        chosen = [chosen[0], chosen[2], chosen[1]]
    items = [(o.class_name, noun_phrase(o, category, rng)) for o in chosen]
    if rng.random() < 0.6:
        items = _relate(items)
    items = [phrase for _, phrase in items]
    listed = _join(items)
    if rng.random() < 0.75:  # the room is named in most references, not all
        forms = ["a {s} with {l}", "{l} in a {s}", "a {s} that has {l}", "a view of a {s} with {l}",
                 "a {adj} {s} with {l}"]
    else:
        forms = ["{l}", "a room with {l}"]
        if len(items) >= 2:
            forms.append(items[0] + " next to " + _join(items[1:]))
    return _pick(rng, forms).format(s=scene, l=listed, adj=_pick(rng, _ADJECTIVES))


def view_rng(room_id: str, view_index: int, seed: int = 0) -> np.random.Generator:
    """The generator of one view: CRC-32 of "room_id:index" mixed with ``seed`` (stable)."""
    key = zlib.crc32(f"{room_id}:{int(view_index)}".encode("utf-8"))
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, key, 0x5EF])


def references_for_views(views, room, n: int = 5, seed: int = 0) -> list[list[str]]:
    """``n`` reference captions of every view of a room (RoomViews), colours from its rgb."""
    contents = _batch_contents(views.class_ids, views.instance_ids, room.instance_class,
                               views.rgb)
    return [reference_captions(c, room.category, view_rng(views.room_id, v, seed), n)
            for v, c in enumerate(contents)]
