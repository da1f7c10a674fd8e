"""Solutions of notebook 04's exercises (imitation learning)."""
import dataclasses

import numpy as np
import torch

from esd_lib.agent.actions import STOP
from esd_lib.agent.demonstrations import make_demonstrations
from esd_lib.train.il import IGNORE


def ex_04_1(worlds, demos):
    out = {}
    for expert in ("face-motion", "keep-heading"):
        acts = make_demonstrations(worlds, dataclasses.replace(demos, expert=expert)).actions
        acts = acts[acts != STOP]
        out[expert] = float(np.mean(acts % 8 != 0))
    return out


def weighted_loss(logits, targets, stop_weight):
    """Mean over the real steps of -log pi(a_t | history), STOP steps weighing ``stop_weight``."""
    real = targets != IGNORE
    nll = -torch.log_softmax(logits, dim=-1)[real, targets[real]]
    w = torch.where(targets[real] == STOP, float(stop_weight), 1.0)
    return (w * nll).sum() / w.sum()


def ex_04_2(net, bank, batch):
    return weighted_loss


def ex_04_3(net):
    with torch.no_grad():
        return int(net.cnn.stages(net.cnn.stem(torch.zeros(1, net.config.in_channels, 64, 64))).shape[-1])
