# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 05 · Fine-tuning with REINFORCE
#
# room → viewpoints → renders → descriptions and detections → scores → demonstrations → **policy** → episodes → metrics → table
#
# Imitation gives a good start; the paper then optimises the score the agent actually reaches with
# REINFORCE. The progress at step $t$ is the score of the current view minus a time penalty,
#
# $$p_t = \mathrm{score}(\bm I_t) - \rho\, t, \qquad r_t = p_t - p_{t-1}, \qquad \rho = 0.01,$$
#
# so a return telescopes to "final score minus start score minus $\rho$ times the steps". With
# discounted returns $G_t = \sum_{k \ge t} \beta^{k-t} r_k$ ($\beta = 0.99$, $T = 40$) and a
# moving-average baseline $b_t$, the gradient step (SGD, learning rate $10^{-3}$) follows
#
# $$\nabla_\theta J \approx \frac{1}{N}\sum_{n}\sum_t (G^n_t - b_t)\,\nabla_\theta \log \pi_\theta(a^n_t \mid \text{history}).$$
#
# Three runs: **IL+RL** (the paper's recipe from the IL (RGB+Segm.) checkpoint), **RL** (the same
# recipe from scratch) and, because the paper's recipe barely moves an IL policy (the paper saw
# +0.004 SoL), an option the literature suggests: an entropy bonus, Adam and twice the episodes.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from esd_lib.agent.episodes import all_starts, run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.app.plots import best_per_position, plot_room_map
from esd_lib.config import load_config
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import best_checkpoint, checkpoint_dir, load_worlds, run_folder
from esd_lib.train.rl import train_rl

config = load_config(preset, overrides)
seeds = config.seeds
run_dir = run_folder(run_dir)
train_worlds = load_worlds(config, "train")
val_worlds = load_worlds(config, "valtest")
train_starts = all_starts(train_worlds, "train")
val_starts = evaluation_starts(val_worlds, "val")
paper = config.rl
tuned = dataclasses.replace(paper, optimizer="adam", lr=1e-4, entropy_coef=0.01,
                            episodes_per_update=2 * paper.episodes_per_update)
print("paper recipe:", paper)

# %%
runs = {}
for seed in seeds:
    il_ckpt = best_checkpoint(run_dir, "IL (RGB+Segm.)", seed)
    for method, rl_config, init in [("IL+RL (RGB+Segm.)", paper, il_ckpt),
                                 ("RL (RGB+Segm.)", paper, None),
                                 ("IL+RL (RGB+Segm.), entropy + Adam", tuned, il_ckpt)]:
        policy, history = train_rl(train_worlds, train_starts, val_worlds, val_starts,
                                   dataclasses.replace(rl_config, seed=seed), run_dir=checkpoint_dir(run_dir, method, seed),
                                   init=init)
        runs[(method, seed)] = history
        print(f"{method:36s} seed {seed}: mean return {np.mean(history['mean_return'][:5]):+.3f} -> "
              f"{np.mean(history['mean_return'][-5:]):+.3f}, val SoL {history['val_SoL'][0]:.4f} -> {history['val_SoL'][-1]:.4f}")

# %% [markdown]
# ## Returns, the baseline and validation SoL

# %%
fig, axes = plt.subplots(1, 3, figsize=(15, 3.5))
for (method, seed), h in runs.items():
    axes[0].plot(h["update"], h["mean_return"], label=f"{method} s{seed}", alpha=0.8)
    axes[1].plot(h["update"], h["baseline"], label=f"{method} s{seed}")
    axes[2].plot(h["val_update"], h["val_SoL"], marker="o", label=f"{method} s{seed}")
for ax, title in zip(axes, ["mean return G_0 per update", "moving-average baseline b_0", "validation SoL"]):
    ax.set_title(title)
    ax.set_xlabel("update")
    ax.legend(fontsize=6)
fig.tight_layout()
assert all(np.isfinite(h["mean_return"]).all() for h in runs.values())

# %% [markdown]
# ## Before and after
#
# The same validation starts, greedy, with the IL policy and with its REINFORCE fine-tuning.

# %%
seed = seeds[0]
before = load_policy(best_checkpoint(run_dir, "IL (RGB+Segm.)", seed))
after = load_policy(best_checkpoint(run_dir, "IL+RL (RGB+Segm.)", seed))
w_idx = 0
w = val_worlds[w_idx]
starts = val_starts[val_starts[:, 0] == w_idx][:2]
fig, axes = plt.subplots(2, len(starts), figsize=(5 * len(starts), 10), squeeze=False)
for row, (name, pol) in enumerate([("IL", before), ("IL+RL", after)]):
    ep = run_episodes(pol, val_worlds, starts)
    for i in range(len(starts)):
        plot_room_map(w.room, ax=axes[row, i], values=best_per_position(w.score), trajectory=w.viewpoint(ep.trajectory(i)),
                      best=w.viewpoint(w.best), label_objects=False)
        axes[row, i].set_title(f"{name}: NoS {ep.nos[i]}, SoL {ep.sol[i]:.3f}")
fig.tight_layout()
for name, pol in [("IL", before), ("IL+RL", after)]:
    print(name, run_episodes(pol, val_worlds, val_starts).summary())
