"""ESDEnv follows gymnasium's API and the paper's reward, termination and action mask."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from esd_lib.agent.actions import STOP
from esd_lib.agent.env import ESDEnv
from esd_lib.agent.navigation import start_viewpoints
from esd_lib.config import load_config


def test_check_env_passes(small_worlds):
    check_env(ESDEnv(small_worlds), skip_render_check=True)


def test_registered_with_gymnasium(small_worlds):
    env = gym.make("ESD-v0", worlds=small_worlds)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"rgb", "segmentation", "bow", "action_mask"}
    assert obs["action_mask"][STOP] == 1


def test_reset_is_seeded_and_takes_options(small_worlds):
    env = ESDEnv(small_worlds)
    a = env.reset(seed=3)[1]
    b = env.reset(seed=3)[1]
    assert a["viewpoint"] == b["viewpoint"] and a["room_id"] == b["room_id"]
    info = env.reset(options={"room": "FloorPlan426", "viewpoint": 5})[1]
    assert info["room_id"] == "FloorPlan426" and info["viewpoint"] == 5
    with pytest.raises(ValueError, match="not one of this environment's rooms"):
        env.reset(options={"room": "FloorPlan1"})
    with pytest.raises(ValueError, match="outside"):
        env.reset(options={"room": 0, "viewpoint": 10**6})


def test_rewards_telescope_to_the_papers_progress(small_worlds):
    env = ESDEnv(small_worlds, rho=0.01)
    obs, info = env.reset(seed=1, options={"room": 0})
    start_score, total, rng = info["score"], 0.0, np.random.default_rng(0)
    for _ in range(1, 41):
        avail = np.nonzero(obs["action_mask"])[0]
        action = int(rng.choice(avail[avail != STOP]))
        obs, r, terminated, truncated, info = env.step(action)
        total += r
        assert not terminated
        if truncated:
            break
    assert truncated and info["steps"] == 40
    assert total == pytest.approx(info["score"] - start_score - 0.01 * 40, abs=1e-5)


def test_stop_terminates(small_worlds):
    env = ESDEnv(small_worlds)
    env.reset(seed=0)
    _, r, terminated, truncated, info = env.step(STOP)
    assert terminated and not truncated and r == pytest.approx(-0.01)


def test_unavailable_action_is_a_documented_noop_or_raises(small_worlds):
    env = ESDEnv(small_worlds)
    obs, info = env.reset(seed=0)
    # find a viewpoint with an unavailable action
    w = small_worlds[0]
    v = int(np.nonzero((w.transitions < 0).any(axis=1))[0][0])
    obs, info = env.reset(options={"room": 0, "viewpoint": v})
    bad = int(np.nonzero(obs["action_mask"] == 0)[0][0])
    obs, r, terminated, truncated, info = env.step(bad)
    assert info["invalid_action"] and info["viewpoint"] == v and not terminated
    strict = ESDEnv(small_worlds, invalid_action="raise")
    strict.reset(options={"room": 0, "viewpoint": v})
    with pytest.raises(ValueError, match="not available"):
        strict.step(bad)
    with pytest.raises(ValueError, match="outside the 72 actions"):
        strict.step(72)


def test_start_splits(small_worlds):
    env = ESDEnv(small_worlds[1:], starts="test")
    seen = {env.reset(seed=s)[1]["viewpoint"] for s in range(20)}
    assert seen <= set(env.starts[0].tolist())


# ----------------------------------------------------------------------------- ESD-v0 as the ecosystem expects
QUICK = ("segmentation=oracle",)  # data/segmenter/segmenter.pt may not be trained yet; the oracle map needs none


@pytest.fixture(scope="module")
def quick_test_env():
    """ESD-v0 built from its id alone: the quick preset's test rooms and test starts (the kit's caches)."""
    return gym.make("ESD-v0", preset="quick", split="test", overrides=QUICK, render_mode="rgb_array")


def test_make_from_the_id_builds_the_presets_worlds(quick_test_env):
    env = quick_test_env.unwrapped
    config = load_config("quick", QUICK)
    assert isinstance(env, ESDEnv) and [w.room_id for w in env.worlds] == list(config.rooms("valtest"))
    obs, info = quick_test_env.reset(seed=0)
    assert quick_test_env.observation_space.contains(obs)
    w = env.worlds[[x.room_id for x in env.worlds].index(info["room_id"])]
    assert info["viewpoint"] in set(start_viewpoints(w.room, "test").tolist())
    np.testing.assert_array_equal(quick_test_env.render(), obs["rgb"])
    train = gym.make("ESD-v0", preset="quick", split="train", overrides=QUICK)
    assert [w.room_id for w in train.unwrapped.worlds] == list(config.rooms("train"))
    info = train.reset(seed=1)[1]
    w = train.unwrapped.worlds[[x.room_id for x in train.unwrapped.worlds].index(info["room_id"])]
    assert info["viewpoint"] in set(start_viewpoints(w.room, "train").tolist())


def test_make_rejects_a_bad_preset_or_split(small_worlds):
    with pytest.raises(ValueError, match="unknown preset"):
        gym.make("ESD-v0", preset="fast")
    with pytest.raises(ValueError, match="split must be one of"):
        gym.make("ESD-v0", preset="quick", split="valtest")
    with pytest.raises(ValueError, match="needs preset"):
        gym.make("ESD-v0")
    with pytest.raises(ValueError, match="not both"):
        gym.make("ESD-v0", preset="quick", worlds=small_worlds)


def test_action_masks_equal_the_observed_mask(small_worlds):
    env = ESDEnv(small_worlds)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        mask = env.action_masks()
        assert mask.dtype == bool and mask.shape == (72,)
        np.testing.assert_array_equal(mask, obs["action_mask"].astype(bool))
        obs, *_ = env.step(int(rng.choice(np.flatnonzero(mask & (np.arange(72) != STOP)))))
    assert gym.make("ESD-v0", worlds=small_worlds).get_wrapper_attr("action_masks") is not None


def test_render_modes(small_worlds):
    env = ESDEnv(small_worlds, render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == obs["rgb"].shape
    np.testing.assert_array_equal(frame, obs["rgb"])
    assert ESDEnv(small_worlds).render() is None
    assert ESDEnv.metadata["render_modes"] == ["rgb_array"] and ESDEnv.metadata["render_fps"] > 0
    with pytest.raises(ValueError, match="render_mode"):
        ESDEnv(small_worlds, render_mode="human")
    check_env(gym.make("ESD-v0", worlds=small_worlds, render_mode="rgb_array").unwrapped)  # the render check too


@pytest.mark.parametrize("action", [1.7, 1.0, True, np.float32(2.0), np.bool_(True), "1", None])
def test_actions_must_be_integers(small_worlds, action):
    env = ESDEnv(small_worlds)
    env.reset(seed=0)
    with pytest.raises(TypeError, match="action"):
        env.step(action)


def test_numpy_integer_actions_are_fine_and_range_is_checked(small_worlds):
    env = ESDEnv(small_worlds)
    env.reset(seed=0)
    for action in (np.int64(1), np.int32(1), np.uint8(1), np.array(1)):
        env.reset(seed=0)
        env.step(action)
    for action in (-1, 72, np.int64(100)):
        with pytest.raises(ValueError, match="outside the 72 actions"):
            env.step(action)


@pytest.mark.parametrize("kwargs", [{"max_steps": 0}, {"max_steps": -3}, {"max_steps": 2.5}, {"max_steps": True},
                                    {"rho": float("nan")}, {"rho": float("inf")}, {"rho": -float("inf")}])
def test_bad_settings_are_value_errors(small_worlds, kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ESDEnv(small_worlds, **kwargs)


@pytest.mark.parametrize("room", [-1, 2, 10, 0.0, 1.5, True, "0"])
def test_bad_room_option_is_a_value_error(small_worlds, room):
    with pytest.raises(ValueError, match="room"):
        ESDEnv(small_worlds).reset(options={"room": room})


@pytest.mark.parametrize("viewpoint", [-1, 10**6, 2.0, "5", True])
def test_bad_viewpoint_option_is_a_value_error(small_worlds, viewpoint):
    with pytest.raises(ValueError, match="viewpoint"):
        ESDEnv(small_worlds).reset(options={"room": 0, "viewpoint": viewpoint})


def test_numpy_integer_options_are_fine(small_worlds):
    info = ESDEnv(small_worlds).reset(options={"room": np.int64(1), "viewpoint": np.int32(3)})[1]
    assert info["room_id"] == small_worlds[1].room_id and info["viewpoint"] == 3


def test_step_after_the_episode_ended_raises(small_worlds):
    env = ESDEnv(small_worlds)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(STOP)  # before the first reset
    env.reset(seed=0)
    assert env.step(STOP)[2]  # terminated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(STOP)
    short = ESDEnv(small_worlds, max_steps=2)
    obs, _ = short.reset(seed=0)
    move = int(np.flatnonzero(obs["action_mask"] & (np.arange(72) != STOP))[0])
    assert not short.step(move)[3]
    assert short.step(move)[3]  # truncated
    with pytest.raises(RuntimeError, match="reset"):
        short.step(move)
    short.reset(seed=0)
    short.step(move)  # a new episode runs again


@pytest.mark.parametrize("options, message", [
    ({"rooms": 0}, r"unknown reset option\(s\) \['rooms'\]; the options are \['room', 'viewpoint'\]"),
    ({"room": 0, "seed": 3}, r"unknown reset option\(s\) \['seed'\]"),
    ([("room", 0)], "options must be a dict with keys"),
])
def test_unknown_reset_options_are_value_errors(small_worlds, options, message):
    env = ESDEnv(small_worlds)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options=options)
    assert env.reset(seed=0, options={})[1]["steps"] == 0


@pytest.mark.parametrize("kwargs, error, message", [
    ({"max_steps": 0}, ValueError, "max_steps must be an integer >= 1, got 0"),
    ({"max_steps": -3}, ValueError, "max_steps must be an integer >= 1"),
    ({"max_steps": 2.5}, ValueError, "max_steps must be an integer >= 1"),
    ({"rho": float("nan")}, ValueError, "rho must be a finite number"),
    ({"starts": "everywhere"}, ValueError, "starts must be one of"),
    ({"max_step": 10}, TypeError, r"unknown argument\(s\) \['max_step'\]"),
])
def test_make_checks_its_arguments_before_building_any_world(monkeypatch, kwargs, error, message):
    import esd_lib.pipeline as pipeline

    monkeypatch.setattr(pipeline, "load_worlds", lambda *a, **k: pytest.fail("no world may be built"))
    with pytest.raises(error, match=message):
        gym.make("ESD-v0", preset="quick", split="train", **kwargs)
