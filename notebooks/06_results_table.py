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
# The paper's Table I, reproduced on the kit's rooms, beside the yardsticks a careful reader asks
# for first. For every method and every start point of the val/test rooms (one heading per start
# position, fixed by the room), the agent runs greedily for at most $T = 40$ steps; its last caption
# is compared with the room's ground-truth annotation, the captions of all viewpoints scoring in
# $[0.95\, s_{max}, s_{max}]$.
#
# - **NoS** steps before STOP, **SoL** the score where it stopped (test starts), **SoL\*** and
#   **NoS\*** the same on validation starts, **SoL/s_max** SoL relative to the room's best (the kit's
#   score scale is its own, so compare rows on SoL/s_max);
# - **stop_rate** the share of episodes that called STOP within $T$, **SoL/s_max stopped** the same
#   over the stopped episodes only;
# - behaviour: **stopped_at_start** (STOP at $t = 0$), **in_band** (ending in
#   $[0.95\, s_{max}, s_{max}]$), **NoS_median**, **NoS_p90**, and
#   **contrast** $= (\mathrm{SoL} - \bar s_{room}) / (s_{max} - \bar s_{room})$, which is 0 for an
#   average view of the room and 1 at its best (SoL/s_max starts near 0.65 for doing nothing);
# - **BLEU-1..4, METEOR, ROUGE_L, CIDEr** of the final captions against the annotation.
#
# The rows (one registry, `esd_lib.evaluation.methods`): **Stay** stops at once, **Random** picks
# uniformly among the available actions; **Look around** turns through its 8 headings and keeps the
# best view, **Look around + climb** also steps toward the best view while that finds better ones —
# both use only the scores of views they have seen, as an agent can; **Best within one move**,
# **Nearest band** and **Oracle** read the score table of views the agent has not seen (privileged,
# marked †). Learned rows are the mean ± std (ddof = 1) over the run's seeds; a single run shows its
# standard error clustered by room. Checkpoints were chosen on the train rooms' held-out starts
# (notebooks 04 and 05), never on these.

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
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from esd_lib.agent.episodes import run_episodes
from esd_lib.app.instructions import describe_action
from esd_lib.app.plots import (
    best_per_position,
    clipped_scale,
    map_grid,
    plot_room_map,
    use_style,
    wrap,
)
from esd_lib.app.tables import Table
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.caption_metrics import ALL_METRICS
from esd_lib.evaluation.methods import REGISTRY, YARDSTICKS, method_colour
from esd_lib.evaluation.seeds import git_commit, write_starts
from esd_lib.evaluation.statistics import clustered_se
from esd_lib.evaluation.table import (
    METHODS,
    PAPER_ROWS,
    Run,
    baseline_runs,
    compact_markdown,
    compare,
    evaluate_runs,
    evaluation_starts,
    ground_truth,
    judge_orderings,
    paper_targets,
    public,
    results_markdown,
    row_label,
    write_results,
)
from esd_lib.pipeline import (
    METHOD_DIRS,
    load_method_policy,
    load_worlds_by_segmentation,
    rl_selection,
    run_folder,
    segmentation_of,
)

use_style()
config = load_config(preset, overrides)
seeds = config.seeds
run_dir = run_folder(run_dir)
worlds = load_worlds_by_segmentation(config, "valtest", (config.segmentation, "oracle"))
test_worlds = worlds[config.segmentation]
starts = {k: evaluation_starts(test_worlds, k) for k in ("val", "test")}
metrics = ALL_METRICS if config.meteor else tuple(m for m in ALL_METRICS if m != "METEOR")
print(f"{len(test_worlds)} val/test rooms: {len(starts['test'])} test starts, "
      f"{len(starts['val'])} validation starts; seeds {seeds}"
      + ("" if config.meteor else "; METEOR left out (meteor=false)"))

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
        runs.append(Run(method, load_method_policy(run_dir, method, seed, config),
                        worlds[segmentation_of(method, config)], seed))
results = evaluate_runs(runs, starts, metrics=metrics)
random_run = next(r for r in runs if r.method == "Random")
ep = run_episodes(random_run.policy, test_worlds, starts["test"], greedy=False,
                  seed=random_run.seed)
nos, sol = ep.nos.mean(), ep.sol.mean()
print(f"Random seed {random_run.seed}: NoS = mean steps = {nos:.2f}, "
      f"SoL = mean final score = {sol:.4f}, stopped {ep.stopped.mean():.0%}")
if len(seeds) == 1:
    assert abs(results["Random"]["NoS"] - nos) < 1e-9 and abs(results["Random"]["SoL"] - sol) < 1e-9

# %% [markdown]
# ## Look around, computed by hand
#
# Look around ends at the best of the 8 views of its start position, so its SoL/s_max is a direct
# computation from the worlds' scores: $\frac{1}{N}\sum_i \max_h s(p_i, h) / s_{max}$. The table's
# row must equal it.

# %%
direct = np.mean([test_worlds[w].score[v // 8 * 8:v // 8 * 8 + 8].max() / test_worlds[w].s_max
                  for w, v in starts["test"]])
print(f"Look around SoL/s_max: table {results['Look around']['SoL/s_max']:.4f}, "
      f"by hand {direct:.4f}")
assert abs(results["Look around"]["SoL/s_max"] - direct) < 1e-6

# %% [markdown]
# ## How the references are built
#
# The ground-truth annotation of a room is every distinct caption of its target band, best first;
# every episode in that room is scored against all of them.

# %%
w = test_worlds[0]
refs = ground_truth(w)
print(f"{w.room_id}: {len(w.targets())} viewpoints in [0.95 s_max, s_max], "
      f"{len(refs)} distinct captions:")
for r in refs[:6]:
    print("  ", r)

# %% [markdown]
# ## The table

# %%
fine_tuned = [m for m in METHOD_DIRS if REGISTRY[m].training in ("rl", "il+rl")]
selections = [rl_selection(run_dir, m, seed) for m in fine_tuned for seed in seeds]
for sel in selections:
    print(f"{sel['method']}, seed {sel['seed']}: best.pt is update {sel['chosen_update']} "
          f"(selection SoL/s_max {sel['selection_SoL/s_max']:.4f}); "
          f"update 0, the initial policy (never chosen): {sel['update_0_selection_SoL/s_max']:.4f}")
    assert sel["chosen_update"] >= 1

# %%
main = {m: results[m] for m in METHODS}
extra = {m: public(r) for m, r in results.items() if m not in METHODS}
comparisons = [compare(results, m, y) for m in METHOD_DIRS for y in YARDSTICKS]
orderings = judge_orderings(results)
paths = write_results(main, run_dir, meta={
    "preset": config.name, "commit": git_commit(), "seeds": list(seeds),
    "test starts": len(starts["test"]), "val starts": len(starts["val"]), "rooms": len(test_worlds),
    "metrics": list(metrics),
    "protocol": f"demos.target={config.demos.target}, K={config.il.batch_trajectories}",
    "rl_selection": selections, "comparisons": [c.to_dict() for c in comparisons],
    "orderings": {o.name: {"verdict": o.verdict, "pairs": [p.to_dict() for p in o.pairs]}
                  for o in orderings}})
(run_dir / "results_extra.json").write_text(json.dumps(extra, indent=1) + "\n")
write_starts(results, run_dir, starts["test"])  # per-start values: seeds are pooled from them
display(Markdown(compact_markdown(results)))  # the columns compared first; every column below


def protocol_banner(config, results) -> str:
    """Which of the paper's protocol settings (band target, trajectories per IL step K) this run
    changes, and the learned rows' NoS beside the paper's: the NoS column depends on them."""
    paper = load_config("paper")
    settings = (("demos.target", lambda c: c.demos.target), ("K = il.batch_trajectories",
                                                             lambda c: c.il.batch_trajectories))
    changed = [f"{name} = {get(config)} (paper: {get(paper)})" for name, get in settings
               if get(config) != get(paper)]
    learned = [m for m in PAPER_ROWS if REGISTRY[m].kind == "learned" and m in results]
    ours = [results[m]["NoS"] for m in learned]
    theirs = [PAPER_ROWS[m]["NoS"] for m in learned]
    nos = (f"the learned rows' NoS is {min(ours):.1f}–{max(ours):.1f} here, {min(theirs):.1f}–"
           f"{max(theirs):.1f} in the paper")
    if not changed:
        return f"**Protocol: the paper's** (preset `{config.name}`): {nos}."
    return (f"**Protocol: not the paper's.** Preset `{config.name}` uses {'; '.join(changed)}; "
            f"{nos}. Compare NoS with the paper's on the paper preset (`--preset paper`), which "
            f"keeps the paper's protocol.")


display(Markdown(protocol_banner(config, results)))

# %%
display(Markdown(results_markdown(results)))

# %% [markdown]
# ## SoL / s_max and contrast per method, this run beside the committed paper-preset run
#
# Both are comparable across rooms and presets; the paper's own SoL is on another scale and is not
# drawn. Bars: this run, with the seeds' std where there are several seeds, else the standard error
# clustered by room; diamonds: the committed paper-preset table (`data/results/paper/`). The dotted
# line is Look around: a learned row left of it has learned less than turning on the spot gives.

# %%
committed_path = REPO / "data" / "results" / "paper" / "results.json"
committed = json.loads(committed_path.read_text()) if committed_path.exists() else {}
committed_meta_path = committed_path.with_name("results_meta.json")
committed_meta = json.loads(committed_meta_path.read_text()) if committed_meta_path.exists() else {}
made_by = sorted(set((committed_meta.get("commits") or {}).values())
                 | {committed_meta.get("commit")} - {None})
print(f"committed paper-preset table: seeds {committed_meta.get('seeds')}, made by commit "
      f"{', '.join(c[:10] for c in made_by) or 'unrecorded'}; this run: {git_commit()[:10]}"
      + ("" if git_commit() in made_by else " (another commit: the code may differ)"))
names = [m for m in METHODS if m in results]
fig, axes = plt.subplots(1, 2, figsize=(8.5, 5.2), sharey=True)
y = np.arange(len(names))[::-1]
for ax, key in ((axes[0], "SoL/s_max"), (axes[1], "contrast")):
    vals = [results[m][key] for m in names]
    # one standard error clustered by room (the table has it for SoL/s_max; contrast from its
    # per-start values)
    errs = [results[m].get(f"{key}_std", results[m].get(f"{key}_se_rooms"))
            or (clustered_se(results[m]["_starts"][key], results[m]["_starts"]["room"])
                if "_starts" in results[m] else 0.0) for m in names]
    ax.barh(y, vals, xerr=errs, color=[method_colour(m) for m in names], edgecolor="k", lw=0.5)
    old = [committed.get(m, {}).get(key, np.nan) for m in names]
    if np.isfinite(old).any():
        ax.plot(old, y, "D", color="k", mfc="none", ms=5)
    ax.axvline(results["Look around"][key], color=method_colour("Look around"), ls=":", lw=1.5)
    ax.set_xlabel(f"{key} (test starts)")
    ax.set_xlim(0 if key == "contrast" else 0.5, 1.02)
axes[0].set_yticks(y)
axes[0].set_yticklabels([row_label(m) for m in names], fontsize=8)
fig.legend(handles=[Patch(facecolor="white", edgecolor="k",
                          label=f"bar: this run ({config.name}), coloured by method"),
                    Line2D([], [], marker="D", ls="", color="k", mfc="none",
                           label="committed paper-preset run"),
                    Line2D([], [], ls=":", color=method_colour("Look around"),
                           label="Look around, this run"),
                    Line2D([], [], color="k", label="± 1 se, clustered by room")],
           loc="lower center", ncol=2, fontsize=8, bbox_to_anchor=(0.5, -0.02))
fig.tight_layout(rect=(0, 0.1, 1, 1))

# %% [markdown]
# ## Where each learned row stands
#
# Every "A over B" below is a paired difference on the same test starts, with a 95 % interval
# clustered by room (`esd_lib.evaluation.statistics`): it **holds** when the interval lies above 0,
# is a **tie** when it contains 0, and is **broken** when it lies below.

# %%
for c in comparisons:
    print(c)
around = {m: compare(results, m, "Look around") for m in METHOD_DIRS}
stands = []
for m in METHOD_DIRS:
    r = results[m]["SoL/s_max"]
    above = [y for y in YARDSTICKS if compare(results, m, y).verdict == "holds"]
    below = [y for y in YARDSTICKS if compare(results, m, y).verdict == "broken"]
    tied = [y for y in YARDSTICKS if y not in above and y not in below]
    stands.append(f"- **{m}** ({r:.3f}): above {', '.join(above) or 'none'}; "
                  f"tied with {', '.join(tied) or 'none'}; below {', '.join(below) or 'none'}.")
best_learned = max(METHOD_DIRS, key=lambda m: results[m]["SoL/s_max"])
display(Markdown("\n".join(stands) + f"\n\nThe best learned row, {best_learned}, reaches "
                 f"{results[best_learned]['SoL/s_max']:.3f} against Look around's "
                 f"{results['Look around']['SoL/s_max']:.3f} "
                 f"({around[best_learned].diff:+.3f}, interval [{around[best_learned].low:+.3f}, "
                 f"{around[best_learned].high:+.3f}]: {around[best_learned].verdict})."))

# %% [markdown]
# ## Why imitation loses
#
# Imitation learning copies an expert that knows where the band is: the demonstrations are shortest
# paths to a band viewpoint (`Nearest band (privileged)` is that expert run as an agent; the
# paper preset's demonstrations draw a random band viewpoint instead of the nearest). Imitation
# can only do as well as it can tell, from what it sees, which action the expert takes. At a start
# $v$ the expert may take any action of $\mathcal A^*(v)$, the first steps of a shortest path to the
# nearest band viewpoint (`esd_lib.agent.demonstrations.expert_actions`). The imitator's
# first-action agreement is the share of test starts where its first action lies in $\mathcal A^*$.
# A policy that sees only a label $g(v)$ of the start (here its caption) can agree at most on
#
# $$\frac{1}{N}\sum_{g}\max_a \big|\{v : g(v) = g,\ a \in \mathcal A^*(v)\}\big|$$
#
# of the starts (`best_agreement`): starts that look alike but want different actions cannot all
# be right. That is partial observability, measured.

# %%
from esd_lib.agent.demonstrations import best_agreement, expert_actions

il_row = "IL (RGB+Segm.)"
il_ep = run_episodes(load_method_policy(run_dir, il_row, seeds[0], config),
                     worlds[segmentation_of(il_row, config)], starts["test"])
allowed = np.stack([expert_actions(test_worlds[w], v) for w, v in starts["test"]])
first = il_ep.actions[:, 0]
agreement = float(allowed[np.arange(len(first)), first].mean())
captions = np.array([f"{test_worlds[w].room_id}|{test_worlds[w].scores.captions[v]}"
                     for w, v in starts["test"]])
ceiling = best_agreement(captions, allowed)
expert_stops = float(allowed[:, 0].mean())
display(Table(["", "SoL/s_max", "first-action agreement with the expert"], [
    ["Nearest band (privileged), the expert", results["Nearest band (privileged)"]["SoL/s_max"],
     "1.000"],
    [f"{il_row}, seed {seeds[0]}", results[il_row]["SoL/s_max"], f"{agreement:.3f}"],
    ["best a policy reading only the start's caption can do", "", f"{ceiling:.3f}"],
], align="lrr"))
display(Markdown(
    f"On the {len(first)} test starts the expert STOPs at once at {expert_stops:.0%} (the start "
    f"is in the band) and walks at the others. {il_row}'s first action is one the expert may take "
    f"at {agreement:.0%} of the starts. A policy that knew only the start's caption and room could "
    f"be right at no more than {ceiling:.0%}: "
    + ("starts whose views read alike want different first moves, because where the band lies "
       "is not in the view. The imitator also sees the image, so it is not bound by this figure, "
       "but it faces the same ambiguity: it learns the move that demonstrations from such views "
       "usually take, not the way to the best view near it. Look around needs no such knowledge; "
       "it compares the 8 views it sees." if ceiling < 1 else
       "the caption alone would tell the expert's move here, so the loss is in the learning.")
    + (f" And {il_row} is {ceiling - agreement:.2f} below even that figure on rooms it never saw: "
       "part of what it loses is generalisation, not the view's ambiguity." if agreement < ceiling
       else "")))
assert 0 <= agreement <= 1 and 0 <= ceiling <= 1
assert allowed.any(axis=1).all()  # the expert has a move (or STOP) at every start

# %% [markdown]
# ## Where the agent goes, and what it would say
#
# Greedy episodes of the best learned row from the test starts, with the instruction a person
# holding the phone would hear at each step: its best success (ends in the band, after the most
# steps), a failure (ends lowest) and its longest walk. Beside each, where Look around ends from the
# same start: a learned step earns something only where it reaches a view the start's 8 headings
# do not show.

# %%
policy = load_method_policy(run_dir, best_learned, seeds[0], config)
test_starts = starts["test"]
ep = run_episodes(policy, worlds[segmentation_of(best_learned, config)], test_starts)
around_ep = run_episodes(REGISTRY["Look around"].policy(), test_worlds, test_starts)
rel = ep.sol / ep.s_max
success = np.flatnonzero(rel >= 0.95)
picks = {"success": success[np.argmax(ep.nos[success])] if len(success) else int(np.argmax(rel)),
         "failure": int(np.argmin(rel)), "longest walk": int(np.argmax(ep.nos))}
# most positions have a heading near s_max: a scale clipped to the data shows where they do not
best_rel = [best_per_position(w.score) / w.s_max for w in test_worlds]
lo, hi = clipped_scale(best_rel)
fig, axes = map_grid([test_worlds[int(ep.world_index[i])].room for i in picks.values()])
for ax, (kind, i) in zip(axes, picks.items()):
    w = test_worlds[int(ep.world_index[i])]
    traj = ep.trajectory(i)
    plot_room_map(w.room, ax=ax, values=best_rel[int(ep.world_index[i])], vmin=lo, vmax=hi,
                  trajectory=w.viewpoint(traj), best=w.viewpoint(w.best), label_objects=False,
                  legend=ax is axes[0], colorbar_label="best heading's score / s_max", extend="min")
    ax.set_title(wrap(f"{kind}: {w.room_id}, SoL {rel[i]:.2f} s_max, NoS {ep.nos[i]} "
                      f"(Look around {around_ep.sol[i] / w.s_max:.2f})", 34))
    steps = [describe_action(int(a)) for a in ep.actions[i][ep.step_mask[i]]]
    print(f"{kind}: " + ("; ".join(steps) or "stop at once"))
    print(f"   first view: {str(w.scores.captions[traj[0]])!r} -> "
          f"last view: {str(w.scores.captions[traj[-1]])!r}")
fig.tight_layout()
turn_share = float((np.concatenate(best_rel) >= 0.9).mean())
display(Markdown(f"At {turn_share:.0%} of the test rooms' positions one of the 8 headings already "
                 f"scores at least 0.9 s_max (the colour scale starts at {lo:.2f}): turning on the "
                 f"spot is nearly enough, which is why Look around "
                 f"({results['Look around']['SoL/s_max']:.3f}) is the row a learned agent "
                 f"has to beat."))

# %% [markdown]
# ## The kit's own agent: a walk to a view its start cannot show
#
# *Learned (kit recipe)* (trained in notebook 04) looks around, then makes one move to the
# neighbouring view its network predicts best, and comes back if that view is worse. It ends at a
# view it has seen, so it can never end below Look around on a start (asserted); whatever it gains
# comes from the starts where it walked. Its best walk is drawn below, beside the probe's.

# %%
kit = "Learned (kit recipe)"
kit_worlds = worlds[segmentation_of(kit, config)]
kit_ep = run_episodes(load_method_policy(run_dir, kit, seeds[0], config), kit_worlds, test_starts)
assert (kit_ep.sol >= around_ep.sol - 1e-6).all(), "the look-ahead must never end below Look around"
ends = np.array([kit_ep.trajectory(i)[-1] for i in range(len(test_starts))])
walked = ends // 8 != test_starts[:, 1] // 8
gain = (kit_ep.sol - around_ep.sol) / kit_ep.s_max
kit_cmp = compare(results, kit, "Look around")
print(f"{kit}: ends at another position from {walked.mean():.1%} of the {len(test_starts)} test "
      f"starts; there it gains {gain[walked].mean() if walked.any() else 0.0:+.4f} s_max on "
      f"average over Look around (better on "
      f"{(gain[walked] > 1e-9).mean() if walked.any() else 0.0:.0%} of them). "
      f"Over all starts: {kit_cmp}")
ok = kit_cmp.diff >= 0.02 and kit_cmp.low > 0 and results[kit]["NoS"] <= 10
print(f"{'reached' if ok else 'MISSED'}: the target >= Look around + 0.02 "
      f"(interval above 0) at NoS <= 10 "
      f"(NoS here {results[kit]['NoS']:.2f}; the target is set for the paper preset's three seeds)")

# %% [markdown]
# *Look around, then probe* (no learning, issue 34) builds on the score field of notebook 02: after
# looking around it visits the views one step away in the order the scores it has seen predict
# (the score at the same absolute heading), within 10 actions, and ends at the best view seen. It
# too can never end below Look around (asserted).

# %%
probe = "Look around, then probe"
# the table's own per-start values: the rows were run on these test starts above
probe_gain = results[probe]["_starts"]["SoL/s_max"] - results["Look around"]["_starts"]["SoL/s_max"]
assert (probe_gain >= -1e-6).all(), "probing must never end below Look around"
probe_vs_around = compare(results, probe, "Look around")
probe_vs_kit = compare(results, kit, probe)
print(f"{probe}: better than Look around on {(probe_gain > 1e-9).mean():.0%} of the test starts; "
      f"{probe_vs_around}\n{kit} against it: {probe_vs_kit}")
ok = probe_vs_around.diff >= 0.02 and probe_vs_around.low > 0 and results[probe]["NoS"] <= 10
print(f"{'reached' if ok else 'MISSED'}: Look around + 0.02 at NoS <= 10 "
      f"(NoS {results[probe]['NoS']:.2f}); "
      f"the privileged one-step bound, Best within one move, is "
      f"""{results['Best within one move (privileged)']['SoL/s_max']
           - results['Look around']['SoL/s_max']:+.4f} """
      "over Look around")

# %% [markdown]
# Where walking pays: for each of the two agents that walk after looking around, the test start
# where it gained most over Look around, drawn with its path (Look around ends at the start's
# best heading, at the red circle).

# %%
def best_walk(episodes):
    """The test start where ``episodes`` gained most over Look around by ending at another
    position than the start's (None when they never did better)."""
    ends = np.array([episodes.trajectory(i)[-1] for i in range(len(test_starts))])
    gain = (episodes.sol - around_ep.sol) / episodes.s_max
    better = np.flatnonzero((ends // 8 != test_starts[:, 1] // 8) & (gain > 1e-9))
    return int(better[np.argmax(gain[better])]) if len(better) else None


probe_ep = run_episodes(REGISTRY[probe].policy(), test_worlds, test_starts)
assert np.allclose(probe_ep.sol / probe_ep.s_max, results[probe]["_starts"]["SoL/s_max"], atol=1e-6)
walks = {name: (episodes, ep_worlds, best_walk(episodes))
         for name, episodes, ep_worlds in ((kit, kit_ep, kit_worlds),
                                           (probe, probe_ep, test_worlds))}
walks = {name: walk for name, walk in walks.items() if walk[2] is not None}
if walks:
    fig, axes = map_grid([w_[int(e.world_index[i])].room for e, w_, i in walks.values()])
    for ax, (name, (episodes, ep_worlds, i)) in zip(axes, walks.items()):
        w = ep_worlds[int(episodes.world_index[i])]
        traj = episodes.trajectory(i)
        rel_w = best_per_position(w.score) / w.s_max
        lo_w, hi_w = clipped_scale([rel_w])
        plot_room_map(w.room, ax=ax, values=rel_w, vmin=lo_w, vmax=hi_w,
                      trajectory=w.viewpoint(traj), best=w.viewpoint(w.best), label_objects=False,
                      legend=ax is axes[0], colorbar_label="best heading's score / s_max",
                      extend="min")
        ax.set_title(wrap(f"{name}, {w.room_id}: {episodes.sol[i] / w.s_max:.2f} s_max, Look "
                          f"around {around_ep.sol[i] / w.s_max:.2f} (NoS {episodes.nos[i]})", 40))
        steps = episodes.actions[i][episodes.step_mask[i]]
        print(f"{name}: " + "; ".join(describe_action(int(a)) for a in steps))
        print(f"   best of the start's 8 headings: "
              f"{str(w.scores.captions[around_ep.trajectory(i)[-1]])!r}\n"
              f"   the view it walked to:          {str(w.scores.captions[traj[-1]])!r}")
    fig.tight_layout()
else:
    print("neither agent ended better than Look around at another position on any test start")

# %% [markdown]
# How the recipe was chosen: `benchmarks/bench_agent_study.py` trains each variant on the train
# rooms, picks the one with the best selection SoL / s_max, and reports each variant's paired
# difference against Look around on the test starts (a committed study of this preset, not this
# run). Two rows bound the design: the plan with the true scores ahead (a perfect network) and
# stepping to a random neighbour (a network that learned nothing).

# %%
study_path = REPO / "benchmarks" / "results" / f"agent_study_{config.name}.json"
if study_path.exists():
    study = json.loads(study_path.read_text())
    rows = {n: r["test"] for n, r in study["rows"].items() if n != "Look around"}
    fig, ax = plt.subplots(figsize=(8.5, 0.45 * len(rows) + 1.2))
    y = np.arange(len(rows))[::-1]
    diffs = np.array([r["over_look_around"] for r in rows.values()])
    lows, highs = np.array([r["interval"] for r in rows.values()]).T
    ax.errorbar(diffs, y, xerr=[diffs - lows, highs - diffs], fmt="o", color="k", capsize=3)
    ax.axvline(0, color=method_colour("Look around"), ls=":")
    ax.set_yticks(y)
    ax.set_yticklabels([n + (" (chosen)" if n == study["chosen"] else "") for n in rows],
                       fontsize=8)
    ax.set_xlabel(f"SoL / s_max over Look around, {study['test_starts']} test starts "
                  f"(95 % paired interval)")
    fig.tight_layout()
else:
    print(f"no committed study for the {config.name!r} preset ({study_path.name}): "
          f"run benchmarks/bench_agent_study.py")

# %% [markdown]
# ## The checks this table must pass, and the paper's orderings
#
# On every preset the oracle must be on top, and the two imitation rows, IL (RGB+Segm.) and
# IL+RL (RGB+Segm.), must end above an agent that stops at once and above Random (SoL / s_max,
# test starts): by 0.05 with the captioner and the paragraph describer, and at all with dense
# captions (`describer=dense`), whose score favours views of one large, well-boxed object
# (notebook 08 measures it). These are asserted. The table's other learned rows that are not an
# IL variant are printed beside them, without a margin to pass. The paper's
# orderings are then judged by their paired intervals — each statement printed below is the
# verdict of its intervals, not of the means — with the gaps beside the paper's.

# %%
r = {m: results[m]["SoL/s_max"] for m in METHODS}
margin = 0.0 if config.describer == "dense" else 0.05
checked = ("IL (RGB+Segm.)", "IL+RL (RGB+Segm.)")
others = [m for m in METHODS
          if REGISTRY[m].kind == "learned" and m not in checked and not m.startswith("IL (")]
learned = [*checked, *others]  # the asserted rows, then RL from scratch and the kit's own agent
for m in learned:
    verdict = f"asserted >= {margin:+.2f}" if m in checked else "not asserted"
    print(f"{m:30s} SoL/s_max {r[m]:.3f}: {r[m] - r['Random']:+.3f} over Random, "
          f"{r[m] - r['Stay']:+.3f} over Stay ({verdict})")
for m in checked:
    assert r[m] >= max(r["Random"], r["Stay"]) + margin, \
        f"{m} is not {margin} above Random and Stay"
assert r["Oracle"] >= max(r.values()), "the oracle must be on top"
best_il = PAPER_ROWS["IL+RL (RGB+Segm.)"]["SoL"]
for o in orderings:
    print(f"{o.verdict.upper():6s} {o.name}")
    for p in o.pairs:
        paper = ""
        if p.better in PAPER_ROWS and p.worse in PAPER_ROWS:
            gap = (PAPER_ROWS[p.better]["SoL"] - PAPER_ROWS[p.worse]["SoL"]) / best_il
            paper = f"; paper {gap:+.4f} in units of its best row's SoL"
        print(f"       {p}{paper}")
    assert o.verdict == ("broken" if any(p.high < 0 for p in o.pairs) else
                         "holds" if all(p.low > 0 for p in o.pairs) else "tie")
seg = compare(results, "IL (RGB+oracle Segm.)", "IL (RGB+Segm.)")
print(f"exact instead of learned segmentation: {seg}")

# %% [markdown]
# On the paper preset the kit sets itself targets beyond those checks: IL (RGB+Segm.) at least 0.85,
# IL+RL at least 0.88 with a gain over IL of +0.02 whose paired interval lies above 0, RL from
# scratch 0.05 above Random, IL+RL's NoS at most 1.5 times the oracle's, and the paper's orderings
# holding by their intervals. They are printed, not asserted: a missed target is reported with the
# study that explains it (docs/results.md, "Results table, paper preset"), never hidden by a softer check.

# %%
if config.name == "paper":
    for target, reached, ok in paper_targets(results):
        print(f"{'reached' if ok else 'MISSED ':8s} {target:48s} {reached}")

# %% [markdown]
# ## Takeaway

# %%
climb = compare(results, best_learned, "Look around + climb")
display(Markdown(
    f"On these {len(starts['test'])} test starts in {len(test_worlds)} rooms, doing nothing (Stay) "
    f"reaches {r['Stay']:.3f} of s_max and chance (Random) {r['Random']:.3f}. Turning on the spot "
    f"and keeping the best view (Look around, no learning) reaches {r['Look around']:.3f}, and "
    f"also climbing toward better views {r['Look around + climb']:.3f}. The best learned row, "
    f"{best_learned}, reaches {r[best_learned]:.3f}: "
    f"{around[best_learned].verdict} against Look around ({around[best_learned].diff:+.3f}) and "
    f"{climb.verdict} against Look around + climb ({climb.diff:+.3f}). Knowing the score table "
    f"(privileged) gives {r['Best within one move (privileged)']:.3f} within one move and "
    f"{r['Nearest band (privileged)']:.3f} at the nearest band viewpoint. Checkpoints were chosen "
    "on the train rooms' selection starts; the protocol's choices for this preset are set out in "
    "notebooks 03 and 04."))

# %% [markdown]
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/06_results_table.py`.
#
# **1.** Evaluate with `overrides = ["meteor=false"]` (no Java needed): which columns of the table
# does it leave out?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # a set of column names
check("06.1", answer)

# %% [markdown]
# **2.** The failure above: which of the best learned row's test episodes ends lowest relative to
# $s_{max}$? Explain, from its instructions and its first and last captions, what went wrong.

# %%
answer = None  # an index into ep
check("06.2", answer, ep=ep, worlds=worlds[segmentation_of(best_learned, config)])

# %% [markdown]
# **3.** Compare the oracle-segmentation row with IL (RGB+Segm.): what is the difference of their
# SoL / s_max, and does its paired interval (above) say the segmenter's errors cost anything?

# %%
answer = None  # a float
check("06.3", answer, results=results)

# %% [markdown]
# **4.** Write Look around yourself from `w.transitions` and `w.score`: `look_around(w, start) ->
# actions` (7 turns right, one turn to the best view seen, STOP). The check compares it with
# `esd_lib.agent.yardsticks.look_around` from every test start and prints its mean SoL / s_max
# beside the table's row.

# %%
answer = None  # a function look_around(w, start)
check("06.4", answer, worlds=test_worlds, starts=starts["test"], results=results)

# %% [markdown]
# **5.** The central question: why do the learned agents lose to Look around? Measure it. At what
# share of the test starts is IL (RGB+Segm.)'s first action one the expert may take
# (`expert_actions`, section "Why imitation loses")? Compute it yourself from `il_ep` and say, with
# the caption-only ceiling above, what the imitator would need to see to do better.

# %%
answer = None  # a float in [0, 1]
check("06.5", answer, episodes=il_ep, worlds=test_worlds, starts=starts["test"])
