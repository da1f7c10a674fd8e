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
# Imitation copies the expert's actions; the paper then optimises the score the agent actually
# reaches with REINFORCE. The progress at step $t$ is the score of the current view minus a time
# penalty, and the reward is its change:
#
# $$p_t = \mathrm{score}(\boldsymbol I_t) - \rho\, t, \qquad r_t = p_t - p_{t-1}, \qquad \rho = 0.01,$$
#
# so an episode's undiscounted return telescopes to "final score minus start score minus $\rho$
# times the steps". With discounted returns $G_t = \sum_{k \ge t} \beta^{k-t} r_k$ ($\beta = 0.99$,
# $T = 40$) and a moving-average baseline $b_t$, the gradient step (SGD, learning rate $10^{-3}$)
# follows
#
# $$\nabla_\theta J \approx \frac{1}{N}\sum_{n}\sum_t (G^n_t - b_t)\,\nabla_\theta \log \pi_\theta(a^n_t \mid \text{history}).$$
#
# Three runs: **IL+RL** (the paper's recipe from the IL (RGB+Segm.) checkpoint), **RL** (the same
# recipe from scratch) and one option beyond the paper (an entropy bonus and Adam, with the
# paper's budget of updates and episodes; the cell below checks it). Each is validated on the train rooms' held-out starts, never on the starts notebook 06
# reports. The policy normalises with GroupNorm: an image is normalised alone, so the function the
# rollouts sample from is the one REINFORCE differentiates and no BatchNorm statistics go stale.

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
import dataclasses
import json

import matplotlib.pyplot as plt
import numpy as np
import torch
from IPython.display import Markdown, display

from esd_lib.agent.episodes import StayPolicy, all_starts, run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.app.plots import (
    best_per_position,
    clipped_scale,
    map_grid,
    plot_room_map,
    run_styles,
    use_style,
    wrap,
)
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.methods import method_colour
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.pipeline import (
    best_checkpoint,
    job_time,
    load_worlds,
    rl_jobs,
    run_folder,
    run_training_jobs,
)
from esd_lib.train.rl import episode_returns, literature_recipe, policy_shift, reinforce_loss

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
seeds = config.seeds
train_worlds = load_worlds(config, "train")
train_starts = all_starts(train_worlds, "train")
select = evaluation_starts(train_worlds, "select")
paper = config.rl
tuned = literature_recipe(paper)
print("paper recipe:", paper)
print("literature recipe (the extra row):", tuned)
assert ((tuned.updates, tuned.episodes_per_update)
        == (paper.updates, paper.episodes_per_update)), tuned

# %% [markdown]
# ## Returns, baseline and loss, written out
#
# A hand-checked 3-step episode: scores 0.5 → 0.7 → 0.9 and STOP. The rewards are
# $0.2 - \rho$, $0.2 - \rho$, $-\rho$ (STOP stays put), so the undiscounted return is
# $0.9 - 0.5 - 3\rho = 0.37$; the library's `episode_returns` must give the same discounted
# returns as the few lines below.

# %%
def returns_of(scores, rho, beta):
    ("""Scores s_0..s_T of one episode (the STOP step repeats the last) -> rewards and returns """
     """G_t.""")
    p = np.array(scores) - rho * np.arange(len(scores))
    r = np.diff(p)
    g = np.zeros_like(r)
    running = 0.0
    for t in reversed(range(len(r))):
        running = r[t] + beta * running
        g[t] = running
    return r, g


r, g = returns_of([0.5, 0.7, 0.9, 0.9], paper.rho, paper.beta)
print("rewards", np.round(r, 4), " returns G_t", np.round(g, 4), " undiscounted", round(r.sum(), 4))
assert abs(r.sum() - (0.9 - 0.5 - 3 * paper.rho)) < 1e-12

# the library on the same episode (a real policy's rollout, with its scores replaced)
ep = run_episodes(StayPolicy(), train_worlds, train_starts[:1])
ep.scores = np.full((1, ep.scores.shape[1]), np.nan, dtype=np.float32)
ep.scores[0, :4] = [0.5, 0.7, 0.9, 0.9]
ep.step_mask = np.zeros_like(ep.step_mask)
ep.step_mask[0, :3] = True
_, kit = episode_returns(ep, paper.rho, paper.beta)
assert np.allclose(kit[0, :3].numpy(), g, atol=1e-6), (kit[0, :3], g)


def reinforce(log_probs, returns, baseline, mask):
    """-(1/N) sum over the steps taken of (G_t - b_t) log pi(a_t): the advantage is a constant."""
    return -((returns - baseline[None, :]).detach() * log_probs * mask).sum() / len(log_probs)


lp = torch.log(torch.tensor([[0.5, 0.25, 0.9, 0.0]])).clamp(min=-50).requires_grad_()
G = torch.tensor([[0.37, 0.18, -0.01, 0.0]])
b = torch.tensor([0.1, 0.1, 0.0, 0.0])
mask = torch.tensor([[1.0, 1.0, 1.0, 0.0]])
three = dataclasses.replace(ep, step_mask=mask.bool().numpy(), log_probs=lp,
                            entropies=torch.zeros_like(lp))
assert torch.allclose(reinforce(lp, G, b, mask), reinforce_loss(three, G, b, entropy_coef=0.0))

# %% [markdown]
# ## One REINFORCE update, written out
#
# An update samples `rl.episodes_per_update` episodes from training starts (a generator seeded by the
# seed and the update), runs them with the policy sampling its actions, computes the returns $G_t$,
# takes one optimiser step on the loss above with the current baseline, and then moves the baseline
# toward the mean return of the episodes still running at each $t$:
#
# $$b_t \leftarrow d\, b_t + (1 - d)\, \frac{1}{|\{n : t < T_n\}|} \sum_{n : t < T_n} G^n_t, \qquad d = \text{rl.baseline\_decay}.$$
#
# The first update from the IL checkpoint, on the first train room with a few episodes, by hand and
# by `train_rl`: the weights and $b_0$ after it must agree.

# %%
import tempfile
from pathlib import Path

from esd_lib.agent.policy import ObservationBank
from esd_lib.core.runtime import seed_everything, torch_threads
from esd_lib.paper import T as HORIZON
from esd_lib.train.rl import train_rl

il_checkpoint = best_checkpoint(run_dir, "IL (RGB+Segm.)", seeds[0])
one_room = train_worlds[:1]
room_starts = all_starts(one_room, "train")
one_update = dataclasses.replace(paper, updates=1, episodes_per_update=8, progress=False)
with tempfile.TemporaryDirectory() as tmp:
    kit_net, kit_history = train_rl(one_room, room_starts, [], [], one_update, run_dir=Path(tmp),
                                    init=il_checkpoint)

with torch_threads(one_update.threads):
    seed_everything(one_update.seed)
    net = load_policy(il_checkpoint, device="cpu").train()
    opt = (torch.optim.SGD(net.parameters(), lr=one_update.lr) if one_update.optimizer == "sgd"
           else torch.optim.Adam(net.parameters(), lr=one_update.lr))
    bank = ObservationBank(one_room, net.config.variant, net.config.image_size)
    rng = np.random.default_rng([one_update.seed, 0])  # update 0's generator
    picked = room_starts[rng.integers(len(room_starts), size=one_update.episodes_per_update)]
    ep = run_episodes(net, one_room, picked, greedy=False, seed=int(rng.integers(2**31)),
                      batch=len(picked), train=True, observations=bank)
    _, G = episode_returns(ep, one_update.rho, one_update.beta)
    baseline = torch.zeros(HORIZON)  # b_t before the first update
    mask = torch.as_tensor(ep.step_mask, dtype=torch.float32)
    loss = reinforce(ep.log_probs, G, baseline, mask)
    if one_update.entropy_coef:
        loss = loss - one_update.entropy_coef * (ep.entropies * mask).sum() / len(ep)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    if one_update.grad_clip:
        torch.nn.utils.clip_grad_norm_(net.parameters(), one_update.grad_clip)
    opt.step()
    alive = mask.sum(0)
    mean_g = torch.where(alive > 0, (G * mask).sum(0) / alive.clamp(min=1), baseline)
    baseline = one_update.baseline_decay * baseline + (1 - one_update.baseline_decay) * mean_g
kit_state = kit_net.state_dict()
off = max(float((v - kit_state[k]).abs().max()) for k, v in net.state_dict().items())
assert off < 1e-5 and abs(float(baseline[0]) - kit_history["baseline"][0]) < 1e-6, \
    (off, baseline[0], kit_history)
print(f"{len(ep)} episodes (NoS {ep.nos.tolist()}), mean G_0 {float(G[:, 0].mean()):+.4f}, "
      f"loss {float(loss.detach()):+.4f}; b_0 after the update {float(baseline[0]):+.5f} "
      f"(train_rl: {kit_history['baseline'][0]:+.5f}); "
      f"the weights agree to {off:.1e}")

# %% [markdown]
# ## The paper's baseline beside the kit's
#
# The paper subtracts "the moving average of the reward": one number $b$ for every step. The kit
# keeps one per time step, $b_t$ (the update above). Both leave the gradient unbiased; they differ
# in how much of the returns' spread they take out of the advantages $G_t - b$. A moving average
# settles at the mean it tracks, so on one batch of sampled episodes of the IL policy the two
# baselines are, at their fixed points,
#
# $$\bar G_t = \frac{1}{|\{n: t<T_n\}|}\sum_{n: t<T_n} G^n_t \quad\text{(the kit's)},\qquad
# \bar G = \frac{\sum_n \sum_{t<T_n} G^n_t}{\sum_n T_n} \quad\text{(the paper's)},$$
#
# and the mean square of the advantages each leaves says how noisy the gradient's weights are.
# The per-step means are the least-squares fit of $G$ by step, so they can only leave less.

# %%
batch_starts = train_starts[np.random.default_rng(seeds[0]).choice(len(train_starts), 512,
                                                                   replace=False)]
sampled = run_episodes(load_policy(il_checkpoint, device="cpu"), train_worlds, batch_starts,
                       greedy=False, seed=seeds[0])
_, G = episode_returns(sampled, paper.rho, paper.beta)
G, taken = G.numpy(), sampled.step_mask
alive = taken.sum(0)
per_step = np.array([G[taken[:, t], t].mean() if alive[t] else 0.0 for t in range(G.shape[1])])
single = float(G[taken].mean())
left_kit = float(((G - per_step[None]) ** 2)[taken].mean())
left_paper = float(((G - single) ** 2)[taken].mean())
assert left_kit <= left_paper + 1e-9, (left_kit, left_paper)
shown = int(np.flatnonzero(alive >= 5).max()) + 1  # steps with at least 5 episodes still running
fig, ax = plt.subplots(figsize=(8.5, 3.2))
ax.plot(range(shown), per_step[:shown], "o-", color="k", label="kit: mean $G_t$ per step, $b_t$")
ax.axhline(single, color="tab:red", ls="--", label="paper: one mean $b$ for every step")
for t in range(shown):
    ax.annotate(f"{alive[t]}", (t, per_step[t]), textcoords="offset points", xytext=(0, 6),
                ha="center", fontsize=8)
ax.set(xlabel="step t (numbers: episodes still running)", ylabel="return $G_t$",
       title=f"{len(batch_starts)} sampled episodes of IL (RGB+Segm.) on the train rooms")
ax.legend(frameon=False, fontsize=8)
fig.tight_layout()
display(Markdown(
    f"Mean square advantage: {left_kit:.4f} with the kit's per-step baseline, "
    f"{left_paper:.4f} with the paper's single one ({left_kit / left_paper:.0%} of it). The "
    f"returns {'fall' if per_step[0] > per_step[shown - 1] else 'do not fall'} with $t$, but "
    f"these episodes are short (NoS {sampled.nos.mean():.1f}): {alive[:2].sum() / alive.sum():.0%} "
    f"of the steps taken are the first two, and the two baselines are "
    + ("nearly the same: the kind of baseline does not explain what REINFORCE gains or loses here."
       if left_kit / left_paper > 0.9
       else "far apart: the per-step baseline removes much more noise.")))

# %% [markdown]
# ## Three REINFORCE runs

# %%
# IL+RL, RL from scratch, IL+RL with the literature's recipe, per seed
jobs = rl_jobs(config, run_dir)
done = run_training_jobs(jobs, workers, scheduler, worlds_of=lambda job: train_worlds)
runs = {}
for job, out in zip(jobs, done):
    history = out["history"]
    runs[(job.method, job.seed)] = history
    v = history["val_SoL/s_max"]
    print(f"{job.method:36s} seed {job.seed}: mean return "
          f"{np.mean(history['mean_return'][:5]):+.3f} -> "
          f"{np.mean(history['mean_return'][-5:]):+.3f}; selection SoL/s_max {v[0]:.3f} at update "
          f"{history['val_update'][0]} (the initial policy) -> {v[-1]:.3f} at update "
          f"{history['val_update'][-1]} (best of updates >= 1: {max(v[1:]):.3f}; {job_time(out)})")

# %% [markdown]
# ## How far did fine-tuning move the policy?
#
# A selection curve that stays flat can mean that REINFORCE found nothing better, or that it did
# not move the policy at all. Measured at the first step from every selection start: the mean
# $\mathrm{KL}(\pi_{IL} \,\|\, \pi_{RL})$ of the first action's distribution, and the share of starts
# whose greedy first action changed.

# %%
shifts = {}
for job in jobs:
    if job.init is None:
        continue
    shifts[(job.method, job.seed)] = policy_shift(load_policy(job.init),
                                                  load_policy(job.folder / "best.pt"),
                                                  train_worlds, select)
    s = shifts[(job.method, job.seed)]
    print(f"{job.method:36s} seed {job.seed}: KL(IL || fine-tuned) at t = 0 "
          f"{s['kl_first_action']:.2e} nats; greedy first action changed at "
          f"{s['greedy_first_action_changed']:.1%} of {s['starts']} selection starts")

# %% [markdown]
# ## Learning curves
#
# The mean return $G_0$ of each update's episodes, the baseline $b_0$ and the greedy SoL / s_max on
# the selection starts. The IL start is the dotted line. A curve above it is a policy better than
# its IL start *on the selection starts*, the train rooms' held-out starts that pick each run's
# best checkpoint; it need not hold on the unseen rooms' test starts, which only notebook 06
# reports (the budget study below gives both for longer runs). The cell prints each run's best
# selection score against the IL start.

# %%
# one colour, line style and marker per run (the method's colour first), so no two curves look alike
styles = run_styles([f"{m} s{seed}" for m, seed in runs],
                    {f"{m} s{seed}": method_colour(m) for m, seed in runs})
fig, axes = plt.subplots(2, 2, figsize=(8.5, 6.2))
axes = axes.ravel()
for (method, seed), h in runs.items():
    st = styles[f"{method} s{seed}"]
    axes[0].plot(h["update"], h["mean_return"], color=st["color"], ls=st["ls"], alpha=0.8)
    axes[1].plot(h["update"], h["baseline"], color=st["color"], ls=st["ls"])
    axes[2].plot(h["val_update"], h["val_SoL/s_max"], **st, ms=4, label=f"{method} s{seed}")
il_start = run_episodes(load_policy(best_checkpoint(run_dir, "IL (RGB+Segm.)", seeds[0])),
                        train_worlds, select)
axes[2].axhline(il_start.summary()["SoL/s_max"], color="k", lw=1, ls=":", label="IL start")
for ax, title, ylabel in zip(axes, ["mean return G_0 per update", "moving-average baseline b_0",
                                    "SoL / s_max, selection starts"],
                             ["G_0 (score units)", "b_0 (score units)", "SoL / s_max"]):
    ax.set(title=title, xlabel="update", ylabel=ylabel)
axes[3].axis("off")  # the fourth panel holds the legend, so the curves keep the full width
axes[3].legend(*axes[2].get_legend_handles_labels(), loc="center", frameon=False)
fig.tight_layout()
il_select = il_start.summary()["SoL/s_max"]
for (method, seed), h in runs.items():
    best = max(h["val_SoL/s_max"][1:], default=h["val_SoL/s_max"][0])
    print(f"{method} s{seed}: best selection SoL/s_max {best:.3f}, "
          f"{best - il_select:+.3f} against the IL start ({il_select:.3f})")
assert all(np.isfinite(h["mean_return"]).all() for h in runs.values())

# %% [markdown]
# ## REINFORCE, update by update
#
# A flat curve above does not say why. Each update also records (`esd_lib.train.rl.DIAGNOSTICS`):
# the gradient's norm before clipping, the norm of the step the parameters took, the policy's mean
# entropy over the steps taken, and $p_{greedy}$, the mean probability of its most likely action
# (1: sampling has become greedy; $1/72$: uniform). And the share of sampled episodes that STOP at
# once, with the mean return $G_0$ of those and of the episodes that walked: where stopping at once
# earns more than walking, the policy gradient $\sum_t (G_t - b_t)\nabla \log\pi(a_t)$ raises
# the probability of STOP.

# %%
from esd_lib.train.rl import DIAGNOSTICS

recorded = {k: h for k, h in runs.items()
            if all(len(h[d]) == len(h["update"]) for d in DIAGNOSTICS)}
if not recorded:
    print("these checkpoints were trained before the diagnostics were recorded: rerun notebook 05 "
          "with a fresh run folder to see them")
else:
    panels = (("grad_norm", "gradient norm (before clipping)"),
              ("param_change", "parameter step norm"),
              ("entropy", "policy entropy (nats)"), ("p_greedy", "p(greedy action)"),
              ("stop_at_once", "share of episodes that STOP at once"))
    fig, axes = plt.subplots(2, 3, figsize=(8.5, 5.2))
    for ax, (key, title) in zip(axes.flat, panels):
        for (method, seed), h in recorded.items():
            st = styles[f"{method} s{seed}"]
            ax.plot(h["update"], h[key], color=st["color"], ls=st["ls"], lw=1.2)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("update")
    axes.flat[-1].axis("off")
    axes.flat[-1].legend([plt.Line2D([], [], **styles[f"{m} s{s_}"]) for m, s_ in recorded],
                         [f"{m} s{s_}" for m, s_ in recorded], loc="center", frameon=False,
                         fontsize=8)
    fig.tight_layout()
    for (method, seed), h in recorded.items():
        g_stop = np.nanmean(h["return_stopped_at_once"][:10])
        g_walk = np.nanmean(h["return_walked"][:10])
        print(f"{method} s{seed}: p(greedy) {h['p_greedy'][0]:.3f} -> {h['p_greedy'][-1]:.3f}, "
              f"entropy {h['entropy'][0]:.2f} -> {h['entropy'][-1]:.2f}; first 10 updates: "
              f"G_0 {g_stop:+.3f} if it stopped at once, {g_walk:+.3f} if it walked; "
              f"stops at once {h['stop_at_once'][0]:.0%} -> {h['stop_at_once'][-1]:.0%}")
    assert all(np.isfinite(h["grad_norm"]).all() and min(h["param_change"]) > 0
               for h in recorded.values())
    scratch = next((h for (m, _), h in recorded.items() if m == "RL (RGB+Segm.)"), None)
    if scratch is not None:
        g_stop = np.nanmean(scratch["return_stopped_at_once"][:10])
        g_walk = np.nanmean(scratch["return_walked"][:10])
        nos = dict(zip(scratch["val_update"], scratch["val_NoS"]))
        first, last = min(nos), max(nos)
        display(Markdown(
            "**Why RL from scratch ends up stopping at once.** Its policy starts near uniform "
            f"over the available actions and "
            f"{'stays so' if scratch['p_greedy'][-1] < 0.1 else 'sharpens'}: "
            f"p(greedy) {scratch['p_greedy'][0]:.3f} -> {scratch['p_greedy'][-1]:.3f}, "
            f"entropy {scratch['entropy'][0]:.2f} -> {scratch['entropy'][-1]:.2f} "
            f"nats (log 72 = {np.log(72):.2f}), and its sampled episodes stop at once at "
            f"{scratch['stop_at_once'][0]:.0%} -> {scratch['stop_at_once'][-1]:.0%}. In its first "
            f"10 updates an episode that stopped at once returned G_0 = {g_stop:+.3f} on average "
            f"and one that walked {g_walk:+.3f}"
            + (" (a random walk mostly ends worse than its start and pays the step cost), so each "
               "update nudges STOP up. " if g_stop > g_walk
               else ", so the updates did not favour STOP. ")
            + f"In a near-uniform policy a nudge is enough to make STOP the most likely action: "
            f"the greedy policy's NoS on the selection starts went from {nos[first]:.1f} at update "
            f"{first} to {nos[last]:.1f} at update {last}"
            + (". The table evaluates greedily, so RL from scratch stops early while its samples "
               "still wander. " if nos[last] < nos[first] else ". ")
            + "An IL start walks toward good views from the first update, "
            "which is why the paper fine-tunes IL instead."))

# %% [markdown]
# ## Before and after
#
# Greedy episodes of the IL policy and of its REINFORCE fine-tuning from the validation starts of
# the val/test rooms: where does fine-tuning send the agent? Drawn side by side, IL and IL+RL from
# the start where their paths differ most in where they end; when fine-tuning changed no path,
# two starts where the shared path walks (an episode that stops at once shows nothing).

# %%
seed = seeds[0]
val_worlds = load_worlds(config, "valtest")
before = load_policy(best_checkpoint(run_dir, "IL (RGB+Segm.)", seed))
after = load_policy(best_checkpoint(run_dir, "IL+RL (RGB+Segm.)", seed))
starts = evaluation_starts(val_worlds, "val")
episodes = [run_episodes(pol, val_worlds, starts) for pol in (before, after)]
differ = [i for i in range(len(starts)) if episodes[0].trajectory(i) != episodes[1].trajectory(i)]
print(f"{len(differ)} of the {len(starts)} validation starts go different ways after fine-tuning")
if differ:
    change = np.abs(episodes[1].sol - episodes[0].sol) / episodes[0].s_max
    i = max(differ, key=lambda i: change[i])
    panels = [("IL", 0, i), ("IL+RL", 1, i)]
else:
    walks = [i for i in range(len(starts)) if episodes[0].nos[i] > 0] or list(range(len(starts)))
    panels = [("IL = IL+RL", 0, i) for i in walks[:2]]
fig, axes = map_grid([val_worlds[int(starts[i, 0])].room for _, _, i in panels])
for ax, (name, k, i) in zip(axes, panels):
    w, ep = val_worlds[int(starts[i, 0])], episodes[k]
    rel = best_per_position(w.score) / w.s_max
    lo, hi = clipped_scale(rel)  # most cells are near 1: spend the colours there
    plot_room_map(w.room, ax=ax, values=rel, vmin=lo, vmax=hi,
                  trajectory=w.viewpoint(ep.trajectory(i)), best=w.viewpoint(w.best),
                  label_objects=False, colorbar_label="best heading's score / s_max",
                  extend="min", legend=ax is axes[0])
    ax.set_title(wrap(f"{name}: {w.room_id} from v{starts[i, 1]}, NoS {ep.nos[i]}, "
                      f"SoL {ep.sol[i] / w.s_max:.2f} s_max", 40))
fig.tight_layout()

# %% [markdown]
# ## How many updates? A measured budget
#
# `benchmarks/bench_rl_budget.py` fine-tunes one IL (RGB+Segm.) checkpoint of the quick preset
# for many more updates than the preset gives, with the paper's recipe and with the options the
# literature suggests, and trains RL from scratch, validating every 10 updates on the selection
# starts. Its committed result (`benchmarks/results/rl_budget.json`) is drawn below with the test
# SoL / s_max each recipe's best checkpoint reaches; the preset's `rl.updates` was read off these
# curves.

# %%
budget = json.loads((REPO / "benchmarks" / "results" / "rl_budget.json").read_text())
styles = run_styles(list(budget["recipes"]))
fig, ax = plt.subplots(figsize=(8.5, 4.6))
for name, row in budget["recipes"].items():
    ax.plot(row["val_update"], row["val_SoL/s_max"], ms=4, **styles[name], label=name)
    print(f"{name:34s} {row['seconds_per_update']:.2f} s/update, "
          f"best at update {row['best_update']:3d}: "
          f"selection {max(row['val_SoL/s_max']):.3f} (update 0: {row['val_SoL/s_max'][0]:.3f}), "
          f"test {row['test_SoL/s_max_of_best']:.3f}")
ax.axvline(config.rl.updates, color="k", lw=0.8, ls=":",
           label=f"this run's rl.updates = {config.rl.updates}")
ax.set(xlabel="update", ylabel="SoL / s_max, selection starts",
       title=f"REINFORCE budget ({budget['preset']} preset)")
# below the curves
ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
fig.tight_layout()
print(f"test starts: Stay {budget['baselines']['Stay']:.3f}, "
      f"Random {budget['baselines']['Random']:.3f}")
paper_curve = budget["recipes"]["IL+RL, paper recipe (SGD 1e-3)"]["val_SoL/s_max"]
print(f"paper recipe: the selection score moves at most "
      f"{max(abs(x - paper_curve[0]) for x in paper_curve):.3f} from its IL start over "
      f"{budget['recipes']['IL+RL, paper recipe (SGD 1e-3)']['updates']} updates")

# %% [markdown]
# ## Takeaway
#
# REINFORCE optimises the reached score directly, but with the paper's recipe (SGD, a moving-average
# baseline) a few dozen updates move an imitation policy little; the curves above show how much
# each run moved on starts the table never reports.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/05_rl_finetuning.py`.
#
# **1.** More updates (`rl.updates=240`)? Read the budget study above first: at which update does
# the paper recipe's selection score peak?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # an int: an update number
check("05.1", answer, budget=budget, updates=config.rl.updates)

# %% [markdown]
# **2.** A dearer step (`rl.rho=0.05`): give the discounted returns $G_t$ of the hand-checked
# episode (scores 0.5 → 0.7 → 0.9, STOP) with $\rho = 0.05$. What will the fine-tuned policy do with
# its number of steps (NoS)?

# %%
answer = None  # an array of 3 returns G_0, G_1, G_2
check("05.2", answer, beta=paper.beta)

# %% [markdown]
# **3.** Check the telescoping for a 5-step episode of your own: its 6 scores $s_0..s_5$ (the STOP
# step repeats the last) and, by hand, its undiscounted return.

# %%
answer = None  # a pair (list of 6 scores, the return)
check("05.3", answer, rho=paper.rho)

# %% [markdown]
# **4.** Write one REINFORCE update with the paper's baseline instead of the kit's:
# `update(ep, returns, baseline, config) -> (loss, new baseline)`, where the baseline is one number
# $b$ for every step (a 0-d tensor), as in "The paper's baseline beside the kit's" above. The loss
# subtracts the same $b$ from every $G_t$ (with the entropy bonus, as the kit's), then
# $b \leftarrow d\, b + (1 - d)\, \bar G$, with $\bar G$ the mean of $G_t$ over all the steps taken
# ($d$ = `rl.baseline_decay`). The check replays `train_rl`'s first update from the IL checkpoint on
# one room with your function, starting from $b = 0.1$ (at $b = 0$ every baseline gives the same
# loss), and compares the new $b$ and the weights with its own update with the paper's baseline.

# %%
one_room = train_worlds[:1]
answer = None  # a function update(ep, returns, baseline, config), the baseline one number
check("05.4", answer, init=best_checkpoint(run_dir, "IL (RGB+Segm.)", seeds[0]), worlds=one_room,
      starts=all_starts(one_room, "train"),
      config=dataclasses.replace(paper, episodes_per_update=4))
