"""A third-party agent on ESD-v0: sb3-contrib's MaskablePPO, trained and tested in a few lines. One JSON line.

    .venv/bin/pip install 'sb3-contrib==2.9.2'
    .venv/bin/python benchmarks/train_maskable_ppo.py [--timesteps 2048] [--episodes 8] [--set KEY=VALUE ...]

ESD-v0 is made from its id alone (``gymnasium.make("ESD-v0", preset="quick", split=...)`` builds
the quick preset's worlds from the kit's caches). MaskablePPO's ``MultiInputPolicy`` reads the
Dict observation as it is (a CNN for each of the ``rgb`` and ``segmentation`` images, the ``bow``
ids and ``action_mask`` flattened), and the available actions A_t through the environment's own
``action_masks()`` method: no wrapper. It trains on the train rooms' train starts, then plays
``--episodes`` greedy episodes from test starts of the test rooms, passing ``action_masks`` to
``predict``. Printed: timesteps, training seconds, the test episodes' mean return and mean final
score / s_max (the paper's "score ratio" of the viewpoint where the agent stopped or ran out of steps).

Without the learned segmenter (data/segmenter/segmenter.pt, ``python tools/train_segmenter.py``)
the run uses ``segmentation=oracle`` and says so in the line. This is a smoke test of the API, not
a result: 2048 steps are ~50 episodes, far too few to learn the task.
"""
from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from sb3_contrib import MaskablePPO

import esd_lib  # noqa: F401 - registers ESD-v0
from esd_lib.perception.segmentation import DEFAULT_SEGMENTER


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=2048)
    parser.add_argument("--episodes", type=int, default=8, help="test episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (1 avoids oversubscription)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    overrides = list(args.overrides)
    if not DEFAULT_SEGMENTER.exists() and not any(o.startswith("segmentation=") for o in overrides):
        overrides.append("segmentation=oracle")  # the learned segmenter is not trained on this machine

    env = gym.make("ESD-v0", preset="quick", split="train", overrides=overrides)
    model = MaskablePPO("MultiInputPolicy", env, n_steps=512, batch_size=64, n_epochs=4, seed=args.seed, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    seconds = time.perf_counter() - start

    test = gym.make("ESD-v0", preset="quick", split="test", overrides=overrides)
    returns, ratios = [], []
    for episode in range(args.episodes):
        obs, info = test.reset(seed=args.seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, action_masks=test.get_wrapper_attr("action_masks")(), deterministic=True)
            obs, reward, terminated, truncated, info = test.step(int(action))
            total, done = total + reward, terminated or truncated
        returns.append(total)
        ratios.append(info["score"] / info["s_max"])
    print(json.dumps({"agent": "sb3-contrib MaskablePPO MultiInputPolicy", "env": "ESD-v0 quick",
                      "overrides": overrides, "timesteps": model.num_timesteps, "seconds": round(seconds, 1),
                      "test_episodes": args.episodes, "mean_reward": round(float(np.mean(returns)), 4),
                      "mean_final_score_over_s_max": round(float(np.mean(ratios)), 4)}))


if __name__ == "__main__":
    main()
