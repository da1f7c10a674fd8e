"""Tests of what a view shows (esd_lib.annotations.contents) and its reference captions
(esd_lib.annotations.references)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from esd_lib.annotations.contents import colour_name, view_contents
from esd_lib.annotations.references import plural, reference_captions, references_for_views, view_kind
from esd_lib.lexicon import COCO_NAMES, OBJECT_NOUNS, SCENE_WORDS, caption_nouns
from esd_lib.sim import CLASS_ID, CLASS_NAMES, STRUCTURAL, load_room, render

S = 64
SCENES = tuple(SCENE_WORDS.values())


def scene(objects, wall_rows=40, size=S):
    """Synthetic segmentation: wall above row ``wall_rows``, floor below, then rectangles.

    objects: list of (class name, (r0, r1, c0, c1)); instance ids 0 = Floor, 1 = Wall, then one
    per object. Returns class_ids, instance_ids (size, size), instance_class (I,).
    """
    names = ["Floor", "Wall"] + [n for n, _ in objects]
    instance_class = np.array([CLASS_ID[n] for n in names])
    inst = np.zeros((size, size), dtype=np.uint16)
    inst[:wall_rows] = 1
    for k, (_, (r0, r1, c0, c1)) in enumerate(objects):
        inst[r0:r1, c0:c1] = k + 2
    return instance_class[inst].astype(np.uint8), inst, instance_class


def captions(objects, category, seeds=range(20), n=5, **kw):
    contents = view_contents(*scene(objects, **kw))
    return [reference_captions(contents, category, np.random.default_rng(s), n) for s in seeds]


LIVING = [("Sofa", (30, 58, 4, 44)), ("Television", (12, 28, 46, 62))]


def test_wall_only_view_gives_wall_captions():
    for refs in captions([], "bedroom", wall_rows=56):
        for c in refs:
            assert "wall" in c or "floor" in c
            assert set(caption_nouns(c)) <= {"wall", "floor"}


def test_wall_with_window_or_picture():
    refs = sum(captions([("Window", (5, 30, 10, 40))], "living_room", wall_rows=60), [])
    assert sum("window" in c for c in refs) > len(refs) / 2
    refs = sum(captions([("Painting", (8, 24, 20, 40))], "bedroom", wall_rows=60), [])
    assert view_kind(view_contents(*scene([("Painting", (8, 24, 20, 40))], wall_rows=60))) == "wall"
    assert sum("picture" in c or "painting" in c for c in refs) > len(refs) / 2
    assert all("wall" in c or "picture" in c or "painting" in c for c in refs)


def test_sofa_and_tv_in_a_living_room():
    refs = sum(captions(LIVING, "living_room"), [])
    couch = [("couch" in c or "sofa" in c) for c in refs]
    tv = [("tv" in c or "television" in c) for c in refs]
    assert np.mean(couch) > 0.9
    assert np.mean(np.logical_and(couch, tv)) > 0.55
    named = np.mean(["living room" in c for c in refs])
    assert 0.5 < named < 0.95  # the room is named in most references, not all


def test_determinism_and_variety():
    contents = view_contents(*scene(LIVING))
    a = reference_captions(contents, "living_room", np.random.default_rng(3), n=5)
    b = reference_captions(contents, "living_room", np.random.default_rng(3), n=5)
    assert a == b and len(a) == 5 and len(set(a)) > 1
    assert len(reference_captions(contents, "living_room", np.random.default_rng(3), n=9)) == 9
    for c in a:
        assert c == c.lower() and not c.endswith(".") and c == c.strip()


def test_plural_for_several_instances():
    chairs = [("DiningTable", (30, 45, 15, 50)), ("Chair", (40, 60, 2, 14)),
              ("Chair", (40, 60, 51, 63))]
    contents = view_contents(*scene(chairs))
    chair = next(o for o in contents.objects if o.class_name == "Chair")
    assert chair.count == 2
    refs = sum(captions(chairs, "kitchen"), [])
    with_chairs = [c for c in refs if "chair" in c]
    assert with_chairs and all("chairs" in c for c in with_chairs)
    assert any("two chairs" in c for c in refs)
    assert all("chair" in caption_nouns(c) for c in with_chairs)


def test_close_up_of_one_object():
    refs = sum(captions([("Fridge", (0, 60, 5, 60))], "kitchen"), [])
    assert all("refrigerator" in c or "fridge" in c for c in refs)
    assert any(c.startswith("a close up of") for c in refs)


def test_bedroom_side_table_is_a_nightstand():
    objs = [("Bed", (25, 60, 0, 40)), ("SideTable", (30, 45, 45, 60))]
    refs = sum(captions(objs, "bedroom"), [])
    assert any("nightstand" in c or "night stand" in c for c in refs)
    assert not any("side table" in c for c in refs)
    living = sum(captions(objs, "living_room"), [])
    assert any("side table" in c or "end table" in c for c in living)


def test_view_contents_sorted_with_surfaces():
    objs = [("Sofa", (30, 58, 4, 44)), ("Vase", (2, 4, 2, 4)), ("Window", (2, 20, 46, 62))]
    contents = view_contents(*scene(objs))
    names = [o.class_name for o in contents.objects]
    assert names == ["Sofa"]  # the vase is below the minimum size, windows are surfaces
    sofa = contents.objects[0]
    assert sofa.pixel_fraction == pytest.approx(28 * 40 / S**2)
    assert sofa.bbox == (4.0, 30.0, 44.0, 58.0)
    assert contents.surfaces["Window"] == pytest.approx(18 * 16 / S**2)
    total = contents.surfaces["Wall"] + contents.surfaces["Floor"] + contents.surfaces["Window"]
    assert total + sofa.pixel_fraction + 4 / S**2 == pytest.approx(1.0)
    two = view_contents(*scene([("Sofa", (30, 40, 0, 8)), ("Bed", (28, 36, 28, 36))]))
    assert [o.class_name for o in two.objects] == ["Bed", "Sofa"]  # centre outweighs area


def test_colours_from_rgb():
    cls, inst, ic = scene(LIVING)
    rgb = np.zeros((S, S, 3), dtype=np.uint8)
    rgb[:] = (130, 128, 122)  # a lit white wall
    rgb[inst == 2] = (40, 50, 90)  # a blue sofa
    contents = view_contents(cls, inst, ic, rgb)
    assert contents.objects[0].colour == "blue"
    assert contents.surface_colours["Wall"] == "white"
    assert colour_name((20, 20, 20)) == "black"
    assert colour_name((120, 30, 30)) == "red"


def test_names_parse_as_lexicon_nouns():
    assert all(n in COCO_NAMES for i, n in enumerate(CLASS_NAMES) if i not in STRUCTURAL)
    for cls, names in COCO_NAMES.items():
        assert cls in CLASS_NAMES
        for name in names:
            for form in (name, plural(name)):
                nouns = caption_nouns(f"there is a {form} here")
                assert nouns and set(nouns) <= OBJECT_NOUNS, (cls, form, nouns)


def test_references_for_views_on_a_room():
    frames = [scene(LIVING), scene([(n, (0, 0, 0, 0)) for n, _ in LIVING], wall_rows=50)]
    views = SimpleNamespace(room_id="FloorPlan201", class_ids=np.stack([f[0] for f in frames]),
                            instance_ids=np.stack([f[1] for f in frames]),
                            rgb=np.full((2, S, S, 3), 120, dtype=np.uint8))
    room = SimpleNamespace(instance_class=frames[0][2], category="living_room")
    refs = references_for_views(views, room, n=4, seed=0)
    assert refs == references_for_views(views, room, n=4, seed=0)
    assert refs != references_for_views(views, room, n=4, seed=1)
    assert [len(r) for r in refs] == [4, 4]
    assert all("wall" in c or "floor" in c for c in refs[1])
    for c in sum(refs, []):
        assert caption_nouns(c, include_scene=True)


def test_real_room():
    room = load_room("FloorPlan301")
    vp = room.all_viewpoints()[::150]
    out = render(room, vp, size=S)
    views = SimpleNamespace(room_id=room.room_id, viewpoints=vp, **out)
    refs = references_for_views(views, room)
    assert len(refs) == len(vp)
    nouns = {n for r in refs for c in r for n in caption_nouns(c)}
    assert "bed" in nouns and nouns <= OBJECT_NOUNS
    assert any(s in c for r in refs for c in r for s in SCENES)
