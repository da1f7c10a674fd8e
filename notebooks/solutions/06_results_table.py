"""Solutions of notebook 06's exercises (the results table)."""
import numpy as np

from esd_lib.agent.actions import STOP, Move, action_index
from esd_lib.agent.demonstrations import expert_actions


def ex_06_1():
    return {"METEOR"}


def ex_06_2(ep, worlds):
    return int(np.argmin(ep.sol / ep.s_max))


def ex_06_3(results):
    return results["IL (RGB+oracle Segm.)"]["SoL/s_max"] - results["IL (RGB+Segm.)"]["SoL/s_max"]


def look_around(w, start):
    """Seven 45° turns, then the fewest turns back to the best view seen (the first on ties), STOP."""
    turn = action_index(Move.NONE, 1)
    v, seen, actions = start, [start], []
    for _ in range(7):
        v = int(w.transitions[v, turn])
        seen.append(v)
        actions.append(turn)
    best = max(seen, key=lambda u: w.score[u])  # max keeps the first of equal scores
    k = (best % 8 - v % 8) % 8  # turns right needed from the current heading
    if k:
        actions.append(action_index(Move.NONE, k))
    return actions + [STOP]


def ex_06_4(worlds, starts, results=None):
    return look_around


def ex_06_5(episodes, worlds, starts):
    allowed = np.stack([expert_actions(worlds[w], v) for w, v in starts])
    return float(allowed[np.arange(len(starts)), episodes.actions[:, 0]].mean())
