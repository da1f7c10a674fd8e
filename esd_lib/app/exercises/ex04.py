"""The exercises of notebook 04, imitation learning: each a judge registered with its hints."""
from __future__ import annotations

import dataclasses

import numpy as np
import torch

from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.app.exercises_registry import as_float, exercise
from esd_lib.train.il import batch_logits, batch_loss


def expert_turn_share(demos) -> float:
    """Share of the demonstrations' steps (STOP excluded) at which the expert turns."""
    acts = demos.actions[demos.actions != 0]
    return float(np.mean(acts % 8 != 0))


@exercise("04.1", "for each expert, the share of demonstration steps (STOP excluded) at which it turns",
          "{expert: mean(a % 8 != 0 over the actions a != STOP)} of make_demonstrations(worlds, replace(config.demos, "
          "expert=expert))")
def _04_1(answer, worlds, demos):
    kit = {e: expert_turn_share(make_demonstrations(worlds, dataclasses.replace(demos, expert=e)))
           for e in ("face-motion", "keep-heading")}
    mine = {str(k): as_float(v) for k, v in dict(answer).items()}
    if set(mine) == set(kit) and all(abs(mine[e] - kit[e]) < 1e-6 for e in kit):
        return True, ("the expert turns at " + ", ".join(f"{v:.0%} of {e}'s steps" for e, v in kit.items())
                      + ": what the policy must learn to imitate")
    return False, "not the two experts' turning shares (keys 'face-motion' and 'keep-heading')"


@exercise("04.2", "the IL loss with a STOP weight: loss(logits, targets, stop_weight), as batch_loss",
          "nll = -log_softmax(logits)[target] on the real steps (targets != IGNORE); weight STOP (action 0) steps "
          "by stop_weight; sum(w nll) / sum(w)")
def _04_2(answer, net, bank, batch):
    with torch.no_grad():
        logits = batch_logits(net, bank, batch)
        targets = torch.as_tensor(batch["targets"])
        for w in (1.0, 3.0):
            mine, kit = float(answer(logits, targets, w)), float(batch_loss(net, bank, batch, stop_weight=w))
            if abs(mine - kit) > 1e-5:
                return False, f"stop_weight={w:g}: yours {mine:.5f}, batch_loss {kit:.5f}"
    return True, "equal to esd_lib.train.il.batch_loss with stop_weight 1 and 3"


@exercise("04.3", "the spatial size of the ResNet's last feature map at 64 px input (with policy.image_size=64)",
          "net.cnn.stages(net.cnn.stem(torch.zeros(1, C, 64, 64))).shape[-1]; compare with 32 px")
def _04_3(answer, net):
    c = net.config.in_channels
    with torch.no_grad():
        side = {s: int(net.cnn.stages(net.cnn.stem(torch.zeros(1, c, s, s))).shape[-1]) for s in (32, 64)}
    if int(answer) == side[64]:
        return True, (f"{side[64]} x {side[64]} at 64 px against {side[32]} x {side[32]} at 32 px: four times the "
                      "pixels (and about four times the CNN time) buy a final map with some layout left")
    return False, f"{answer} is not the side of the final map at 64 px"
