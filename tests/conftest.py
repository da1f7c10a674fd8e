"""Shared test helpers: a stand-in describer and small worlds rendered at 16 px."""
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
