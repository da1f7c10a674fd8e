"""Shared test helpers: a stand-in describer and small worlds rendered at 16 px."""
import numpy as np
import pytest
import torch

from esd_lib.dataset import RenderSpec
from esd_lib.describe import Description

SPEC16 = RenderSpec(size=16)


class MeanColourDescriber:
    """A stand-in captioner (no training needed): bright views are 'a bathroom with a toilet and
    a sink', dark ones 'a white wall'. Real enough to give every room a spread of scores."""

    name = "mean-colour"

    def __init__(self, key="mean-colour-v1", regions=False):
        self.key, self.regions, self.calls = key, regions, 0

    def describe(self, images):
        self.calls += 1
        out = []
        for img in images:
            if img.mean() > 120:
                regions = [((0, 0, img.shape[1], img.shape[0]), "a toilet", 0.9)] if self.regions else []
                out.append(Description("a bathroom with a toilet and a sink", regions))
            else:
                out.append(Description("a white wall"))
        return out


@pytest.fixture(scope="session")
def world_root(tmp_path_factory):
    return tmp_path_factory.mktemp("worlds")


@pytest.fixture(scope="session")
def small_worlds(world_root):
    """Two bathrooms (one train, one val/test) as RoomWorlds at 16 px."""
    from esd_lib.world import load_world

    return [load_world(r, MeanColourDescriber(), SPEC16, root=world_root) for r in ("FloorPlan401", "FloorPlan426")]


@pytest.fixture(autouse=True, scope="session")
def one_thread():
    """Tiny tensors on 2 shared cores: one torch thread avoids OpenMP oversubscription (measured
    up to 30x slower small steps with 2 threads while another process kept both cores busy)."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def stand_in_pair():
    """Two bathrooms scored without a captioner (esd_lib.episodes.stand_in_world), at 16 px."""
    from esd_lib.episodes import stand_in_world

    return [stand_in_world("FloorPlan420", size=16), stand_in_world("FloorPlan407", size=16)]


def slab_room(width=3.0, depth=2.5, obstacles=(), room_id="FloorPlan201"):
    """A hand-built Room: a floor slab and 1 m tall obstacle boxes given as (x0, z0, x1, z1)
    footprints, for tests of navigation and splits that need exact free areas."""
    from esd_lib.sim import CLASS_ID, Room, room_category

    boxes = [[[0, -0.05, 0], [width, 0, depth]]]
    classes = [CLASS_ID["Floor"]]
    for x0, z0, x1, z1 in obstacles:
        boxes.append([[x0, 0, z0], [x1, 1.0, z1]])
        classes.append(CLASS_ID["Cabinet"])
    k = len(boxes)
    return Room(
        room_id=room_id, category=room_category(room_id), width=width, depth=depth, height=2.5,
        boxes=np.asarray(boxes, dtype=np.float32), box_class=np.asarray(classes, dtype=np.int64),
        box_instance=np.arange(k, dtype=np.int64), box_color=np.full((k, 3), 0.5, dtype=np.float32),
        box_texture=np.zeros(k, dtype=np.int64), instance_class=np.asarray(classes, dtype=np.int64),
    )
