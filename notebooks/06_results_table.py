# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 06 · The results table
#
# room → viewpoints → renders → descriptions and detections → scores → demonstrations → policy → episodes → **metrics → table**
#
# The paper's Table I, reproduced on the kit's rooms, with the trivial baselines beside it. For
# every method and every start point of the val/test rooms (one heading per start position, fixed
# by the room), the agent runs greedily for at most $T = 40$ steps; its last caption is compared
# with the room's ground-truth annotation, the captions of all viewpoints scoring in
# $[0.95\, s_{max}, s_{max}]$.
#
# - **NoS** steps before STOP, **SoL** the score where it stopped (test starts), **SoL\*** and
#   **NoS\*** the same on validation starts, **SoL/s_max** SoL relative to the room's best (the kit's
#   score scale is its own, so compare rows on SoL/s_max);
# - **stop_rate** the share of episodes that called STOP within $T$ (the others are scored where
#   they stood after $T$ steps), **SoL/s_max stopped** the same over the stopped episodes only;
# - **BLEU-1..4, METEOR, ROUGE_L, CIDEr** of the final captions against the annotation.
#
# **Stay** stops at once, **Random** picks uniformly among the available actions, **Oracle** walks
# the shortest path to the best viewpoint. Learned rows are the mean ± std over the run's seeds; a
# single run shows its standard error over starts. No checkpoint was chosen on these starts
# (notebooks 04 and 05 select on the train rooms' held-out starts).

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"

# %%
import json

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.policy import load_policy
from esd_lib.app.instructions import describe_action
from esd_lib.app.plots import plot_room_map, use_style, wrap
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.caption_metrics import ALL_METRICS
from esd_lib.evaluation.methods import method_colour
from esd_lib.evaluation.table import (
    METHODS,
    ORDERINGS,
    PAPER_ROWS,
    Run,
    baseline_runs,
    check_paper_order,
    evaluate_runs,
    evaluation_starts,
    ground_truth,
    paper_targets,
    results_markdown,
    write_results,
)
from esd_lib.pipeline import METHOD_DIRS, best_checkpoint, load_worlds_by_segmentation, run_folder, segmentation_of

use_style()
config = load_config(preset, overrides)
seeds = config.seeds
run_dir = run_folder(run_dir)
worlds = load_worlds_by_segmentation(config, "valtest", (config.segmentation, "oracle"))
test_worlds = worlds[config.segmentation]
starts = {k: evaluation_starts(test_worlds, k) for k in ("val", "test")}
metrics = ALL_METRICS if config.meteor else tuple(m for m in ALL_METRICS if m != "METEOR")
print(f"{len(test_worlds)} val/test rooms: {len(starts['test'])} test starts, {len(starts['val'])} validation "
      f"starts; seeds {seeds}" + ("" if config.meteor else "; METEOR left out (meteor=false)"))

# %% [markdown]
# ## SoL and NoS, written out
#
# Both are plain means over the test episodes: NoS the steps taken before STOP ($T$ if the agent
# never stopped), SoL the score of the viewpoint it ended at. Here for Random, computed from the
# episodes directly and checked against the table's row below.

# %%
runs = baseline_runs(test_worlds, seeds)
for method in METHOD_DIRS:
    for seed in seeds:
        runs.append(Run(method, load_policy(best_checkpoint(run_dir, method, seed)),
                        worlds[segmentation_of(method, config)], seed))
results = evaluate_runs(runs, starts, metrics=metrics)
ep = run_episodes(runs[2].policy, test_worlds, starts["test"], greedy=False, seed=runs[2].seed)
nos, sol = ep.nos.mean(), ep.sol.mean()
print(f"Random seed {runs[2].seed}: NoS = mean steps = {nos:.2f}, SoL = mean final score = {sol:.4f}, "
      f"stopped {ep.stopped.mean():.0%}")
if len(seeds) == 1:
    assert abs(results["Random"]["NoS"] - nos) < 1e-9 and abs(results["Random"]["SoL"] - sol) < 1e-9

# %% [markdown]
# ## How the references are built
#
# The ground-truth annotation of a room is every distinct caption of its target band, best first;
# every episode in that room is scored against all of them.

# %%
w = test_worlds[0]
refs = ground_truth(w)
print(f"{w.room_id}: {len(w.targets())} viewpoints in [0.95 s_max, s_max], {len(refs)} distinct captions:")
for r in refs[:6]:
    print("  ", r)

# %% [markdown]
# ## The table

# %%
main = {m: results[m] for m in METHODS}
extra = {m: r for m, r in results.items() if m not in METHODS}
paths = write_results(main, run_dir, extra={"preset": config.name, "seeds": list(seeds),
                                            "test starts": len(starts["test"]), "val starts": len(starts["val"]),
                                            "metrics": list(metrics)})
(run_dir / "results_extra.json").write_text(json.dumps(extra, indent=1) + "\n")
display(Markdown(results_markdown(results)))

# %% [markdown]
# ## SoL / s_max per method, this run beside the committed paper-preset run
#
# SoL / s_max is comparable across rooms and presets; the paper's own SoL is on another scale and
# is not drawn. Error bars: the seeds' std where there are several seeds, else the standard error
# over starts.

# %%
committed_path = REPO / "data" / "results" / "paper" / "results.json"
committed = json.loads(committed_path.read_text()) if committed_path.exists() else {}
names = [m for m in METHODS if m in results]
fig, axes = plt.subplots(1, 2, figsize=(15, 4.6))
for ax, key, label in ((axes[0], "SoL/s_max", "SoL / s_max (test starts)"), (axes[1], "NoS", "NoS (test starts)")):
    x = np.arange(len(names))
    for offset, table, name in ((-0.2, results, f"this run ({config.name})"), (0.2, committed, "committed paper preset")):
        if not table:
            continue
        vals = [table.get(m, {}).get(key, np.nan) for m in names]
        errs = [table.get(m, {}).get(f"{key}_std", table.get(m, {}).get(f"{key}_se", 0.0)) for m in names]
        ax.bar(x + offset, vals, 0.4, yerr=errs, color=[method_colour(m) for m in names],
               alpha=1.0 if offset < 0 else 0.45, edgecolor="k", label=name)
    ax.set_xticks(x)
    ax.set_xticklabels([wrap(m, 9) for m in names], fontsize=8)  # about 9 characters fit under a bar
    ax.set_ylabel(label)
    ax.legend()
fig.tight_layout()

# %% [markdown]
# ## Where the agent goes, and what it would say
#
# Greedy episodes of IL+RL (RGB+Segm.) from test starts of one room, with the instruction a person
# holding the phone would hear at each step.

# %%
n_shown = 3
policy = load_policy(best_checkpoint(run_dir, "IL+RL (RGB+Segm.)", seeds[0]))
w_idx = len(test_worlds) - 1
w = test_worlds[w_idx]
sel = starts["test"][starts["test"][:, 0] == w_idx][::40][:n_shown]
ep = run_episodes(policy, test_worlds, sel)
print(f"{len(sel)} test starts of {w.room_id}:")
fig, axes = plt.subplots(1, len(sel), figsize=(5 * len(sel), 5.8), squeeze=False)
for i, ax in enumerate(axes[0]):
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=(w.score / w.s_max).reshape(-1, 8).max(1), vmin=0, vmax=1,
                  trajectory=w.viewpoint(traj), best=w.viewpoint(w.best), label_objects=False, legend=i == 0)
    ax.set_title(f"SoL {ep.sol[i] / w.s_max:.2f} s_max, NoS {ep.nos[i]}")
    steps = [describe_action(int(a)) for a in ep.actions[i][ep.step_mask[i]]]
    print(f"episode {i}: " + "; ".join(steps))
    print(f"   first view: {str(w.scores.captions[traj[0]])!r} -> last view: {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()

# %% [markdown]
# ## The checks this table must pass, and how it compares with the paper's
#
# On every preset the oracle must be on top, and the learned agents must end clearly above an agent
# that stops at once and above Random (SoL / s_max, test starts): by 0.05 with the captioner and the
# paragraph describer, and at all with dense captions (`describer=dense`), whose score favours views
# of one large, well-boxed object (notebook 08 measures it and compares the three tasks). The
# paper's orderings are then checked on the same column, with the gaps beside the paper's.

# %%
r = {m: results[m]["SoL/s_max"] for m in METHODS}
margin = 0.0 if config.describer == "dense" else 0.05
for m in ("IL (RGB+Segm.)", "IL+RL (RGB+Segm.)"):
    print(f"{m:18s} SoL/s_max {r[m]:.3f}: {r[m] - r['Random']:+.3f} over Random, {r[m] - r['Stay']:+.3f} over Stay")
    assert r[m] >= max(r["Random"], r["Stay"]) + margin, f"{m} is not {margin} above Random and Stay"
assert r["Oracle"] >= max(r.values()), "the oracle must be on top"
broken = check_paper_order(results)
for name in ORDERINGS:
    print(("BROKEN " if name in broken else "holds  ") + name)
for better, worse in [("IL (RGB+Segm.)", "IL (Segm.)"), ("IL (RGB+Segm.)", "IL (RGB)"),
                      ("IL+RL (RGB+Segm.)", "IL (RGB+Segm.)"), ("RL (RGB+Segm.)", "Random")]:
    gap = results[better]["SoL/s_max"] - results[worse]["SoL/s_max"]
    spread = results[better].get("SoL/s_max_std", results[better]["SoL/s_max_se"]) + \
        results[worse].get("SoL/s_max_std", results[worse]["SoL/s_max_se"])
    paper_gap = PAPER_ROWS[better]["SoL"] / PAPER_ROWS["IL+RL (RGB+Segm.)"]["SoL"] - \
        PAPER_ROWS[worse]["SoL"] / PAPER_ROWS["IL+RL (RGB+Segm.)"]["SoL"]
    print(f"{better:18s} - {worse:15s} kit {gap:+.4f} (spread {spread:.4f}); "
          f"paper {paper_gap:+.4f} in units of its best row's SoL")
seg_cost = results["IL (RGB+oracle Segm.)"]["SoL/s_max"] - results["IL (RGB+Segm.)"]["SoL/s_max"]
print(f"exact instead of learned segmentation: {seg_cost:+.4f} SoL/s_max")

# %% [markdown]
# On the paper preset the kit sets itself targets beyond those checks (issue "3 of 6"): IL (RGB+Segm.)
# at least 0.85, IL+RL at least 0.88 with a gain over IL of +0.02 and more than twice either row's
# seed std, RL from scratch 0.05 above Random, IL+RL's NoS at most 1.5 times the oracle's, and the
# paper's orderings. They are printed, not asserted: a missed target is reported with the study that
# explains it (README, "Results table, paper preset"), never hidden by a softer check.

# %%
if config.name == "paper":
    for target, reached, ok in paper_targets(results):
        print(f"{'reached' if ok else 'MISSED ':8s} {target:48s} {reached}")

# %% [markdown]
# ## Takeaway
#
# A table is honest when it stands beside what doing nothing (Stay) and chance (Random) reach, with
# its errors, and when nothing in it was tuned on its own starts. The assertions above fail the
# series when the learned agents stop beating those baselines.
#
# ## Exercises
#
# 1. Evaluate with `overrides = ["meteor=false"]` (no Java needed): which columns change?
# 2. Pick a test episode that ends below 0.8 s_max above and explain, from its instructions and its
#    last caption, what went wrong.
# 3. Compare the oracle-segmentation row with IL (RGB+Segm.): what do the segmenter's errors cost?
