"""Solutions of notebook 05's exercises (REINFORCE)."""
import numpy as np
import torch


def ex_05_1(budget, updates):
    row = budget["recipes"]["IL+RL, paper recipe (SGD 1e-3)"]
    return row["val_update"][int(np.argmax(row["val_SoL/s_max"]))]


def returns_of(scores, rho, beta):
    p = np.array(scores) - rho * np.arange(len(scores))
    r = np.diff(p)
    g = np.zeros_like(r)
    running = 0.0
    for t in reversed(range(len(r))):
        running = r[t] + beta * running
        g[t] = running
    return r, g


def ex_05_2(beta, rho=0.05):
    return returns_of([0.5, 0.7, 0.9, 0.9], rho, beta)[1]


def ex_05_3(rho):
    scores = [0.4, 0.45, 0.6, 0.55, 0.8, 0.8]  # four moves, then STOP (the last score repeats)
    return scores, scores[-1] - scores[0] - 5 * rho


def reinforce_update(ep, returns, baseline, config):
    """The REINFORCE loss with the paper's baseline, one number b for every step, and b's
    moving-average update toward the mean return over all the steps taken."""
    mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
    b = torch.as_tensor(baseline, dtype=torch.float32)
    adv = ((returns - b) * mask).detach()  # the same b subtracted from every G_t
    loss = -(adv * ep.log_probs * mask).sum() / len(ep)
    if config.entropy_coef:
        loss = loss - config.entropy_coef * (ep.entropies * mask).sum() / len(ep)
    mean_g = (returns * mask).sum() / mask.sum()  # one mean over every step of every episode
    return loss, config.baseline_decay * b + (1 - config.baseline_decay) * mean_g


def ex_05_4(init, worlds, starts, config):
    return reinforce_update
