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
:mod:`esd_lib.lexicon`, so :func:`esd_lib.lexicon.caption_nouns` parses them.
"""
from __future__ import annotations

import zlib

import numpy as np

from esd_lib.annotations.contents import ViewContents, ViewObject, batch_contents
from esd_lib.lexicon import CATEGORY_NAMES, COCO_NAMES, SCENE_WORDS

#: Names already plural ("books", "curtains"): never take an article or a numeral.
PLURAL_NAMES = frozenset({"books", "curtains"})

#: Irregular plurals and ones the "+s" rule gets wrong ("tvs" is not parsed back to "tv").
_PLURALS = {"couch": "couches", "shelf": "shelves", "bookshelf": "bookshelves",
            "tv": "televisions", "glass": "glasses", "bench": "benches", "box": "boxes"}

#: Classes hung on or set into walls: a view of them and a wall is a "wall" view.
WALL_THINGS = frozenset({"Painting", "Mirror", "Curtains", "Window", "Door", "ShowerCurtain"})

CLOSEUP_FRACTION = 0.45  # one object covering this much makes a close-up
SPARSE_FRACTION = 0.025  # objects covering less than this in all make a wall/floor view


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
    contents = batch_contents(views.class_ids, views.instance_ids, room.instance_class,
                               views.rgb)
    return [reference_captions(c, room.category, view_rng(views.room_id, v, seed), n)
            for v, c in enumerate(contents)]
