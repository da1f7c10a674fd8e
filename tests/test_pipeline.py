"""What the notebooks share: worlds of both segmentations loaded once."""
import dataclasses

import numpy as np
import pytest

import esd_lib.pipeline as pipeline
from esd_lib.agent.policy import ObservationBank
from esd_lib.config import load_config
from esd_lib.pipeline import load_worlds_by_segmentation, with_oracle_segmentation

from worlds import stand_in_world


def learned_like(world):
    """The stand-in world with a wrong "learned" segmentation (all background)."""
    return dataclasses.replace(world, segmentation=np.zeros_like(world.class_ids), segmentation_source="segmenter:x")


def test_oracle_worlds_share_every_table_and_see_the_exact_classes():
    learned = [learned_like(stand_in_world("FloorPlan420", size=16))]
    oracle = with_oracle_segmentation(learned)
    for name in ("rgb", "class_ids", "bow", "score", "transitions", "scores", "room"):
        assert getattr(oracle[0], name) is getattr(learned[0], name), name
    assert oracle[0].segmentation is learned[0].class_ids and oracle[0].segmentation_source == "oracle"
    assert not learned[0].segmentation.any() and learned[0].segmentation_source == "segmenter:x"  # untouched
    exact = ObservationBank(oracle, "segm", 16).images
    assert not np.array_equal(exact.numpy(), ObservationBank(learned, "segm", 16).images.numpy())


def test_both_segmentations_cost_one_load(monkeypatch):
    calls = []
    world = learned_like(stand_in_world("FloorPlan420", size=16))

    def fake_load(config, split, describer=None, segmentation=None):
        calls.append((split, segmentation))
        return [world]

    monkeypatch.setattr(pipeline, "load_worlds", fake_load)
    worlds = load_worlds_by_segmentation(load_config("quick"), "train", ["oracle", "learned", "oracle"])
    assert calls == [("train", "learned")] and sorted(worlds) == ["learned", "oracle"]
    assert worlds["learned"] == [world] and worlds["oracle"][0].segmentation is world.class_ids
    calls.clear()
    only = load_worlds_by_segmentation(load_config("quick"), "valtest", ["oracle"])
    assert calls == [("valtest", "oracle")] and only["oracle"] == [world]

    for bad in ([], ["learned", "exact"]):
        with pytest.raises(ValueError, match="segmentations must be"):
            load_worlds_by_segmentation(load_config("quick"), "train", bad)


def test_describer_settings_are_reachable_from_the_run_configuration():
    from esd_lib.config import ConfigError
    from esd_lib.pipeline import make_describer

    base = make_describer(load_config("quick"))
    beam = make_describer(load_config("quick", ["describe.method=beam", "describe.beam_size=2"]))
    assert (beam.method, beam.beam_size) == ("beam", 2) and beam.key != base.key  # another key: rescored
    dense = make_describer(load_config("quick", ["describer=dense", "describe.dense_max_regions=3"]))
    assert dense.max_regions == 3 and dense.min_confidence == 0.4
    with pytest.raises(ConfigError, match="describe.method"):
        load_config("quick", ["describe.method=sample"])
