"""The numbers the paper gives, each defined once (Tan et al., *Towards Embodied Scene Description*).

Everything else the kit needs is a setting of the run configuration (:mod:`esd_lib.config`),
whose defaults refer to these constants where the paper fixes a value.
"""
from __future__ import annotations

#: Delta_m: metres between neighbouring grid points ("Action Space").
GRID_STEP = 0.25
#: Delta_r: degrees of one rotation step ("Action Space").
ROTATION_STEP = 45
#: Headings per grid point (360 / Delta_r).
NUM_HEADINGS = 360 // ROTATION_STEP
#: T: the longest episode, in steps ("Fine-Tuning with Reinforcement Learning").
T = 40
#: rho: time penalty of the progress p_t = score(I_t) - rho * t.
RHO = 0.01
#: beta: discount of the returns.
BETA = 0.99
#: Learning rate of REINFORCE's SGD.
RL_LR = 1e-3
#: gamma: targets and annotations are the viewpoints scoring in [gamma * s_max, s_max].
GAMMA = 0.95
#: Train rooms per category ("Dataset": 25 train, 5 val/test of each category's 30).
NUM_TRAIN_PER_CATEGORY = 25
#: Side of the blocks of grid points in a val/test room: one point per block is a validation
#: start, the other 15 are test starts ("Dataset").
START_BLOCK = 4
