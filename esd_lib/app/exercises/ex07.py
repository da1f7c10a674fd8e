"""The exercises of notebook 07, the manual agent: each a judge registered with its hints."""
from __future__ import annotations

import numpy as np

from esd_lib.agent.episodes import run_episodes
from esd_lib.app.exercises_registry import as_float, close_to, exercise
from esd_lib.app.plots import best_per_position


@exercise("07.1", "after you pressed Stop: your share of s_max where you stopped",
          "model.world.score[model.viewpoint] / model.world.s_max once the episode is done")
def _07_1(answer, model):
    if not model.done:
        return False, "the episode is still running: press Stop (or model.stop()) first"
    share = float(model.world.score[model.viewpoint] / model.world.s_max)
    if abs(as_float(answer) - share) < 1e-3:
        s = model.summary() or {}
        pol = (s.get("policy") or {}).get("percent")
        return True, f"you stopped at {share:.0%} of s_max" + (f"; the policy reaches {pol:.0f}% from your start"
                                                              if pol is not None else "")
    return False, f"{as_float(answer):.3f} is not the score where you stopped over s_max"


@exercise("07.2", "does the policy stop on its own within max_steps = 10 from the start (True/False)",
          "run the policy from that start with a cap of 10 steps instead of the app's max_steps; the Episodes "
          "that esd_lib.agent.episodes.run_episodes returns say which episodes ended by STOP",
          "run_episodes(policy, worlds, [[world_index, start]], T=10).stopped[0]")
def _07_2(answer, policy, worlds, start, max_steps=10):
    ep = run_episodes(policy, worlds, np.asarray([start]), T=max_steps)
    if bool(answer) == bool(ep.stopped[0]):
        return True, (f"it {'stops' if ep.stopped[0] else 'is cut off'} after {ep.nos[0]} steps, at "
                      f"{ep.sol[0] / ep.s_max[0]:.2f} s_max")
    return False, "look again: run it from that start with max_steps = 10"


@exercise("07.3", "the position whose headings differ most (best minus worst score over its 8 headings)",
          "viewpoint v is position v // 8 facing heading v % 8: lay the scores out as a (positions, 8) table and "
          "compare each row's best with its worst",
          "np.ptp(world.score.reshape(-1, 8), axis=1).argmax()")
def _07_3(answer, world):
    spread = np.ptp(np.asarray(world.score).reshape(-1, 8), axis=1)
    p = int(answer)
    if abs(spread[p] - spread.max()) < 1e-9:
        h = np.asarray(world.score).reshape(-1, 8)[p]
        return True, (f"position {p}: heading {int(h.argmax()) * 45}° scores {h.max() / world.s_max:.2f} s_max, "
                      f"{int(h.argmin()) * 45}° {h.min() / world.s_max:.2f}")
    return False, f"position {p}'s headings differ by {spread[p]:.3f}; the largest spread is {spread.max():.3f}"


@exercise("07.4", "the map's colours written out: colours(world) -> (P,) best heading's score / s_max per position",
          "reshape the (V,) scores to (P, 8) (v = p * 8 + h), take the max over headings, divide by s_max")
def _07_4(answer, world):
    kit = best_per_position(world.score) / world.s_max
    if close_to(answer(world), kit, 1e-6):
        return True, f"equal to esd_lib.app.plots.best_per_position / s_max on {len(kit)} positions of {world.room_id}"
    return False, "differs from best_per_position(world.score) / world.s_max"
