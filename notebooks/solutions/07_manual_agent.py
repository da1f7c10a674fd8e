"""Solutions of notebook 07's exercises (the manual agent)."""
import numpy as np

from esd_lib.agent.episodes import run_episodes


def ex_07_1(model):
    if not model.done:
        model.stop()
    return float(model.world.score[model.viewpoint] / model.world.s_max)


def ex_07_2(policy, worlds, start, max_steps=10):
    return bool(run_episodes(policy, worlds, np.asarray([start]), T=max_steps).stopped[0])


def ex_07_3(world):
    return int(np.ptp(np.asarray(world.score).reshape(-1, 8), axis=1).argmax())


def colours(world):
    return np.asarray(world.score).reshape(-1, 8).max(axis=1) / world.s_max


def ex_07_4(world):
    return colours
