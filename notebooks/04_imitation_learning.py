# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 04 · Imitation learning: three input variants
#
# room → viewpoints → renders → descriptions and detections → scores → demonstrations → **policy** → episodes → metrics → table
#
# The navigation model of the paper: a ResNet-18 shrunk to 10 weighted layers (one basic block
# per stage, halved channels 32-64-128-256) reads the image, with 3 channels (RGB), 3 (the class
# segmentation, colourised) or 6 (both); the caption's bag of words $L_t$ goes through a trainable
# embedding $W_L$; the state is
#
# $$s_t = [\mathrm{ResNet}(\bm I_t, \tilde{\bm I}_t);\ W_L L_t],$$
#
# and an LSTM over the episode outputs the 72 action logits, unavailable actions masked. Imitation
# learning minimises, over batches of $K$ demonstration trajectories (about 100 in the paper),
#
# $$\mathcal L_\theta = \sum_{k=1}^{K}\sum_{t=1}^{T_k} -\log \pi_\theta(\hat a_{k,t} \mid \hat s_{k,0}, \hat a_{k,0}, \dots, \hat s_{k,t}).$$
#
# Training is resumable: every epoch writes `last.pt` atomically, and the best epoch by validation
# SoL (greedy episodes from the validation starts of the val/test rooms) is kept as `best.pt`.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.episodes import all_starts, random_baseline, run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.app.plots import best_per_position, plot_room_map
from esd_lib.config import load_config
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import IL_VARIANTS, best_checkpoint, checkpoint_dir, load_worlds, run_folder
from esd_lib.train.il import assert_loss_fell, compare_to_random, train_il

config = load_config(preset, overrides)
seeds = config.seeds
run_dir = run_folder(run_dir)
train_worlds = load_worlds(config, "train")
val_worlds = load_worlds(config, "valtest")
demos = load_demonstrations(train_worlds, config.demos)
val_starts = evaluation_starts(val_worlds, "val")
print(f"{len(demos)} demonstrations in {len(train_worlds)} train rooms; {len(val_starts)} validation starts "
      f"in {len(val_worlds)} val/test rooms; seeds {seeds}")

# %% [markdown]
# ## Training the three variants
#
# One model class, parameterised by its input. The preset sets the epochs; the curves show the
# training and held-out demonstration loss and the validation SoL after each epoch.

# %%
histories = {}
for method, variant in IL_VARIANTS.items():
    for seed in seeds:
        il_config = dataclasses.replace(config.il, variant=variant, seed=seed)
        policy, history = train_il(train_worlds, demos, val_worlds, val_starts, il_config,
                                   run_dir=checkpoint_dir(run_dir, method, seed))
        assert_loss_fell(history)
        histories[(method, seed)] = history
        print(f"{method:16s} seed {seed}: loss {history['train_loss'][0]:.3f} -> {history['train_loss'][-1]:.3f}, "
              f"best val SoL {max(x for x in history['val_SoL'] if x is not None):.4f}")

# %%
fig, axes = plt.subplots(1, 2, figsize=(11, 3.5))
for (method, seed), h in histories.items():
    axes[0].plot(h["epoch"], h["train_loss"], marker="o", label=f"{method} s{seed} train")
    axes[0].plot(h["epoch"], h["val_loss"], ls="--", label=f"{method} s{seed} held-out")
    axes[1].plot(h["epoch"], h["val_SoL"], marker="o", label=f"{method} s{seed}")
rand = random_baseline(val_worlds, val_starts, seed=0).summary()
axes[1].axhline(rand["SoL"], color="k", ls=":", label="Random")
axes[0].set_xlabel("epoch")
axes[0].set_ylabel("cross-entropy")
axes[0].legend(fontsize=6)
axes[1].set_xlabel("epoch")
axes[1].set_ylabel("validation SoL")
axes[1].legend(fontsize=6)
fig.tight_layout()

# %% [markdown]
# ## Does it beat chance?
#
# The library asserts on results: a policy must beat the random policy's SoL on the starts of its
# own training rooms (a sanity check that it learned the demonstrations): on the paper preset the
# RGB+Segm. policy itself, on the quick preset (a minute of training on 8 rooms, where a policy that
# stops too early is common) the best of the three. The comparison on unseen val/test rooms is what
# notebook 06 reports.

# %%
train_starts = all_starts(train_worlds, "train")
sample = train_starts[np.random.default_rng(0).choice(len(train_starts), size=min(400, len(train_starts)), replace=False)]
checked = ["IL (RGB+Segm.)"] if config.name == "paper" else list(IL_VARIANTS)
gains = {}
for method in checked:
    out = compare_to_random(load_policy(best_checkpoint(run_dir, method, seeds[0])), train_worlds, sample)
    gains[method] = out["SoL_gain"]
    print(f"{method:16s} train-room SoL {out['policy']['SoL']:.4f} (NoS {out['policy']['NoS']:.1f}) "
          f"vs Random {out['random']['SoL']:.4f} (NoS {out['random']['NoS']:.1f})")
assert max(gains.values()) > 0, f"no IL policy beats the random policy on its own training rooms: {gains}"
best = load_policy(best_checkpoint(run_dir, "IL (RGB+Segm.)", seeds[0]))

# %% [markdown]
# ## The trained agent in an unseen room
#
# Greedy episodes of IL (RGB+Segm.) from a few validation starts of a val/test room, drawn on
# the score map (red: the path, star: the best viewpoint).

# %%
w_idx = min(1, len(val_worlds) - 1)
w = val_worlds[w_idx]
starts = val_starts[val_starts[:, 0] == w_idx][:3]
ep = run_episodes(best, val_worlds, starts)
fig, axes = plt.subplots(1, len(starts), figsize=(5 * len(starts), 5), squeeze=False)
for i, ax in enumerate(axes[0]):
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score), trajectory=w.viewpoint(traj),
                  best=w.viewpoint(w.best), label_objects=False)
    ax.set_title(f"NoS {ep.nos[i]}, SoL {ep.sol[i]:.3f} (s_max {w.s_max:.3f})")
    print(f"start v{starts[i, 1]}: ends at {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()
