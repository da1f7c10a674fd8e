"""ESDEnv follows gymnasium's API and the paper's reward, termination and action mask."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from esd_lib.agent.actions import STOP
from esd_lib.agent.env import ESDEnv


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
