"""The navigation model: variants, masking, sequence/step agreement, observations."""
import dataclasses

import numpy as np
import pytest
import torch

from esd_lib.agent.actions import NUM_ACTIONS, STOP
from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.policy import (
    START_ACTION,
    NavPolicy,
    Observation,
    ObservationBank,
    PolicyConfig,
    count_weighted_layers,
    observation,
    observe,
    resize_uint8,
    shared_bank,
    world_images,
)
from esd_lib.core.cache import LazyArray
from esd_lib.core.runtime import seed_everything
from esd_lib.sim import segmentation_palette

from worlds import stand_in_world


@pytest.fixture(scope="module")
def world():
    return stand_in_world("FloorPlan420", size=16)


def small(variant="rgb+segm", **kw):
    seed_everything(0)
    return NavPolicy(PolicyConfig(variant=variant, image_size=16, hidden=32, **kw)).eval()


@pytest.mark.parametrize("variant,channels", [("rgb", 3), ("segm", 3), ("rgb+segm", 6)])
def test_variants_are_one_module_with_their_channels(world, variant, channels):
    net = small(variant)
    assert type(net) is NavPolicy and net.config.in_channels == channels
    assert net.cnn.stem[0].in_channels == channels
    assert count_weighted_layers(net) == 10, "stem + 4 blocks x 2 convs + final fc"
    assert [b.conv2.out_channels for b in net.cnn.stages] == [32, 64, 128, 256]
    obs = observe(world, [0, 5, 9], variant)
    assert obs.images.dtype == torch.uint8 and obs.images.shape == (3, channels, 16, 16)
    logits, state = net.step(obs, torch.ones(3, NUM_ACTIONS, dtype=torch.bool), torch.full((3,), START_ACTION))
    assert logits.shape == (3, NUM_ACTIONS) and state[0].shape == (1, 3, 32)


def test_unavailable_actions_get_zero_probability_even_untrained(world):
    net = small()
    v = np.arange(0, world.num_viewpoints, 7)
    mask = torch.from_numpy(world.transitions[v] >= 0)
    assert (~mask).any(), "the room must have walls"
    logits, _ = net.step(observe(world, v, "rgb+segm"), mask, torch.full((len(v),), START_ACTION))
    probs = torch.softmax(logits, -1)
    assert torch.all(probs[~mask] == 0) and torch.isfinite(torch.log_softmax(logits, -1)).all()
    assert torch.allclose(probs.sum(-1), torch.ones(len(v)))
    draws = torch.multinomial(probs, 50, replacement=True, generator=torch.Generator().manual_seed(0))
    assert mask.gather(1, draws).all()


def test_forward_sequence_equals_stepping_and_ignores_padding(world):
    net = small()
    B, T = 3, 5
    rng = np.random.default_rng(0)
    v = rng.integers(0, world.num_viewpoints, (B, T))
    obs = observe(world, v.reshape(-1), "rgb+segm")
    obs_seq = Observation(obs.images.view(B, T, 6, 16, 16), obs.bow.view(B, T, -1))
    mask = torch.from_numpy(world.transitions[v] >= 0)
    prev = torch.from_numpy(np.concatenate([np.full((B, 1), START_ACTION), rng.integers(0, 72, (B, T - 1))], 1))
    with torch.no_grad():
        seq = net.forward_sequence(obs_seq, mask, prev)
        state, steps = None, []
        for t in range(T):
            obs = Observation(obs_seq.images[:, t], obs_seq.bow[:, t])
            logits, state = net.step(obs, mask[:, t], prev[:, t], state)
            steps.append(logits)
        torch.testing.assert_close(seq, torch.stack(steps, 1), rtol=1e-4, atol=1e-4)
        lengths = torch.tensor([5, 2, 3])
        padded = net.forward_sequence(obs_seq, mask, prev, lengths=lengths)
        for b, n in enumerate(lengths.tolist()):
            torch.testing.assert_close(padded[b, :n], seq[b, :n], rtol=1e-4, atol=1e-4)


def test_observations_from_rgb_and_palette(world):
    v = [3, 17]
    both = observation(world, 3, "rgb+segm").images[0]
    assert torch.equal(both[:3], torch.from_numpy(world.rgb[3]).permute(2, 0, 1))
    assert torch.equal(both[3:], torch.from_numpy(segmentation_palette()[world.class_ids[3]]).permute(2, 0, 1))
    bank = ObservationBank([world, world], "segm", 8)
    a, b = bank([1, 0], v), observe([world, world], v, "segm", size=8, world_index=[1, 0])
    assert torch.equal(a.images, b.images) and torch.equal(a.bow, b.bow)
    assert a.images.shape == (2, 3, 8, 8)
    full = world_images(world, "segm")[v].astype(np.float64)
    pooled = full.reshape(2, 3, 8, 2, 8, 2).mean(axis=(3, 5))
    assert np.abs(a.images.numpy() - pooled).max() <= 0.5 + 1e-9, "area resize of 16 -> 8 is a 2x2 mean"


def test_model_resizes_other_image_sizes(world):
    net = small()  # image_size 16: 32 px inputs are area-resized back to 16
    big = observe(world, [0, 1], "rgb+segm")
    up = Observation(torch.nn.functional.interpolate(big.images.float(), scale_factor=2, mode="nearest")
                     .to(torch.uint8), big.bow)
    with torch.no_grad():
        mask = torch.ones(2, 72, dtype=torch.bool)
        a, _ = net.step(big, mask, torch.full((2,), STOP))
        b, _ = net.step(up, mask, torch.full((2,), STOP))
    torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)


def test_a_bank_is_shared_only_for_the_very_same_worlds(world):
    bank = ObservationBank([world], "rgb+segm", 16)
    assert shared_bank(bank, [world], "rgb+segm", 16) is bank
    other = stand_in_world("FloorPlan420", size=16)
    for args in (([other], "rgb+segm", 16), ([world], "rgb", 16), ([world], "rgb+segm", 8),
                 ([world, world], "rgb+segm", 16)):
        new = shared_bank(bank, *args)
        assert new is not bank and len(new.images) == sum(w.num_viewpoints for w in args[0])
    np.testing.assert_array_equal(shared_bank(bank, [other], "rgb+segm", 16).images.numpy(), bank.images.numpy())


def test_resizing_does_not_depend_on_the_chunk(world):
    images = torch.from_numpy(world_images(world, "rgb+segm"))
    whole = resize_uint8(images, 8, chunk=len(images))
    for chunk in (1, 7, 256):
        assert torch.equal(resize_uint8(images, 8, chunk=chunk), whole)


def test_a_bank_stacks_the_transitions_once_and_rollouts_read_them(world):
    other = stand_in_world("FloorPlan407", size=16)
    bank = ObservationBank([world, other], "rgb+segm", 16)
    np.testing.assert_array_equal(bank.transitions, np.concatenate([world.transitions, other.transitions]))
    assert bank.transitions is bank.transitions  # built once
    assert bank.built_from([world, other]) and not bank.built_from([other, world])
    starts = np.array([[0, 3], [1, 5], [1, 40]])
    with_bank = run_episodes(small(), [world, other], starts, observations=bank)
    without = run_episodes(small(), [world, other], starts)
    np.testing.assert_array_equal(with_bank.viewpoints, without.viewpoints)


def test_a_bank_prepares_every_lazy_input_before_it_fills(world):
    events = []

    def lazy(w, name):
        def load():
            events.append(("load", name))
            return w.segmentation if isinstance(w.segmentation, np.ndarray) else np.asarray(w.segmentation)
        return LazyArray(load, w.class_ids.shape, np.uint8, prepare=lambda: events.append(("prepare", name)))

    worlds = [dataclasses.replace(world, segmentation=lazy(world, "a")),
              dataclasses.replace(world, segmentation=lazy(world, "b"))]
    bank = ObservationBank(worlds, "segm", 16)
    assert events == [("prepare", "a"), ("prepare", "b"), ("load", "a"), ("load", "b")]
    assert not any(w.segmentation.loaded for w in worlds)  # read, copied and dropped again
    np.testing.assert_array_equal(bank.images.numpy(), ObservationBank([world, world], "segm", 16).images.numpy())
    events.clear()
    ObservationBank(worlds, "rgb", 16)  # no Segm. input: no segmenter predictions to build
    assert events == []
    worlds[0].segmentation.get()
    worlds[0].prepare_images()  # already in memory: nothing to build
    assert events == [("load", "a")]


def test_a_bank_of_cached_worlds_is_written_once_and_memory_mapped(small_worlds, world_root):
    """Worlds read from the cache keep their bank there: a second bank (another process, a
    worker) maps the same file instead of building and holding its own copy."""
    train = small_worlds[:1]
    first = ObservationBank(train, "rgb+segm", 8)
    files = sorted((world_root / "banks").glob("bank-*.npy"))
    assert len(files) == 1
    written = files[0].stat().st_mtime_ns
    again = ObservationBank(train, "rgb+segm", 8)
    assert first.path == again.path == files[0] and files[0].stat().st_mtime_ns == written  # mapped, not rebuilt
    np.testing.assert_array_equal(again.images.numpy(), world_images(train[0], "rgb+segm", 8))
    np.testing.assert_array_equal(first.images.numpy(), again.images.numpy())
    ObservationBank(train, "rgb", 8)  # another variant, another file
    assert len(sorted((world_root / "banks").glob("bank-*.npy"))) == 2
    in_memory = ObservationBank([dataclasses.replace(train[0], views_key=None)], "rgb+segm", 8)
    assert in_memory.path is None
    np.testing.assert_array_equal(in_memory.images.numpy(), first.images.numpy())
    assert len(sorted((world_root / "banks").glob("bank-*.npy"))) == 2  # no key: nothing written
