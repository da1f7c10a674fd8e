"""Shared fixtures: small worlds rendered at 16 px, one torch thread (helpers are in tests/worlds.py)."""
import pytest
import torch

from esd_lib.agent.world import load_world

from worlds import SPEC16, MeanColourDescriber, stand_in_world


@pytest.fixture(scope="session")
def world_root(tmp_path_factory):
    return tmp_path_factory.mktemp("worlds")


@pytest.fixture(scope="session")
def small_worlds(world_root):
    """Two bathrooms (one train, one val/test) as RoomWorlds at 16 px."""
    return [load_world(r, MeanColourDescriber(), SPEC16, segmentation="oracle", root=world_root)
            for r in ("FloorPlan401", "FloorPlan426")]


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
    """Two bathrooms scored without a captioner (tests/worlds.py), at 16 px."""
    return [stand_in_world("FloorPlan420", size=16), stand_in_world("FloorPlan407", size=16)]
