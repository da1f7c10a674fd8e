"""Room and start-point splits of the paper."""
import numpy as np
import pytest

from esd_lib.agent.navigation import start_split, start_viewpoints
from esd_lib.paper import GRID_STEP
from esd_lib.sim.room import CATEGORY_RANGES, ROOM_IDS, room_split, rooms_of

from worlds import slab_room


def make_room(room_id, width=4.0, depth=3.5, obstacles=()):
    return slab_room(width, depth, obstacles, room_id=room_id)


def test_room_split_counts():
    train, valtest = rooms_of("train"), rooms_of("valtest")
    assert len(train) == 100 and len(valtest) == 20
    assert set(train) | set(valtest) == set(ROOM_IDS) and not set(train) & set(valtest)
    for category, numbers in CATEGORY_RANGES.items():
        assert len(rooms_of("train", [category])) == 25
        assert rooms_of("valtest", [category]) == tuple(f"FloorPlan{n}" for n in numbers[25:])
    assert room_split("FloorPlan25") == "train" and room_split("FloorPlan26") == "valtest"
    assert room_split("FloorPlan430") == "valtest" and room_split("FloorPlan401") == "train"
    assert rooms_of("val") == rooms_of("test") == valtest
    assert rooms_of("train", ["kitchen", "bathroom"], per_category=2) == (
        "FloorPlan1", "FloorPlan2", "FloorPlan401", "FloorPlan402"
    )
    with pytest.raises(ValueError):
        room_split("FloorPlan31")
    with pytest.raises(ValueError):
        rooms_of("dev")


@pytest.mark.parametrize("obstacles", [(), [(1.2, 0.9, 2.3, 1.6), (0.0, 2.6, 0.7, 3.5)]])
def test_start_split_partitions_reachable(obstacles):
    room = make_room("FloorPlan326", obstacles=obstacles)
    pos = room.reachable_positions()
    val, test = start_split(room)
    assert np.array_equal(np.sort(np.concatenate([val, test])), np.arange(len(pos)))
    ij = np.rint(pos / GRID_STEP).astype(int)
    cells = {tuple(c) for c in ij}
    blocks = {}
    for p in val:
        blocks.setdefault(tuple(ij[p] // 4), []).append(p)
    assert all(len(ps) == 1 for ps in blocks.values())  # at most one validation point per block
    # every 4 x 4 block lying fully inside the reachable set has exactly one val and 15 test
    full_blocks = 0
    for bx, bz in {tuple(c // 4) for c in ij}:
        members = [(bx * 4 + i, bz * 4 + j) for i in range(4) for j in range(4)]
        if all(m in cells for m in members):
            full_blocks += 1
            assert len(blocks.get((bx, bz), [])) == 1
            assert sum(tuple(ij[p] // 4) == (bx, bz) for p in test) == 15
    assert full_blocks >= (6 if not obstacles else 1)  # the empty 4 x 3.5 m room has 3 x 2
    # deterministic: a function of the room alone
    again = start_split(make_room("FloorPlan326", obstacles=obstacles))
    assert np.array_equal(again[0], val) and np.array_equal(again[1], test)


def test_start_viewpoints():
    room = make_room("FloorPlan330")
    val, test = start_split(room)
    v_val, v_test = start_viewpoints(room, "val"), start_viewpoints(room, "test")
    assert len(v_val) == 8 * len(val) and len(v_test) == 8 * len(test)
    assert set(v_val // 8) == set(val) and set(v_test // 8) == set(test)
    assert not set(v_val) & set(v_test)
    assert all(np.bincount(v_val % 8) == len(val))  # all 8 headings
    with pytest.raises(ValueError):
        start_viewpoints(room, "train")
    train_room = make_room("FloorPlan301")
    train, select = start_viewpoints(train_room, "train"), start_viewpoints(train_room, "select")
    held_out, rest = start_split(train_room)  # the val/test block geometry holds out selection starts
    assert set(select // 8) == set(held_out) and set(train // 8) == set(rest) and len(select) == 8 * len(held_out)
    assert np.array_equal(np.sort(np.concatenate([train, select])), np.arange(len(train_room.all_viewpoints())))
    with pytest.raises(ValueError):
        start_viewpoints(room, "select")
    with pytest.raises(ValueError):
        start_viewpoints(train_room, "val")
    with pytest.raises(ValueError):
        start_viewpoints(room, "valtest")
