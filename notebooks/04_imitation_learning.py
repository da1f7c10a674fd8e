# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 04 · Imitation learning: the policy learns from the expert's demonstrations
#
# room → viewpoints → renders → descriptions and detections → scores → demonstrations → **policy** → episodes → metrics → table
#
# The navigation model of the paper: a ResNet-18 shrunk to 10 weighted layers (one basic block
# per stage, halved channels 32-64-128-256) reads the image, with 3 channels (RGB), 3 (the class
# segmentation, colourised) or 6 (both); the caption's bag of words $L_t$ goes through a trainable
# embedding $W_L$; the state is
#
# $$s_t = [\mathrm{ResNet}(\boldsymbol I_t, \tilde{\boldsymbol I}_t);\ W_L L_t],$$
#
# and an LSTM over the episode outputs the 72 action logits, unavailable actions masked. The
# segmentation $\tilde{\boldsymbol I}_t$ is the learned segmenter's prediction (notebook 00), as the paper's
# comes from PSPNet; one extra row trains on the exact class map ("oracle Segm.") to show what the
# segmenter's errors cost. Imitation learning minimises, over batches of $K$ demonstrations,
#
# $$\mathcal L_\theta = \sum_{k=1}^{K}\sum_{t=1}^{T_k} -\log \pi_\theta(\hat a_{k,t} \mid \hat s_{k,0}, \hat a_{k,0}, \dots, \hat s_{k,t}).$$
#
# The checkpoint kept (`best.pt`) is the epoch with the best SoL / s_max of greedy episodes from the
# **train rooms' held-out starts** (one grid position in 16, never a demonstration start), so
# choosing it never looks at the val/test starts that notebook 06 reports.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
# where the training jobs run: 1 = one after the other in this kernel, with progress bars; N = a local
# dask cluster of N single-threaded worker processes; scheduler = a running dask scheduler's address
workers = 1
scheduler = None

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
import torch

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.episodes import RandomPolicy, StayPolicy, run_episodes
from esd_lib.agent.policy import NavPolicy, ObservationBank, load_policy
from esd_lib.app.plots import best_per_position, plot_room_map, use_style
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.methods import method_colour
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import (
    IL_METHODS,
    best_checkpoint,
    il_jobs,
    load_worlds,
    load_worlds_by_segmentation,
    run_folder,
    run_training_jobs,
    segmentation_of,
)
from esd_lib.train.il import IGNORE, assert_loss_fell, batch_logits, batch_loss, make_batch, policy_config

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
seeds = config.seeds
worlds = load_worlds_by_segmentation(config, "train", [config.segmentation] + [s for _, s in IL_METHODS.values()])
train_worlds = worlds[config.segmentation]
demos = load_demonstrations(train_worlds, config.demos)
select = evaluation_starts(train_worlds, "select")
print(f"{len(demos)} demonstrations ({config.demos.expert} expert) in {len(train_worlds)} train rooms; "
      f"{len(select)} held-out selection starts; seeds {seeds}; IL settings: {config.il}")

# %% [markdown]
# ## The loss, written out
#
# A batch is $K$ demonstrations padded to the longest; the loss is the mean over their real steps
# of $-\log \pi_\theta(\hat a_t \mid \dots)$ (the paper sums; the mean keeps the scale independent
# of $K$, which Adam does not care about). Here it is in two lines, checked against the
# library's `batch_loss` on a batch of an untrained policy.

# %%
def il_loss(logits, targets):
    """logits (K, T, 72), targets (K, T) with IGNORE on padding -> mean -log pi(a_t | history)."""
    logp = torch.log_softmax(logits, dim=-1)
    real = targets != IGNORE
    return -logp[real, targets[real]].mean()


torch.manual_seed(0)
net = NavPolicy(policy_config(config.il))
first_room = train_worlds[:1]  # 8 demonstrations of the first room need only its images
bank = ObservationBank(first_room, config.il.variant, config.il.image_size)
table = bank.transitions  # the transition table, stacked in the order of the bank's rows
first_demos = demos.subset(np.flatnonzero(demos.world_index == 0)[:8])
batch = make_batch(first_demos, np.arange(len(first_demos)), bank, table)
with torch.no_grad():
    mine = il_loss(batch_logits(net, bank, batch), torch.as_tensor(batch["targets"]))
    kit = batch_loss(net, bank, batch)
print(f"{len(first_demos)} demonstrations, {int(batch['valid'].sum())} steps: loss {mine:.4f} (library {kit:.4f}); "
      f"an untrained policy is near log of the available actions, {np.log(batch['mask'][batch['valid']].sum(1)).mean():.2f}")
assert abs(float(mine) - float(kit)) < 1e-5
del bank, batch  # train_il builds its own bank

# %% [markdown]
# ## Training the variants
#
# One model class, parameterised by its input. Each IL row and seed is an independent training
# job (`esd_lib.pipeline.TrainingJob`): with `workers = 1` they run here one after the other, with
# `workers = N` as tasks of a local dask cluster of N single-threaded processes (each job trains on
# one torch thread with its own seed, so the weights are the same either way). The learned
# segmenter's predictions are built first, once, so the jobs share them. The curves show the
# training and held-out demonstration loss and the selection SoL / s_max after each epoch.

# %%
for w in worlds.get("learned", []):
    w.prepare_images()  # build the segmenter's predictions into the cache (not into memory)
jobs = il_jobs(config, run_dir)  # every IL row x seed, each an independent training job
done = run_training_jobs(jobs, workers, scheduler, worlds_of=lambda job: worlds[segmentation_of(job.method, config)])
histories = {}
for job, out in zip(jobs, done):
    history = out["history"]
    assert_loss_fell(history)
    histories[(job.method, job.seed)] = history
    best = int(np.nanargmax([x if x is not None else np.nan for x in history["val_SoL/s_max"]]))
    print(f"{job.method:22s} seed {job.seed}: loss {history['train_loss'][0]:.3f} -> {history['train_loss'][-1]:.3f}, "
          f"best selection SoL/s_max {history['val_SoL/s_max'][best]:.3f} at epoch {best + 1} ({out['seconds']:.0f} s)")

# %%
stay = run_episodes(StayPolicy(), train_worlds, select).summary()
rand = run_episodes(RandomPolicy(), train_worlds, select, greedy=False, seed=0).summary()
fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
for (method, seed), h in histories.items():
    c = method_colour(method)
    axes[0].plot(h["epoch"], h["train_loss"], marker="o", color=c, label=f"{method} s{seed} train")
    axes[0].plot(h["epoch"], h["val_loss"], ls="--", color=c, label=f"{method} s{seed} held-out")
    axes[1].plot(h["epoch"], h["val_SoL/s_max"], marker="o", color=c, label=f"{method} s{seed}")
for name, s in (("Stay", stay), ("Random", rand)):
    axes[1].axhline(s["SoL/s_max"], color=method_colour(name), ls=":", label=name)
axes[0].set(xlabel="epoch", ylabel="cross-entropy")
axes[1].set(xlabel="epoch", ylabel="SoL / s_max, selection starts")
for ax in axes:
    ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5))
fig.tight_layout()

# %% [markdown]
# ## Does it beat chance on its own rooms?
#
# A sanity check of the training itself, on the held-out starts of the train rooms: the best
# checkpoint of IL (RGB+Segm.) must end at better viewpoints than Random and than stopping at
# once. The comparison on unseen val/test rooms is what notebook 06 reports.

# %%
main = load_policy(best_checkpoint(run_dir, "IL (RGB+Segm.)", seeds[0]))
mine = run_episodes(main, train_worlds, select).summary()
print(f"IL (RGB+Segm.) on the selection starts: SoL/s_max {mine['SoL/s_max']:.3f} (NoS {mine['NoS']:.1f}, "
      f"stopped {mine['stopped']:.0%}) vs Stay {stay['SoL/s_max']:.3f} and Random {rand['SoL/s_max']:.3f}")
assert mine["SoL/s_max"] > max(stay["SoL/s_max"], rand["SoL/s_max"])

# %% [markdown]
# ## The trained agent in an unseen room
#
# Greedy episodes of IL (RGB+Segm.) from a few validation starts of a val/test room, drawn on
# the score map (shared scale: score / s_max).

# %%
val_worlds = load_worlds(config, "valtest")
w_idx = min(1, len(val_worlds) - 1)
w = val_worlds[w_idx]
starts = evaluation_starts(val_worlds, "val")
starts = starts[starts[:, 0] == w_idx][:3]
ep = run_episodes(main, val_worlds, starts)
fig, axes = plt.subplots(1, len(starts), figsize=(5 * len(starts), 5.6), squeeze=False)
for i, ax in enumerate(axes[0]):
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score) / w.s_max, vmin=0, vmax=1,
                  trajectory=w.viewpoint(traj), best=w.viewpoint(w.best), label_objects=False,
                  colorbar_label="best score / s_max", legend=i == 0)
    ax.set_title(f"NoS {ep.nos[i]}, SoL {ep.sol[i] / w.s_max:.2f} s_max")
    print(f"start v{starts[i, 1]}: ends at {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()

# %% [markdown]
# ## What limits imitation learning: a measured study
#
# `benchmarks/bench_il_study.py` trains IL (RGB+Segm.) once per setting, changing one at a time
# from the quick preset. Each variant gets two numbers: the **selection** score, greedy SoL / s_max
# on the train rooms' held-out starts (what choices are made by), and the **test** score on the
# val/test rooms' test starts (reported, never used to choose; the gap between the two is what the
# policy fails to carry over to unseen rooms). Its committed result is
# `benchmarks/results/il_study.json`.

# %%
study = json.loads((REPO / "benchmarks" / "results" / "il_study.json").read_text())
rows = {name: row for name, row in study["rows"].items() if "SoL/s_max" in row}
print(f"preset {study['preset']} {' '.join(study['overrides'])}, {study['test_starts']} test starts")
print(f"{'variant':40s} {'select':>7s} {'test':>7s} {'± se':>6s} {'NoS':>5s} {'train s':>8s}")
for name, row in rows.items():
    print(f"{name:40s} {row.get('select_SoL/s_max', np.nan):7.3f} {row['SoL/s_max']:7.3f} {row['SoL/s_max_se']:6.3f} "
          f"{row['NoS']:5.1f} {row.get('train_seconds', np.nan):8.1f}")
names = [n for n in rows if "select_SoL/s_max" in rows[n]]
fig, ax = plt.subplots(figsize=(8, 0.36 * len(names) + 1.2))
y = np.arange(len(names))[::-1]
ax.barh(y + 0.2, [rows[n]["select_SoL/s_max"] for n in names], 0.4, color="#2171b5",
        label="selection (train rooms' held-out starts): chooses")
ax.barh(y - 0.2, [rows[n]["SoL/s_max"] for n in names], 0.4, xerr=[rows[n]["SoL/s_max_se"] for n in names],
        color="#bdbdbd", label="test (val/test rooms): reported only")
for base in ("Stay", "Random"):
    ax.axvline(rows[base]["SoL/s_max"], color=method_colour(base), ls="--", lw=1, label=f"{base}, test")
ax.set_yticks(y, names)
ax.set(xlim=(0.6, 0.9), xlabel="SoL / s_max", title="IL (RGB+Segm.), one change at a time")
ax.legend(loc="lower right", fontsize=8)
fig.tight_layout()
assert rows["preset"]["SoL/s_max"] > max(rows["Stay"]["SoL/s_max"], rows["Random"]["SoL/s_max"])

# %% [markdown]
# The quick preset departs from the paper's protocol in two settings, each chosen by its
# selection score: band targets nearest to the start (`demos.target=nearest`, against the paper's
# uniform draw) and $K = 16$ trajectories per optimiser step (against the paper's 100: on 8 train
# rooms' few hundred demonstrations $K = 100$ leaves a handful of optimiser steps per epoch,
# printed below). The paper preset keeps the paper's protocol. More demonstrations or epochs help
# further on the selection starts, at a proportional cost in time.

# %%
study_config = load_config(study["preset"], study["overrides"])  # the settings the study started from
for name in ("preset", "100 trajectories per step (paper's K)"):
    k = dict(x.split("=") for x in rows[name]["settings"]).get("il.batch_trajectories",
                                                                study_config.il.batch_trajectories)
    print(f"{name}: {rows[name]['demonstrations']} demonstrations, {int(k)} per step: "
          f"{-(-rows[name]['demonstrations'] // int(k))} steps per epoch")
for alternative in ("paper's band target (random)", "100 trajectories per step (paper's K)"):
    sel = {n: rows[n]["select_SoL/s_max"] for n in ("preset", alternative)}
    chosen = max(sel, key=sel.get)
    print(f"preset {sel['preset']:.3f} vs {alternative} {sel[alternative]:.3f} on selection: {chosen} chosen "
          f"(test, not used: {rows['preset']['SoL/s_max']:.3f} vs {rows[alternative]['SoL/s_max']:.3f})")
    assert chosen == "preset", f"the selection starts favour {alternative}: the quick preset should use it"
for name in ("twice the demonstrations", "twice the epochs"):
    gain = rows[name]["select_SoL/s_max"] - rows["preset"]["select_SoL/s_max"]
    print(f"{name}: {gain:+.3f} on selection, {rows[name]['train_seconds'] / rows['preset']['train_seconds']:.1f}x "
          "the training time")

# %% [markdown]
# ## Takeaway
#
# Imitation is supervised learning on the expert's actions: what the policy can learn depends on
# whether the expert's actions follow from what it sees, and on how many gradient steps it gets
# from how many demonstrations. Checkpoints and settings are chosen on starts no table reports.
#
# ## Exercises
#
# 1. Make the expert turn late: `overrides = ["demos.expert=keep-heading"]`, re-run notebooks 03 and
#    04 and compare the selection curves.
# 2. Weight STOP: `overrides = ["il.stop_weight=3"]`. Does the policy stop earlier (NoS) or better?
# 3. Feed the policy 64 px images (`il.image_size=64`): what does it cost in training time, and
#    what does it buy?
