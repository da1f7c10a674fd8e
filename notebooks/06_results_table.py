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
# The paper's Table I, reproduced on the kit's rooms. For every method and every start point of
# the val/test rooms (one heading per start position, fixed by the room), the agent runs greedily
# for at most $T = 40$ steps; its last caption is compared with the room's ground-truth annotation,
# the captions of all viewpoints scoring in $[0.95\, s_{max}, s_{max}]$.
#
# - **NoS** steps before STOP, **SoL** the score where it stopped (test starts), **SoL\*** the same on
#   validation starts, **SoL/s_max** SoL relative to the room's best (comparable across rooms);
# - **BLEU-1..4, METEOR, ROUGE_L, CIDEr** of the final captions against the annotation (pycocoevalcap;
#   CIDEr's document frequencies come from the whole evaluation corpus).
#
# Learned rows are the mean ± std over the preset's seeds; Random is sampled once per seed; Oracle
# walks the shortest path to the best viewpoint (an upper bound the paper does not report).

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
from esd_lib.app.plots import best_per_position, plot_room_map
from esd_lib.config import load_config
from esd_lib.evaluation.table import (
    METHODS,
    PAPER_ROWS,
    aggregate,
    baseline_rows,
    check_paper_order,
    evaluate_policy,
    evaluation_starts,
    results_markdown,
    write_results,
)
from esd_lib.pipeline import METHOD_DIRS, best_checkpoint, load_worlds, run_folder

config = load_config(preset, overrides)
seeds = config.seeds
run_dir = run_folder(run_dir)
worlds = load_worlds(config, "valtest")
starts = {k: evaluation_starts(worlds, k) for k in ("val", "test")}
print(f"{len(worlds)} val/test rooms: {len(starts['test'])} test starts, {len(starts['val'])} validation starts; "
      f"seeds {seeds}")

# %%
results = baseline_rows(worlds, seeds=seeds)
for method in METHOD_DIRS:
    rows = [evaluate_policy(load_policy(best_checkpoint(run_dir, method, s)), worlds, starts=starts) for s in seeds]
    results[method] = aggregate(rows)
    print(f"{method:36s} SoL {results[method]['SoL']:.4f}  NoS {results[method]['NoS']:.2f}  CIDEr {results[method]['CIDEr']:.3f}")
main = {m: results[m] for m in METHODS}
extra = {m: r for m, r in results.items() if m not in METHODS}
paths = write_results(main, run_dir, extra={"preset": config.name, "seeds": list(seeds),
                                            "test starts": len(starts["test"]), "val starts": len(starts["val"])})
(run_dir / "results_extra.json").write_text(json.dumps(extra, indent=1) + "\n")
display(Markdown(results_markdown(results)))

# %% [markdown]
# ## SoL and CIDEr per method, beside the paper's

# %%
names = list(METHODS) + list(extra)
fig, axes = plt.subplots(1, 2, figsize=(14, 4))
for ax, key in zip(axes, ["SoL", "CIDEr"]):
    kit = [results[m][key] for m in names]
    err = [results[m].get(f"{key}_std", 0.0) for m in names]
    paper = [PAPER_ROWS[m][key] if m in PAPER_ROWS else np.nan for m in names]
    x = np.arange(len(names))
    ax.bar(x - 0.2, kit, 0.4, yerr=err, label="this kit")
    ax.bar(x + 0.2, paper, 0.4, label="paper (AI2-THOR)")
    ax.set_xticks(x)
    ax.set_xticklabels(names, rotation=30, ha="right", fontsize=7)
    ax.set_title(key)
    ax.legend()
fig.tight_layout()

# %% [markdown]
# ## Where the agent goes, and what it would say
#
# Greedy episodes of the best IL+RL policy from three test starts, with the instruction a person
# holding the phone would hear at each step.

# %%
policy = load_policy(best_checkpoint(run_dir, "IL+RL (RGB+Segm.)", seeds[0]))
w_idx = len(worlds) - 1
w = worlds[w_idx]
sel = starts["test"][starts["test"][:, 0] == w_idx][::40][:3]
ep = run_episodes(policy, worlds, sel)
fig, axes = plt.subplots(1, len(sel), figsize=(5 * len(sel), 5), squeeze=False)
for i, ax in enumerate(axes[0]):
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_per_position(w.score), trajectory=w.viewpoint(traj),
                  best=w.viewpoint(w.best), label_objects=False)
    ax.set_title(f"SoL {ep.sol[i]:.3f} / s_max {w.s_max:.3f}")
    steps = [describe_action(int(a)) for a in ep.actions[i][ep.step_mask[i]]]
    print(f"episode {i}: " + "; ".join(steps))
    print(f"   first view: {str(w.scores.captions[traj[0]])!r} -> last view: {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()

# %% [markdown]
# ## How the kit's table compares with the paper's
#
# The orderings of the paper's table, checked on the kit's numbers (SoL on the test starts):

# %%
broken = check_paper_order(main)
for name in ["Random lowest", "RL-only below every IL row", "IL (RGB+Segm.) at least the single-input rows",
             "IL+RL at least IL (RGB+Segm.)", "Oracle on top"]:
    print(("BROKEN " if name in broken else "holds  ") + name)
assert results["Oracle"]["SoL"] >= results["Random"]["SoL"], "the oracle must beat chance"

# The gaps the paper's claims rest on, in the kit and in the paper (SoL, test starts).
for better, worse in [("IL (RGB+Segm.)", "IL (Segm.)"), ("IL (RGB+Segm.)", "IL (RGB)"),
                      ("IL+RL (RGB+Segm.)", "IL (RGB+Segm.)"), ("RL (RGB+Segm.)", "Random")]:
    kit_gap = results[better]["SoL"] - results[worse]["SoL"]
    spread = results[better].get("SoL_std", 0.0) + results[worse].get("SoL_std", 0.0)
    print(f"{better:18s} - {worse:15s} kit {kit_gap:+.4f} (seed std sum {spread:.4f})  "
          f"paper {PAPER_ROWS[better]['SoL'] - PAPER_ROWS[worse]['SoL']:+.4f}")

# %% [markdown]
# Why the numbers differ from the paper's, honestly:
#
# - **Different rooms and pictures.** The kit's rooms are procedural boxes rendered at 64 px by its own
#   ray caster, not AI2-THOR's 120 iTHOR scenes; scores depend on room layout and on what a small
#   captioner can name.
# - **A different score scale.** The paper does not give its normalisation, $\lambda$ or $N$; the kit's
#   choices (normalise by $\max(n, m)$, $\lambda = 5$, $N$ = the detector's object words) put scores on
#   another scale (s_max is above 1), so compare SoL/s_max across rows, not SoL with the paper's SoL.
# - **Captions from a small captioner.** The ground-truth annotation is the kit captioner's own
#   captions of the best views, so caption metrics measure "did the agent end where the best
#   captions are", as in the paper, but with a narrow vocabulary; CIDEr in particular depends on the
#   corpus.
# - **Smaller training.** The policy sees 32 px images and trains for minutes on a CPU, and the quick
#   preset uses 8 train rooms: the quick table shows the pipeline, not the paper's numbers. The
#   `paper` preset (README) is the comparison.
# - **Exact segmentation.** The kit's Segm. input is the renderer's exact class segmentation (the
#   paper's comes from PSPNet) and the kit's detector is derived from the same segmentation, so the
#   Segm. input carries the score's object term almost directly; on the paper preset IL (Segm.)
#   beats IL (RGB+Segm.), the one ordering of the paper the kit does not reproduce (README).
# - **RL.** The paper's recipe (SGD 1e-3, moving-average baseline) moves an IL policy little (the
#   paper saw -0.001 SoL, +0.004 SoL\*); from scratch, 60 updates on a CPU teach the kit's policy far
#   less than the paper's RL row shows (the gaps above). The extra row with an entropy bonus and
#   Adam shows what the options do.
