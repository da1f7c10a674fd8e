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
#
# Beyond the paper, the same notebook trains the kit's own agent, *Learned (kit recipe)*: a network
# that predicts the scores one step ahead, so that after looking around the agent can walk to a view
# its start cannot show (last section).

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
# where the training jobs run: 1 = one after the other in this kernel, with progress bars;
# N = a local dask cluster of N single-threaded worker processes; scheduler = a running dask
# scheduler's address
workers = 1
scheduler = None

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import display

from esd_lib.agent.demonstrations import load_demonstrations
from esd_lib.agent.episodes import RandomPolicy, StayPolicy, run_episodes
from esd_lib.agent.lookahead import lookahead_targets
from esd_lib.agent.policy import NavPolicy, ObservationBank, load_policy
from esd_lib.agent.yardsticks import LookAroundPolicy
from esd_lib.app.plots import (
    best_per_position,
    clipped_scale,
    map_grid,
    plot_room_map,
    run_styles,
    use_style,
)
from esd_lib.app.tables import Table
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.core.runtime import seed_everything
from esd_lib.evaluation.methods import REGISTRY, method_colour
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import (
    IL_METHODS,
    best_checkpoint,
    il_jobs,
    job_time,
    load_method_policy,
    load_worlds,
    load_worlds_by_segmentation,
    predict_segmentations,
    run_folder,
    run_training_jobs,
    segmentation_of,
)
from esd_lib.train.il import IGNORE, assert_loss_fell, batch_logits, batch_loss, make_batch
from esd_lib.train.lookahead import masked_mse

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
seeds = config.seeds
# the learned Segm. input of the train rooms, once
predict_segmentations(config, "train", workers, scheduler)
worlds = load_worlds_by_segmentation(config, "train",
                                     [config.segmentation] + [s for _, s in IL_METHODS.values()])
train_worlds = worlds[config.segmentation]
demos = load_demonstrations(train_worlds, config.demos)
select = evaluation_starts(train_worlds, "select")
print(f"{len(demos)} demonstrations ({config.demos.expert} expert) in {len(train_worlds)} train "
      f"rooms; {len(select)} held-out selection starts; seeds {seeds}; IL settings: {config.il}")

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


seed_everything(0)
net = NavPolicy(config.policy)
first_room = train_worlds[:1]  # 8 demonstrations of the first room need only its images
bank = ObservationBank(first_room, config.policy.variant, config.policy.image_size)
table = bank.transitions  # the transition table, stacked in the order of the bank's rows
first_demos = demos.subset(np.flatnonzero(demos.world_index == 0)[:8])
batch = make_batch(first_demos, np.arange(len(first_demos)), bank, table)
with torch.no_grad():
    mine = il_loss(batch_logits(net, bank, batch), torch.as_tensor(batch["targets"]))
    kit = batch_loss(net, bank, batch)
print(f"{len(first_demos)} demonstrations, {int(batch['valid'].sum())} steps: loss {mine:.4f} "
      f"(library {kit:.4f}); an untrained policy is near log of the available actions, "
      f"{np.log(batch['mask'][batch['valid']].sum(1)).mean():.2f}")
assert abs(float(mine) - float(kit)) < 1e-5

# %% [markdown]
# ## The forward pass, written out
#
# One demonstration of the first room through an untrained policy, step by step. The image is
# scaled to roughly zero mean and unit scale and read by the ResNet; the caption's bag of words
# $L_t$ is averaged through the embedding $W_L$; the previous action $a_{t-1}$ (a start token at
# $t = 0$) through its own embedding $E$:
#
# $$s_t = [\mathrm{ResNet}(\boldsymbol I_t, \tilde{\boldsymbol I}_t);\ W_L L_t;\ E\, a_{t-1}].$$
#
# The LSTM's gates and state, with PyTorch's weight layout (input, forget, cell, output):
#
# $$\begin{pmatrix} i \\ f \\ g \\ o \end{pmatrix} = W_{ih} s_t + W_{hh} h_{t-1} + b, \quad
#   c_t = \sigma(f) \odot c_{t-1} + \sigma(i) \odot \tanh(g), \quad h_t = \sigma(o) \odot \tanh(c_t),$$
#
# and the logits $W h_t + b$ with every action outside $A_t$ set to the lowest float (probability
# exactly 0). The result must equal `NavPolicy.step` run step by step with its state, and
# `NavPolicy.forward_features` over the whole sequence (what training uses).

# %%
from esd_lib.agent.policy import START_ACTION


def forward_by_hand(net, obs, mask, prev):
    """Logits (T, 72) of one episode: observations (T, ...), mask (T, 72), previous actions (T,)."""
    x = (obs.images.float() / 255.0 - 0.5) / 0.25
    # s_t, one row per step
    s = torch.cat([net.cnn(x), net.bow(obs.bow), net.prev_action(prev)], dim=-1)
    w_ih, w_hh = net.lstm.weight_ih_l0, net.lstm.weight_hh_l0
    b = net.lstm.bias_ih_l0 + net.lstm.bias_hh_l0
    h = c = torch.zeros(net.config.hidden)
    out = []
    for t in range(len(s)):
        i, f, g, o = (w_ih @ s[t] + w_hh @ h + b).chunk(4)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        h = torch.sigmoid(o) * torch.tanh(c)
        logits = net.head(h)
        out.append(logits.masked_fill(~mask[t], torch.finfo(logits.dtype).min))
    return torch.stack(out)


seed_everything(0)
net = NavPolicy(config.policy).eval()
assert net.config.use_prev_action and net.config.image_size == bank.size
in_room = np.flatnonzero(demos.world_index == 0)
# the room's longest
views, acts = demos.trajectory(int(in_room[np.argmax(demos.lengths[in_room])]))
obs = bank(np.zeros(len(views), dtype=np.int64), views)
mask = torch.as_tensor(table[bank.keys(0, views)] >= 0)
prev = torch.as_tensor(np.concatenate([[START_ACTION], acts[:-1]]))
with torch.no_grad():
    mine = forward_by_hand(net, obs, mask, prev)
    state, stepped = None, []
    for t in range(len(views)):  # the rollout's way: one step at a time, carrying (h, c)
        logits, state = net.step(type(obs)(obs.images[t:t + 1], obs.bow[t:t + 1]), mask[t:t + 1],
                                 prev[t:t + 1], state)
        stepped.append(logits[0])
    whole, _ = net.forward_features(net.encode(obs)[None], mask[None], prev[None])  # training's way
assert (torch.allclose(mine, torch.stack(stepped), atol=1e-5)
        and torch.allclose(mine, whole[0], atol=1e-5))
print(f"a {len(views)}-step demonstration: logits by hand = NavPolicy.step = forward_features "
      f"(max difference {float((mine - whole[0]).abs().max()):.1e}); "
      f"{int(mask.sum(1).float().mean())} "
      "available actions per step on average")

# %% [markdown]
# ## One IL epoch, written out
#
# An epoch shuffles the training demonstrations (a generator seeded by the seed and the epoch, so a
# resumed run draws the same order), cuts them into batches of $K$ = `il.batch_trajectories`
# trajectories, and for each batch takes one Adam step on the loss above (gradient clipped to
# `il.grad_clip`). A share `il.val_fraction` of the demonstrations is held out first. Here, on the
# first room's demonstrations, one epoch by hand must leave the same weights as `train_il` for one
# epoch from the same seed.

# %%
import dataclasses
import tempfile
from pathlib import Path

from esd_lib.core.runtime import torch_threads
from esd_lib.train.il import train_il

room_demos = demos.subset(np.flatnonzero(demos.world_index == 0)[:48])
# demonstrations of first_room only
room_demos = dataclasses.replace(room_demos, room_ids=room_demos.room_ids[:1])
one_epoch = dataclasses.replace(config.il, epochs=1, progress=False)
with tempfile.TemporaryDirectory() as tmp:
    kit_net, kit_history = train_il(first_room, room_demos, [], [], one_epoch, run_dir=Path(tmp),
                                    policy=config.policy)

with torch_threads(one_epoch.threads):
    seed_everything(one_epoch.seed)
    net = NavPolicy(config.policy)
    opt = torch.optim.Adam(net.parameters(), lr=one_epoch.lr, weight_decay=one_epoch.weight_decay)
    train, held = room_demos.split(one_epoch.val_fraction, seed=one_epoch.seed)
    K = one_epoch.batch_trajectories
    order = np.random.default_rng([one_epoch.seed, 0]).permutation(len(train))  # epoch 0's shuffle
    losses = []
    net.train()
    for lo in range(0, len(order), K):
        batch = make_batch(train, order[lo:lo + K], bank, table)
        loss = batch_loss(net, bank, batch, one_epoch.stop_weight)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if one_epoch.grad_clip:
            torch.nn.utils.clip_grad_norm_(net.parameters(), one_epoch.grad_clip)
        opt.step()
        losses.append(loss.item())
kit_state = kit_net.state_dict()
off = max(float((v - kit_state[k]).abs().max()) for k, v in net.state_dict().items())
assert np.allclose(losses, kit_history["step_loss"], atol=1e-5) and off < 1e-5, \
    (losses, kit_history["step_loss"], off)
print(f"{len(train)} demonstrations ({len(held)} held out), {len(losses)} Adam steps of K = {K}: "
      f"losses {', '.join(f'{x:.3f}' for x in losses)}, as train_il's; "
      f"the weights agree to {off:.1e}")
del bank, batch, kit_net  # train_il builds its own bank

# %% [markdown]
# ## Training the variants
#
# One model class, parameterised by its input. Each IL row and seed (and the kit recipe's
# look-ahead, last section) is an independent training job (`esd_lib.pipeline.TrainingJob`): with `workers = 1` they run here one after the other, with
# `workers = N` as tasks of a local dask cluster of N single-threaded processes (each job trains on
# one torch thread with its own seed, so the weights are the same either way). The learned
# segmenter's predictions are built first, once, so the jobs share them. The curves show the
# training and held-out demonstration loss and the selection SoL / s_max after each epoch.

# %%
for w in worlds.get("learned", []):
    w.prepare_images()  # build the segmenter's predictions into the cache (not into memory)
# every IL row (and the kit recipe) x seed, each an independent training job
jobs = il_jobs(config, run_dir)
done = run_training_jobs(jobs, workers, scheduler,
                         worlds_of=lambda job: worlds[segmentation_of(job.method, config)])
histories = {}
for job, out in zip(jobs, done):
    history = out["history"]
    assert_loss_fell(history)
    histories[(job.method, job.seed)] = history
    best = int(np.nanargmax([x if x is not None else np.nan for x in history["val_SoL/s_max"]]))
    print(f"{job.method:22s} seed {job.seed}: loss {history['train_loss'][0]:.3f} -> "
          f"{history['train_loss'][-1]:.3f}, best selection SoL/s_max "
          f"{history['val_SoL/s_max'][best]:.3f} at epoch {best + 1} ({job_time(out)})")

# %%
stay = run_episodes(StayPolicy(), train_worlds, select).summary()
rand = run_episodes(RandomPolicy(), train_worlds, select, greedy=False, seed=0).summary()
# one colour and marker per run (the method's colour first); solid: train loss, dashed: held-out
il_histories = {k: h for k, h in histories.items() if REGISTRY[k[0]].training == "il"}
styles = run_styles([f"{m} s{seed}" for m, seed in il_histories],
                    {f"{m} s{seed}": method_colour(m) for m, seed in il_histories})


def validated(h, key):
    """(epochs, values) of the epochs that were validated (the others hold None)."""
    pairs = [(e, x) for e, x in zip(h["epoch"], h[key]) if x is not None]
    return [e for e, _ in pairs], [x for _, x in pairs]


fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.6))
for (method, seed), h in il_histories.items():
    st = styles[f"{method} s{seed}"]
    axes[0].plot(h["epoch"], h["train_loss"], marker=st["marker"], ms=4, color=st["color"])
    axes[0].plot(*validated(h, "val_loss"), ls="--", marker=st["marker"], ms=3, mfc="none",
                 color=st["color"])
    axes[1].plot(*validated(h, "val_SoL/s_max"), ms=4, **st, label=f"{method} s{seed}")
for name, s, ls in (("Stay", stay, ":"), ("Random", rand, "-.")):
    axes[1].axhline(s["SoL/s_max"], color=method_colour(name), ls=ls, lw=1, label=name)
axes[0].set(xlabel="epoch", ylabel="cross-entropy", title="solid: train, dashed: held-out")
axes[1].set(xlabel="epoch", ylabel="SoL / s_max, selection starts")
fig.legend(*axes[1].get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0),
           ncol=3, frameon=False)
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
print(f"IL (RGB+Segm.) on the selection starts: SoL/s_max {mine['SoL/s_max']:.3f} "
      f"(NoS {mine['NoS']:.1f}, stopped {mine['stopped']:.0%}) vs Stay {stay['SoL/s_max']:.3f} "
      f"and Random {rand['SoL/s_max']:.3f}")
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
# most cells are near 1: spend the colours there
lo, hi = clipped_scale(best_per_position(w.score) / w.s_max)
fig, axes = map_grid([w.room] * len(starts))
for i, ax in enumerate(axes):
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score) / w.s_max, vmin=lo, vmax=hi,
                  extend="min", trajectory=w.viewpoint(traj), best=w.viewpoint(w.best),
                  label_objects=False, colorbar_label="best heading's score / s_max", legend=i == 0)
    ax.set_title(f"NoS {ep.nos[i]}, SoL {ep.sol[i] / w.s_max:.2f} s_max")
    print(f"start v{starts[i, 1]}: ends at {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()

# %% [markdown]
# ## One episode, written out: the rollout loop
#
# What `run_episodes` does for a batch, for one episode: the LSTM starts empty and the previous
# action is "none yet"; at every step the policy reads the current view, the available actions
# $A_t$ (the viewpoints each action reaches, -1 where blocked; STOP is always available) and its
# previous action; blocked actions get probability 0; the action is the most probable one
# (greedy, how the table is made) or one sampled from $\pi(\cdot \mid h_t)$ (how REINFORCE
# explores). STOP ends the episode where it is; an episode that never stops ends after the step
# cap $T$ actions. The loop must reproduce `run_episodes` on the starts above: greedy, sampled
# with the same generator, and with a short cap.

# %%
from esd_lib.agent.actions import STOP
from esd_lib.agent.policy import masked_logits
from esd_lib.paper import T as HORIZON


def rollout(net, worlds, obs, world_index, start, T=HORIZON, generator=None):
    """One episode of ``net`` in ``worlds[world_index]`` from viewpoint ``start``: the most
    probable available action at each step, or one sampled with ``generator``. ``obs`` is the
    worlds' ObservationBank. Returns the viewpoints visited (start included) and the actions."""
    world, wi = worlds[world_index], np.array([world_index])
    h = c = torch.zeros(1, 1, net.config.hidden, device=net.device)  # the LSTM starts empty
    prev = torch.tensor([START_ACTION], device=net.device)  # "no action yet"
    v, viewpoints, actions = start, [start], []
    for _ in range(T):  # the step cap: an episode that never stops ends after T actions
        nxt = world.transitions[v]  # (72,) the viewpoint each action reaches, -1 where blocked
        mask = torch.as_tensor(nxt >= 0, device=net.device)[None]  # the available actions A_t
        with torch.no_grad():
            logits, (h, c) = net.step(obs(wi, np.array([v])), mask, prev, (h, c))
        logp = torch.log_softmax(masked_logits(logits, mask), dim=-1)  # blocked: probability 0
        if generator is None:
            a = int(logp.argmax())
        else:
            a = int(torch.multinomial(logp.exp().cpu(), 1, generator=generator)[0, 0])
        actions.append(a)
        if a == STOP:  # "this is the viewpoint": the episode ends here
            break
        v = int(nxt[a])
        viewpoints.append(v)
        prev = torch.tensor([a], device=net.device)
    return viewpoints, actions


val_bank = ObservationBank(val_worlds, main.config.variant, main.config.image_size, main.device)
some = evaluation_starts(val_worlds, "val")[::7][:16]
cap = 1  # a cap of one action: every episode that does not STOP at once runs into it
for kind, seed, T in (("greedy", None, HORIZON), ("sampled", 7, HORIZON), ("greedy", None, cap)):
    lib_ep = run_episodes(main, val_worlds, some, T=T, greedy=seed is None, seed=seed or 0, batch=1,
                          observations=val_bank)
    gen = None if seed is None else torch.Generator().manual_seed(seed)
    for i, (wi, v0) in enumerate(some):
        viewpoints, actions = rollout(main, val_worlds, val_bank, int(wi), int(v0), T=T,
                                      generator=gen)
        assert viewpoints == lib_ep.trajectory(i), (kind, T, i, viewpoints, lib_ep.trajectory(i))
        assert actions == lib_ep.actions[i][lib_ep.step_mask[i]].tolist(), (kind, T, i)
    print(f"{kind:7s} T={T:2d}: {len(some)} episodes as run_episodes has them; NoS "
          f"{lib_ep.nos.tolist()}, {int((~lib_ep.stopped).sum())} ran into the cap")
assert (~lib_ep.stopped).any(), "with a cap of 1 some episode should be cut off by it"

# %% [markdown]
# ## What limits imitation learning: a measured study
#
# `benchmarks/bench_il_study.py` trains IL (RGB+Segm.) once per setting, changing one at a time
# from the quick preset. Each variant gets two numbers: the **selection** score, greedy SoL / s_max
# on the train rooms' held-out starts (what choices are made by), and the **test** score on the
# val/test rooms' test starts (reported, never used to choose). The gap between the two is not
# only what the policy fails to carry over to unseen rooms: the two sets of starts differ in how
# far they begin from the band, which shows in Stay, an agent that learns nothing. The cell prints
# Stay on both, and each variant's gap beside Stay's. Its committed result is
# `benchmarks/results/il_study.json`.

# %%
study = json.loads((REPO / "benchmarks" / "results" / "il_study.json").read_text())
rows = {name: row for name, row in study["rows"].items() if "SoL/s_max" in row}
print(f"preset {study['preset']} {' '.join(study['overrides'])}, "
      f"{study['test_starts']} test starts")
display(Table(["variant", "selection", "test", "± se", "NoS", "train s"],
              [[name, row.get("select_SoL/s_max"), row["SoL/s_max"], row["SoL/s_max_se"],
                f"{row['NoS']:.1f}",
                "" if "train_seconds" not in row else f"{row['train_seconds']:.1f}"]
               for name, row in rows.items()],
              align="lrrrrr"))
stay_gap = stay["SoL/s_max"] - rows["Stay"]["SoL/s_max"]
print(f"Stay: selection {stay['SoL/s_max']:.3f} (this run's train rooms), "
      f"test {rows['Stay']['SoL/s_max']:.3f}: the starts alone make a gap of {stay_gap:+.3f}")
names = [n for n in rows if "select_SoL/s_max" in rows[n]]
for name in names:
    gap = rows[name]["select_SoL/s_max"] - rows[name]["SoL/s_max"]
    print(f"{name:40s} selection - test {gap:+.3f}, {gap - stay_gap:+.3f} beyond Stay's")
fig, ax = plt.subplots(figsize=(8, 0.36 * len(names) + 1.2))
y = np.arange(len(names))[::-1]
ax.barh(y + 0.2, [rows[n]["select_SoL/s_max"] for n in names], 0.4, color="#2171b5",
        label="selection (train rooms' held-out starts): chooses")
ax.barh(y - 0.2, [rows[n]["SoL/s_max"] for n in names], 0.4,
        xerr=[rows[n]["SoL/s_max_se"] for n in names],
        color="#bdbdbd", label="test (val/test rooms): reported only")
for base in ("Stay", "Random"):
    ax.axvline(rows[base]["SoL/s_max"], color=method_colour(base), ls="--", lw=1,
               label=f"{base}, test")
# the yardstick every learned row is measured against (notebook 06), on this run's test starts
test_starts = evaluation_starts(val_worlds, "test")
around = run_episodes(LookAroundPolicy(), val_worlds, test_starts).summary()["SoL/s_max"]
ax.axvline(around, color=method_colour("Look around"), ls=":", lw=1.5,
           label=f"Look around, test ({len(test_starts)} starts of this run)")
ax.set_yticks(y, names)
ax.set(xlim=(0.6, max(0.9, around + 0.02)), xlabel="SoL / s_max",
       title="IL (RGB+Segm.), one change at a time")
# below the bars, not over them
ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8)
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
# the settings the study started from
study_config = load_config(study["preset"], study["overrides"])
for name in ("preset", "100 trajectories per step (paper's K)"):
    k = dict(x.split("=") for x in rows[name]["settings"]).get("il.batch_trajectories",
                                                                study_config.il.batch_trajectories)
    print(f"{name}: {rows[name]['demonstrations']} demonstrations, {int(k)} per step: "
          f"{-(-rows[name]['demonstrations'] // int(k))} steps per epoch")
for alternative in ("paper's band target (random)", "100 trajectories per step (paper's K)"):
    sel = {n: rows[n]["select_SoL/s_max"] for n in ("preset", alternative)}
    chosen = max(sel, key=sel.get)
    print(f"preset {sel['preset']:.3f} vs {alternative} {sel[alternative]:.3f} on selection: "
          f"{chosen} chosen (test, not used: {rows['preset']['SoL/s_max']:.3f} vs "
          f"{rows[alternative]['SoL/s_max']:.3f})")
    assert chosen == "preset", \
        f"the selection starts favour {alternative}: the quick preset should use it"
for name in ("twice the demonstrations", "twice the epochs"):
    gain = rows[name]["select_SoL/s_max"] - rows["preset"]["select_SoL/s_max"]
    print(f"{name}: {gain:+.3f} on selection, "
          f"{rows[name]['train_seconds'] / rows['preset']['train_seconds']:.1f}x "
          "the training time")

# %% [markdown]
# ## Beyond the paper: the kit's own agent, learned look-ahead
#
# Looking around (7 turns, keep the best of the 8 headings) needs no learning and reaches most of
# $s_{max}$ (notebook 06). What it cannot do is judge the positions next to it. *Learned (kit
# recipe)* adds one network $f$ that reads the view $\boldsymbol I$ of heading $d$ (the policy's
# encoder: ResNet on the image, mean bag of words) and predicts the score of each heading $h'$ of the
# viewpoint one step forward,
#
# $$f(\boldsymbol I)_{h'} \approx s\big(\mathrm{forward}(\boldsymbol I), h'\big),\qquad h' = 0, \dots, 7,$$
#
# trained on the train rooms' score tables by the mean squared error over the steps that are free
# ($m_{I,h'} = 1$):
#
# $$L = \frac{\sum_{I \in B} \sum_{h'} m_{I,h'} \big(f(\boldsymbol I)_{h'} - s_{I,h'}\big)^2}{\sum_{I, h'} m_{I,h'}}.$$
#
# An episode looks around, makes the one move-and-turn to the candidate predicted best if it beats
# the best view seen, and goes back if the view reached is worse. It only ever ends at a view it
# has seen, so on every start it ends at least as high as Look around: checked below on the
# selection starts (train rooms). Its input and epochs were chosen on those starts by
# `benchmarks/bench_agent_study.py`.

# %%
kit = "Learned (kit recipe)"
kit_worlds = worlds[segmentation_of(kit, config)]
target, valid = lookahead_targets(kit_worlds[0])
pred = torch.zeros(len(target), 8)
by_hand = float((((pred - torch.from_numpy(target)) ** 2) * torch.from_numpy(valid)).sum()
                / valid.sum())
assert abs(by_hand - float(masked_mse(pred, torch.from_numpy(target),
                                      torch.from_numpy(valid).float()))) < 1e-6
print(f"{kit_worlds[0].room_id}: {valid.mean():.0%} of the (view, heading ahead) pairs are "
      f"free steps; predicting 0 everywhere costs L = {by_hand:.4f}")
kit_history = histories[(kit, seeds[0])]
kit_ep = run_episodes(load_method_policy(run_dir, kit, seeds[0], config), kit_worlds, select)
around_ep = run_episodes(LookAroundPolicy(), kit_worlds, select)
assert (kit_ep.sol >= around_ep.sol - 1e-6).all(), "the look-ahead must never end below Look around"
walked = np.array([kit_ep.trajectory(i)[-1] // 8 != kit_ep.trajectory(i)[0] // 8
                   for i in range(len(kit_ep.sol))])
gain = (kit_ep.sol - around_ep.sol) / kit_ep.s_max
print(f"{kit} on the selection starts: SoL/s_max {kit_ep.summary()['SoL/s_max']:.4f} "
      f"vs Look around {around_ep.summary()['SoL/s_max']:.4f}; it ends at another position "
      f"from {walked.mean():.0%} of the starts, gaining "
      f"{gain[walked].mean() if walked.any() else 0.0:+.4f} s_max there "
      f"(NoS {kit_ep.nos.mean():.1f})")
fig, axes = plt.subplots(1, 2, figsize=(8.5, 3.2))
axes[0].plot(kit_history["epoch"], kit_history["train_loss"], marker="o", ms=4,
             color=method_colour(kit))
axes[0].set(xlabel="epoch", ylabel="masked MSE of the scores ahead",
            title="look-ahead regression, train")
axes[1].plot(kit_history["epoch"], kit_history["val_SoL/s_max"], marker="o", ms=4,
             color=method_colour(kit), label=kit)
axes[1].axhline(around_ep.summary()["SoL/s_max"], color=method_colour("Look around"), ls=":",
                label="Look around")
# a range of at least 0.05 that holds Look around: differences of 0.001 do not fill the panel
values = [*kit_history["val_SoL/s_max"], around_ep.summary()["SoL/s_max"]]
mid, half = (max(values) + min(values)) / 2, max(0.025, (max(values) - min(values)) / 2 + 0.005)
axes[1].set(xlabel="epoch", ylabel="SoL / s_max, selection starts", ylim=(mid - half, mid + half))
axes[1].legend(fontsize=8)
for ax in axes:
    ax.xaxis.set_major_locator(plt.MaxNLocator(integer=True))
fig.tight_layout()

# %% [markdown]
# ## Takeaway
#
# Imitation is supervised learning on the expert's actions: what the policy can learn depends on
# whether the expert's actions follow from what it sees, and on how many gradient steps it gets
# from how many demonstrations. Checkpoints and settings are chosen on starts no table reports.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/04_imitation_learning.py`.
#
# **1.** Make the expert turn late (`demos.expert=keep-heading`; re-running notebooks 03 and 04
# retrains on it). Before retraining, measure what the policy would have to imitate: for each
# expert, the share of its demonstration steps (STOP excluded) at which it turns.

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # {"face-motion": share, "keep-heading": share}
check("04.1", answer, worlds=train_worlds, demos=config.demos)

# %% [markdown]
# **2.** Weight STOP (`il.stop_weight=3`): write the IL loss with a STOP weight, `loss(logits,
# targets, stop_weight)` (weighted mean of $-\log \pi$ over the real steps, STOP steps weighing
# `stop_weight`). The check compares it with `batch_loss` on a batch of the first room. Does a
# policy trained with it stop earlier (NoS) or better?

# %%
# the first room's batch again
bank = ObservationBank(first_room, config.policy.variant, config.policy.image_size)
batch = make_batch(demos.subset(np.flatnonzero(demos.world_index == 0)[:8]), np.arange(8),
                   bank, bank.transitions)
answer = None  # a function loss(logits, targets, stop_weight)
check("04.2", answer, net=net, bank=bank, batch=batch)

# %% [markdown]
# **3.** Feed the policy 64 px images (`policy.image_size=64`): what is the side of the ResNet's last
# feature map then (32 px gives 1 × 1)? What does it cost in training time, and what might it buy?

# %%
answer = None  # an int
check("04.3", answer, net=net)
