"""Tests of the simulated object detector (esd_lib.perception.detector)."""
from __future__ import annotations

import io
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esd_lib.config import DEFAULT_CONFUSIONS, DetectorConfig
from esd_lib.perception.detector import (
    detect,
    detect_views,
    detection_probability,
    pack_detections,
    unpack_detections,
    view_key_hash,
    view_uniforms,
)
from esd_lib.renders.stats import view_stats
from esd_lib.sim import CLASS_ID, load_room, render
from esd_lib.sim.classes import NEVER_OBJECTS

S = 64
CLEAN = DetectorConfig(noise=False)


def scene(objects, size=S):
    """Synthetic segmentation: floor below a wall, then rectangles painted in order.

    objects: list of (class name, (r0, r1, c0, c1)); instance ids 0 = Floor, 1 = Wall, then
    one per object. Returns class_ids, instance_ids (size, size) and instance_class (I,).
    """
    names = ["Floor", "Wall"] + [name for name, _ in objects]
    instance_class = np.array([CLASS_ID[n] for n in names])
    inst = np.ones((size, size), dtype=np.uint16)
    inst[size // 2:] = 0
    for k, (_, (r0, r1, c0, c1)) in enumerate(objects):
        inst[r0:r1, c0:c1] = k + 2
    return instance_class[inst].astype(np.uint8), inst, instance_class


def views_of(frames, room_id="FloorPlan201"):
    """A RoomViews-like namespace and room-like namespace from (class_ids, instance_ids) frames."""
    cls = np.stack([f[0] for f in frames])
    inst = np.stack([f[1] for f in frames])
    views = SimpleNamespace(room_id=room_id, class_ids=cls, instance_ids=inst)
    return views, SimpleNamespace(instance_class=frames[0][2])


LIVING = [("Sofa", (30, 50, 5, 40)), ("Television", (20, 30, 45, 60)),
          ("Window", (2, 20, 10, 50)), ("Book", (10, 13, 2, 6)), ("Vase", (40, 43, 50, 53))]


def test_same_view_same_detections():
    cls, inst, ic = scene(LIVING)
    a = detect(cls, inst, ic, ("FloorPlan201", 17))
    b = detect(cls, inst, ic, ("FloorPlan201", 17))
    assert a == b
    assert view_key_hash(("FloorPlan201", 17)) == view_key_hash(("FloorPlan201", np.int64(17)))


def test_different_views_draw_differently():
    u = view_uniforms([view_key_hash(("FloorPlan201", v)) for v in range(50)], 6, seed=0)
    assert u.shape == (50, 6, 4) and (u >= 0).all() and (u < 1).all()
    assert len(np.unique(u[:, 0, 0])) == 50
    assert abs(u.mean() - 0.5) < 0.05
    other = view_uniforms([view_key_hash(("FloorPlan201", v)) for v in range(50)], 6, seed=1)
    assert not np.allclose(u, other)


def test_noise_off_detects_exactly_the_big_enough_objects():
    m = CLEAN.min_pixels
    objects = [("Sofa", (30, 50, 5, 40)), ("Vase", (5, 6, 5, 5 + m)),  # exactly min_pixels
               ("Book", (10, 11, 20, 20 + m - 1)),  # one pixel short
               ("Window", (2, 20, 30, 60)), ("Door", (20, 60, 55, 64))]
    cls, inst, ic = scene(objects)
    dets = detect(cls, inst, ic, ("r", 0), CLEAN)
    assert {d.label for d in dets} == {"Sofa", "Vase", "Window", "Door", "Floor", "Wall"}  # the Book is too small
    furniture = [d for d in dets if d.label in ("Sofa", "Vase")]
    assert [d.label for d in furniture] == ["Sofa", "Vase"]  # biggest first
    assert all(0 < d.confidence <= 1 for d in dets)


def test_structure_is_detected_like_any_object_but_light_switches_never():
    big = [("Window", (0, 40, 0, 64)), ("Door", (40, 64, 0, 30)), ("LightSwitch", (40, 50, 40, 50))]
    cls, inst, ic = scene(big)
    assert {d.label for d in detect(cls, inst, ic, ("r", 0), CLEAN)} == {"Window", "Door", "Floor"}  # wall hidden
    cfg = DetectorConfig(seed=3)
    for v in range(100):
        assert "LightSwitch" not in {d.label for d in detect(cls, inst, ic, ("r", v), cfg)}


def test_small_objects_missed_more_often_than_large():
    objects = [("Vase", (2, 5, 2, 6)),  # 12 px
               ("Book", (10, 20, 2, 12)),  # 100 px
               ("Sofa", (30, 50, 10, 50))]  # 800 px, ~0.2 of the image
    cls, inst, ic = scene(objects)
    views, room = views_of([(cls, inst, ic)] * 400)
    hits = np.zeros(3)
    for dets in detect_views(views, room, DetectorConfig(seed=7)):
        for d in dets:
            hits[d.instance_id - 2] += 1
    rate = hits / 400
    assert rate[0] < rate[1] < rate[2]
    assert rate[0] < 0.6 and rate[2] > 0.95


def test_truncated_and_sparse_objects_are_harder():
    cfg = DetectorConfig()
    def box(*xyxy):
        return np.array(xyxy, dtype=float)

    p_whole = detection_probability(64, box(20, 10, 28, 18), S, cfg)
    p_cut = detection_probability(64, box(0, 0, 8, 8), S, cfg)  # the same mask in a corner
    p_sparse = detection_probability(64, box(10, 10, 26, 18), S, cfg)  # fills half its box
    p_closeup = detection_probability(S * S, box(0, 0, S, S), S, cfg)  # cut on all sides
    assert p_cut < p_whole and p_sparse < p_whole
    assert p_closeup > 0.95


def test_confusions_stay_within_the_table():
    table = dict(DEFAULT_CONFUSIONS)
    objects = [("Sofa", (30, 50, 5, 40)), ("Television", (10, 25, 45, 62)),
               ("Cabinet", (5, 25, 2, 20)), ("Toilet", (52, 62, 45, 60))]
    cls, inst, ic = scene(objects)
    views, room = views_of([(cls, inst, ic)] * 300)
    cfg = DetectorConfig(confusion_prob=0.5, seed=11)
    confused = 0
    for dets in detect_views(views, room, cfg):
        for d in dets:
            if d.instance_id < 2:  # the floor and the wall behind the objects
                continue
            true = objects[d.instance_id - 2][0]
            if d.label != true:
                confused += 1
                assert d.label in table[true]
            assert d.class_id == CLASS_ID[d.label]
    assert confused > 100  # confusions do happen; Toilet (not in the table) never changes
    assert all(d.label == "Toilet" for ds in detect_views(views, room, cfg) for d in ds
               if d.instance_id == 5)


def test_view_stats_counts_and_boxes():
    frames = [scene(LIVING), scene([(n, (0, 0, 0, 0)) for n, _ in LIVING])]
    cls = np.stack([f[0] for f in frames])
    inst = np.stack([f[1] for f in frames])
    pixels, boxes = view_stats(cls, inst, len(frames[0][2]), chunk=1)
    assert pixels.shape == (2, 7) and boxes.shape == (2, 7, 4)
    assert pixels[0, 0] == pixels[0, 1] == 0  # floor and wall are structural: not counted
    assert pixels[0, 2] == np.sum(inst[0] == 2) and tuple(boxes[0, 2]) == (5, 30, 40, 50)
    assert (pixels[1] == 0).all() and (boxes[1] == 0).all()
    with pytest.raises(ValueError):
        view_stats(cls, inst, 3)


def test_config_validation():
    with pytest.raises(ValueError):
        DetectorConfig(confusions=(("Sofa", ("Couch",)),))
    with pytest.raises(ValueError):
        DetectorConfig(area_half=0.1, area_for_sure=0.01)
    hash(DetectorConfig())  # usable as a cache key


def _check_boxes(cls, inst, ic, dets):
    for d in dets:
        x0, y0, x1, y1 = d.box
        assert 0 <= x0 < x1 <= S and 0 <= y0 < y1 <= S
        rows, cols = np.nonzero(inst == d.instance_id)
        assert d.pixels == len(rows)
        assert (x0, y0, x1, y1) == (cols.min(), rows.min(), cols.max() + 1, rows.max() + 1)


def test_boxes_are_tight_and_inside_the_image():
    cls, inst, ic = scene(LIVING + [("Chair", (50, 64, 50, 64))])
    _check_boxes(cls, inst, ic, detect(cls, inst, ic, ("r", 0), CLEAN))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["Sofa", "Chair", "Window", "Book", "Bed"]),
                          st.integers(0, 63), st.integers(1, 30), st.integers(0, 63),
                          st.integers(1, 30)), max_size=8),
       st.integers(0, 10_000))
def test_random_scenes_keep_invariants(rects, view):
    objects = [(n, (r, min(r + h, S), c, min(c + w, S))) for n, r, h, c, w in rects]
    cls, inst, ic = scene(objects)
    clean = detect(cls, inst, ic, ("r", view), CLEAN)
    _check_boxes(cls, inst, ic, clean)
    counts = np.bincount(inst.ravel(), minlength=len(ic))
    expected = {i for i in range(len(ic)) if counts[i] >= CLEAN.min_pixels
                and int(ic[i]) not in NEVER_OBJECTS}
    assert {d.instance_id for d in clean} == expected
    noisy = detect(cls, inst, ic, ("r", view), DetectorConfig())
    assert {d.instance_id for d in noisy} <= expected


def test_detect_views_matches_detect():
    shifted = [(n, (r0 + 3, r1 + 3, c0, c1)) for n, (r0, r1, c0, c1) in LIVING]
    nothing = [(n, (0, 0, 0, 0)) for n, _ in LIVING]  # same instances, none visible
    frames = [scene(LIVING), scene(shifted), scene(nothing)]
    views, room = views_of(frames)
    cfg = DetectorConfig(seed=5)
    batch = detect_views(views, room, cfg)
    assert {d.label for d in batch[2]} <= {"Floor", "Wall"}  # no furniture visible
    for v, (c, i, ic) in enumerate(frames):
        assert batch[v] == detect(c, i, ic, ("FloorPlan201", v), cfg)


def test_pack_unpack_round_trip():
    cls, inst, ic = scene(LIVING)
    per_view = [detect(cls, inst, ic, ("r", v), DetectorConfig(confusion_prob=0.3))
                for v in range(20)] + [[]]
    arrays = pack_detections(per_view)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as data:
        back = unpack_detections(data)
    assert len(back) == len(per_view)
    for a, b in zip(per_view, back):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            assert (x.label, x.class_id, x.instance_id, x.pixels) == (y.label, y.class_id,
                                                                     y.instance_id, y.pixels)
            assert np.allclose(x.box, y.box) and abs(x.confidence - y.confidence) < 1e-6
    assert unpack_detections(pack_detections([])) == []


def test_real_views():
    room = load_room("FloorPlan201")
    vp = room.all_viewpoints()[::200]
    out = render(room, vp, size=S)
    views = SimpleNamespace(room_id=room.room_id, class_ids=out["class_ids"],
                            instance_ids=out["instance_ids"])
    dets = detect_views(views, room)
    assert any(dets)
    for v, ds in enumerate(dets):
        _check_boxes(out["class_ids"][v], out["instance_ids"][v], room.instance_class, ds)
        assert all(CLASS_ID[d.label] not in NEVER_OBJECTS for d in ds)
