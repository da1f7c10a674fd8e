"""The exercises of notebook 06, the table: each a judge registered with its hints."""
from __future__ import annotations

import numpy as np

from esd_lib.agent.demonstrations import expert_actions
from esd_lib.agent.yardsticks import look_around
from esd_lib.app.exercises_registry import as_float, as_names, exercise
from esd_lib.config import load_config
from esd_lib.evaluation.caption_metrics import ALL_METRICS


@exercise("06.1", "the set of table columns that meteor=false leaves out",
          "esd_lib.evaluation.caption_metrics.ALL_METRICS against the metrics the notebook keeps with meteor=false")
def _06_1(answer):
    if load_config("quick", ["meteor=false"]).meteor:
        raise RuntimeError("meteor=false leaves METEOR in the table: the check and the setting disagree")
    kept = tuple(m for m in ALL_METRICS if m != "METEOR")  # as notebooks 06 and 08 choose them
    lost = set(ALL_METRICS) - set(kept)
    if as_names(answer, '{"BLEU-4"}') == lost:
        return True, f"only {', '.join(sorted(lost))} goes; SoL, NoS and the other caption metrics do not change"
    return False, f"{sorted(set(answer))} is not what meteor=false leaves out"


@exercise("06.2", "the index i (in ep) of the best learned row's test episode that ends lowest relative to s_max",
          "relative to s_max means each episode's final score (SoL) over its room's best score; ep holds both, "
          "one entry per episode",
          "np.argmin(ep.sol / ep.s_max); then read its instructions and its first and last captions")
def _06_2(answer, ep, worlds):
    rel = ep.sol / ep.s_max
    i = int(np.argmin(rel))
    if int(answer) != i and rel[int(answer)] > rel[i] + 1e-9:
        return False, f"episode {answer} ends at {rel[int(answer)]:.2f} s_max; one ends lower"
    w = worlds[int(ep.world_index[i])]
    last = ep.trajectory(i)[-1]
    return True, (f"episode {i} in {w.room_id} ends at {rel[i]:.2f} s_max after {ep.nos[i]} steps, at "
                  f"{str(w.scores.captions[last])!r}; the room's best reads {str(w.scores.captions[w.best])!r}")


@exercise("06.3", "SoL/s_max of IL (RGB+oracle Segm.) minus that of IL (RGB+Segm.)",
          "both rows are in this notebook's results (a dict from method name to its columns); the two differ only "
          "in the segmentation channels the policy reads",
          "results['IL (RGB+oracle Segm.)']['SoL/s_max'] - results['IL (RGB+Segm.)']['SoL/s_max']")
def _06_3(answer, results):
    gap = results["IL (RGB+oracle Segm.)"]["SoL/s_max"] - results["IL (RGB+Segm.)"]["SoL/s_max"]
    if abs(as_float(answer) - gap) < 1e-6:
        return True, (f"{gap:+.3f}: the exact segmentation " + ("helps" if gap > 0 else "does not help")
                      + " on this run (see the paired interval above before reading much into it)")
    return False, f"{as_float(answer):+.4f} is not the difference of the two rows"


@exercise("06.4", "Look around written out: look_around(world, start) -> its actions (7 turns, a turn back, STOP)",
          "turn right (action_index(Move.NONE, 1)) 7 times via w.transitions, note w.score of each view, turn to the "
          "best one seen (first on ties) by the fewest turns, STOP")
def _06_4(answer, worlds, starts, results=None):
    starts = np.asarray(starts).reshape(-1, 2)
    if not len(starts):
        return False, "no starts to compare on: pass the notebook's starts"
    ends = []
    for wi, v in starts:
        w = worlds[int(wi)]
        mine, kit = [int(a) for a in answer(w, int(v))], look_around(w, int(v))
        if mine != kit:
            return False, f"from v{v} in {w.room_id}: yours {mine}, the library's {kit}"
        end = int(v)
        for a in kit[:-1]:
            end = int(w.transitions[end, a])
        ends.append(w.score[end] / w.s_max)
    msg = f"the library's actions from all {len(ends)} starts; mean SoL/s_max {np.mean(ends):.4f}"
    if results is not None and "Look around" in results:
        msg += f" (the table's row: {results['Look around']['SoL/s_max']:.4f})"
    return True, msg


@exercise("06.5", "the share of the test starts at which the imitator's first action is one the expert may take",
          "the expert's allowed first actions at a start are esd_lib.agent.demonstrations.expert_actions(world, "
          "start), a bool array over the 72 actions; the imitator's first action is episodes.actions[:, 0]",
          "allowed = np.stack([expert_actions(worlds[w], v) for w, v in starts]); "
          "allowed[np.arange(len(starts)), episodes.actions[:, 0]].mean()")
def _06_5(answer, episodes, worlds, starts):
    starts = np.asarray(starts).reshape(-1, 2)
    allowed = np.stack([expert_actions(worlds[int(w)], int(v)) for w, v in starts])
    agreement = float(allowed[np.arange(len(starts)), episodes.actions[:, 0]].mean())
    if abs(as_float(answer) - agreement) < 1e-6:
        return True, (f"{agreement:.3f}: the imitator copies the expert's first move at {agreement:.0%} of the "
                      "starts. The expert knows where the band is; the imitator sees one view, and views that "
                      "look alike want different moves, so it loses to Look around, which needs no such knowledge")
    return False, f"{as_float(answer):.4f} is not the share of starts where the first action is one the expert allows"
