"""The procedural rooms: ids, determinism, contents, and reachable positions."""
import numpy as np
import pytest

from esd_lib.sim import (
    AGENT_RADIUS,
    CATEGORY_RANGES,
    CLASS_ID,
    CLASS_NAMES,
    ROOM_IDS,
    check_viewpoints,
    load_room,
)
from esd_lib.sim.generate import _generate
from esd_lib.sim.room import AGENT_HEIGHT


def test_there_are_120_ids_in_four_categories():
    assert len(ROOM_IDS) == 120
    assert [load_room(f"FloorPlan{r.start}").category for r in CATEGORY_RANGES.values()] == list(CATEGORY_RANGES)


@pytest.mark.parametrize("bad", ["FloorPlan0", "FloorPlan31", "FloorPlan231", "FloorPlan_1", "Kitchen1", "FloorPlan01",
                                 7])
def test_unknown_id_lists_valid_ranges(bad):
    with pytest.raises(ValueError, match="FloorPlan1..FloorPlan30.*FloorPlan401..FloorPlan430"):
        load_room(bad)


def test_same_id_gives_same_room():
    a = load_room("FloorPlan205")
    load_room.cache_clear()
    b = load_room("FloorPlan205")
    assert a is not b
    for name in ("boxes", "box_class", "box_instance", "box_color", "box_texture", "instance_class"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.reachable_positions(), b.reachable_positions())


def test_different_ids_differ():
    assert load_room("FloorPlan1").boxes.shape != load_room("FloorPlan2").boxes.shape or not np.array_equal(
        load_room("FloorPlan1").boxes, load_room("FloorPlan2").boxes)


REQUIRED = {
    "kitchen": {"Fridge", "StoveBurner", "Sink", "CounterTop", "Cabinet"},
    "living_room": {"Sofa", "Television", "TVStand"},
    "bedroom": {"Bed", "SideTable", "Dresser", "Desk"},
    "bathroom": {"Toilet", "Bathtub", "Towel"},
}


@pytest.mark.parametrize("category", list(CATEGORY_RANGES))
def test_rooms_hold_their_category_furniture(category):
    for n in CATEGORY_RANGES[category]:
        room = load_room(f"FloorPlan{n}")
        names = {CLASS_NAMES[c] for c in room.instance_class}
        assert REQUIRED[category] <= names, (room.room_id, REQUIRED[category] - names)
        assert {"Floor", "Wall", "Ceiling", "Door"} <= names


def test_bathrooms_are_smallest_and_living_rooms_largest():
    area = {c: np.mean([load_room(f"FloorPlan{n}").width * load_room(f"FloorPlan{n}").depth for n in r])
            for c, r in CATEGORY_RANGES.items()}
    assert area["bathroom"] < min(area["kitchen"], area["bedroom"]) < area["living_room"]


def test_objects_are_made_of_several_parts():
    room = load_room("FloorPlan210")
    for name in ("Sofa", "Television", "CoffeeTable"):
        instances = np.nonzero(room.instance_class == CLASS_ID[name])[0]
        assert len(instances) >= 1
        assert (room.box_instance == instances[0]).sum() >= 3, name


def test_box_arrays_are_consistent():
    for rid in ROOM_IDS[::7]:
        room = load_room(rid)
        k = len(room.boxes)
        assert room.boxes.dtype == np.float32 and room.boxes.shape == (k, 2, 3)
        assert np.all(room.boxes[:, 0] <= room.boxes[:, 1])
        assert room.box_class.shape == room.box_instance.shape == room.box_texture.shape == (k,)
        assert room.box_color.shape == (k, 3) and 0 <= room.box_color.min() and room.box_color.max() <= 1
        # every part of an instance has the instance's class
        np.testing.assert_array_equal(room.instance_class[room.box_instance], room.box_class)


@pytest.mark.parametrize("rid", ROOM_IDS[::5])
def test_reachable_points_are_clear_of_furniture_and_walls(rid):
    room = load_room(rid)
    pos = room.reachable_positions().astype(np.float64)
    assert len(pos) >= 12
    assert np.all(pos[:, 0] >= AGENT_RADIUS) and np.all(pos[:, 0] <= room.width - AGENT_RADIUS)
    assert np.all(pos[:, 1] >= AGENT_RADIUS) and np.all(pos[:, 1] <= room.depth - AGENT_RADIUS)
    np.testing.assert_allclose(pos / 0.25, np.round(pos / 0.25), atol=1e-6)
    structure = {CLASS_ID["Floor"], CLASS_ID["Ceiling"], CLASS_ID["Wall"]}
    for box, cls in zip(room.boxes.astype(np.float64), room.box_class):
        if cls in structure or box[0, 1] > AGENT_HEIGHT or box[1, 1] <= 0.02:
            continue
        dx = np.maximum(np.maximum(box[0, 0] - pos[:, 0], pos[:, 0] - box[1, 0]), 0)
        dz = np.maximum(np.maximum(box[0, 2] - pos[:, 1], pos[:, 1] - box[1, 2]), 0)
        assert np.all(np.hypot(dx, dz) >= AGENT_RADIUS - 1e-6), (rid, CLASS_NAMES[cls])


def test_reachable_positions_are_connected():
    from scipy import ndimage

    room = load_room("FloorPlan301")
    ij = np.rint(room.reachable_positions() / 0.25).astype(int)
    grid = np.zeros(ij.max(0) + 1, bool)
    grid[ij[:, 0], ij[:, 1]] = True
    assert ndimage.label(grid)[1] == 1


def test_check_viewpoints_messages():
    room = load_room("FloorPlan401")
    x, z = room.reachable_positions()[0]
    assert check_viewpoints(room, [[x, z, 405]])[0, 2] == 45  # headings wrap to [0, 360)
    with pytest.raises(ValueError, match="off the 0.25 m grid"):
        check_viewpoints(room, [[x + 0.1, z, 0]])
    with pytest.raises(ValueError, match="not a multiple of 45"):
        check_viewpoints(room, [[x, z, 30]])
    with pytest.raises(ValueError, match="not a reachable position"):
        check_viewpoints(room, [[0.0, 0.0, 0]])
    with pytest.raises(ValueError, match="shape"):
        check_viewpoints(room, [[x, z]])


def test_viewpoint_indexing():
    room = load_room("FloorPlan402")
    views = room.all_viewpoints()
    p = room.position_index(views[:, 0], views[:, 1])
    np.testing.assert_array_equal(p * 8 + views[:, 2] / 45, np.arange(len(views)))


def test_generator_is_a_pure_function_of_the_seed():
    a, b = _generate("FloorPlan7", "kitchen", 1234), _generate("FloorPlan7", "kitchen", 1234)
    np.testing.assert_array_equal(a.boxes, b.boxes)
