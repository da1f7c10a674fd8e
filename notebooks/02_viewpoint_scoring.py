# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 02 · Scoring viewpoints: matching the detections with the caption
#
# room → viewpoints → renders → descriptions and detections → **scores** → demonstrations → policy → episodes → metrics → table
#
# The paper wants the viewpoint that is "good for both the image itself and the semantic
# description": rich in objects, with a caption whose nouns are really there. Let
# $\mathcal{O}(\boldsymbol I) = \{o_1..o_n\}$ be the objects a detector finds in the view and
# $\mathcal{W}(\mathcal{U}(\boldsymbol I)) = \{w_1..w_m\}$ the nouns of its caption. Each pair gets a weight
#
# $$R(o_i, w_j) = k(o_i, w_j)\,\cos\langle o_i, w_j\rangle,$$
#
# with $k = 1$ for captions, and $\mathrm{sim}(\boldsymbol I, \mathcal U(\boldsymbol I))$ is the maximum one-to-one
# matching of the two sets (Hungarian algorithm) "normalized to [0, 1]". The score adds richness:
#
# $$\mathrm{score}(\boldsymbol I) = \mathrm{sim}(\boldsymbol I, \mathcal{U}(\boldsymbol I)) + \lambda \frac{|\mathcal{O}(\boldsymbol I)|}{N}.$$
#
# The paper leaves open how sim is normalised, what one "object" is (a class, or each word of its
# label), whether walls, floors, doors and windows count, and the values of $\lambda$ and $N$.
# This notebook writes the score out, then **measures every reading** on the val/test rooms and
# shows why the kit's defaults are what they are.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
room_index = 1         # which val/test room of the preset to look at closely

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display
from scipy.optimize import linear_sum_assignment

from esd_lib.app.plots import (
    best_per_position,
    clipped_scale,
    draw_matching,
    plot_room_map,
    use_style,
    wrap,
)
from esd_lib.app.tables import Table
from esd_lib.config import load_config
from esd_lib.evaluation.perception import (
    MIN_VISIBLE_PIXELS,
    RICHNESS_LED,
    candidate_readings,
    reading_figures,
    truths_of,
    write_perception,
)
from esd_lib.pipeline import load_worlds, run_folder
from esd_lib.renders.views import load_views
from esd_lib.scoring import vectors
from esd_lib.scoring.matching import match, noun_terms, object_terms, resolved_n, viewpoint_score
from esd_lib.scoring.scored_views import rescore

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
V = vectors.load_default()
worlds = load_worlds(config, "valtest")
print(f"score setting of this run: {config.score}")
print(f"{len(worlds)} val/test rooms; word vectors: {len(V.index_to_key)} words x {V.vector_size} "
      f"(GloVe 6B); N = {resolved_n(config.score)}")

# %% [markdown]
# ## Word vectors bridge the two vocabularies
#
# The detector says *Sofa*, the captioner says *couch*: only the cosine of their GloVe vectors
# connects them. A two-word term is one object: its vector is the mean of its words' unit
# vectors, so *floor lamp* is close to *lamp*, and the room's *floor* is not an object noun at all
# (it is structural, below).

# %%
pairs = [("sofa", "couch"), ("television", "tv"), ("fridge", "refrigerator"), ("desk", "table"),
         ("coffee table", "table"), ("floor lamp", "lamp"), ("floor lamp", "sofa"),
         ("desk", "banana")]
for a, b in pairs:
    print(f"cos({a:>12s}, {b:<12s}) = {vectors.cosine(V, a, b):.3f}")
assert vectors.cosine(V, "floor lamp", "lamp") > vectors.cosine(V, "floor lamp", "sofa")

# %% [markdown]
# ## The score, written out
#
# Here is the whole score in a few lines, with the kit's default reading: sim is the matched
# total divided by the number of caption nouns $m$ (the share of the caption that the detector
# confirms), each detected class is one term, and $N$ is the number of classes the detector can
# report. The library's `viewpoint_score` must agree with it.

# %%
def sim_by_nouns(objects, nouns):
    """Maximum one-to-one matching of R = max(cos, 0) over the m caption nouns."""
    if not objects or not nouns:
        return 0.0
    R = np.array([[max(vectors.cosine(V, o, w), 0.0) for w in nouns] for o in objects])
    rows, cols = linear_sum_assignment(R, maximize=True)
    return float(R[rows, cols].sum() / len(nouns))


def score_of(objects, nouns, lam, N):
    return sim_by_nouns(objects, nouns) + lam * len(set(objects)) / N


# the window is structural
objects = object_terms(["Sofa", "Television", "CoffeeTable", "Window"], config.score)
nouns = noun_terms("a living room with a couch and a tv next to a window", config.score)
N = resolved_n(config.score)
mine = score_of(objects, nouns, config.score.lam, N)
kit = viewpoint_score(objects, nouns, V, config.score)
print(f"O(I) = {objects}\nW(U(I)) = {nouns}")
print(f"sim = (cos(sofa, couch) + cos(television, tv)) / 2 = "
      f"({vectors.cosine(V, 'sofa', 'couch'):.3f} + "
      f"{vectors.cosine(V, 'television', 'tv'):.3f}) / 2 = {kit.sim:.3f}")
print(f"score = {kit.sim:.3f} + {config.score.lam:g} * {len(objects)} / {N} = {kit.score:.3f} "
      f"(this notebook: {mine:.3f})")
assert abs(mine - kit.score) < 1e-6

# %% [markdown]
# ## One view, step by step
#
# The best viewpoint of a val/test room: its detections (with the simulated detector's misses and
# confusions), its caption, and the matching drawn as a bipartite graph (grey: every cosine; red:
# the maximum one-to-one matching).

# %%
world = worlds[min(room_index, len(worlds) - 1)]
views = load_views(world.room_id, config.render)
best = world.best
objs, nouns = world.scores.terms_of(best)
m = match(objs, nouns, V, normalise=config.score.normalise)
fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [1, 1.6]})
a0.imshow(views.rgb[best])
a0.axis("off")
a0.set_title(f"{world.room_id}, best viewpoint v{best}")
for d in world.scores.detections[best]:
    x0, y0, x1, y1 = d.box
    a0.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0,
                               fill=False, ec="yellow", lw=1))
draw_matching(m, ax=a1)
fig.tight_layout()
print("caption U(I):", world.scores.captions[best])
print(f"sim = {world.scores.sim[best]:.3f}, richness = {world.scores.richness[best]:.3f}, "
      f"score = {world.scores.score[best]:.3f} = s_max")

# %% [markdown]
# ## Every reading, measured
#
# For each reading of the score, on this run's **train rooms** (where a reading is chosen; the
# val/test rooms are never looked at for it), from the renderer's ground truth
# (not the detector): **(a)** the share of the target band $[0.95\,s_{max}, s_{max}]$ whose caption
# nouns all name objects really visible in the view (at least `MIN_VISIBLE_PIXELS` pixels of a
# class the noun can name; a caption with no object noun does not count), **(b)** the band's mean
# number of visible objects against the room's median, **(c)** the share of viewpoints that see
# no object and their mean score, **(d)** what an agent that stops at once (Stay) and the Random
# baseline reach from the train rooms' held-out selection starts, as a fraction of $s_{max}$. Only
# the matching is recomputed: the captions and detections come from the cache.

# %%
train_worlds = load_worlds(config, "train")
truths = truths_of(train_worlds, lambda r: load_views(r, config.render))
readings = candidate_readings(config.score)
figures = {name: reading_figures(train_worlds, truths, reading)
           for name, reading in readings.items()}
cols = [("band_grounded_fraction", "(a) grounded", ".2f"),
        ("band_mean_visible_objects", "(b) band objects", ".2f"),
        ("room_median_visible_objects", "room median objects", ".2f"),
        ("rooms_with_band_above_median", "rooms above median", "d"),
        ("band_size", "band size", ".1f"),
        ("no_object_share", "(c) no object", ".1%"), ("stay_sol_over_smax", "(d) Stay", ".3f"),
        ("random_sol_over_smax", "(d) Random", ".3f")]
display(Table(["reading"] + [label for _, label, _ in cols],
              [[name] + [f"{f[k]:{fmt}}" for k, _, fmt in cols] for name, f in figures.items()],
              align="l" + "r" * len(cols)))
default = figures["default"]
print(f"visible = at least {MIN_VISIBLE_PIXELS} pixels of the {config.render.size} x "
      f"{config.render.size} view")
assert default["band_grounded_fraction"] >= 0.85, default
if config.describer == "captioner":  # the default reading was chosen for captions (see above)
    assert default["rooms_with_band_above_median"] == len(train_worlds), default
else:
    # dense captions (k = IoU * C) and paragraphs score views differently: notebook 08 compares
    # the tasks
    print(f"describer={config.describer}: the band sees more objects than the room's median in "
          f"{default['rooms_with_band_above_median']} of {len(train_worlds)} rooms "
          f"(checked for the captioner only)")
path = write_perception(run_dir, "score", {
    "reading": dataclasses.asdict(config.score), "rooms": "train", **default,
    "candidates": [{"name": n, **dataclasses.asdict(readings[n]), **f}
                   for n, f in figures.items()]})
print(f"wrote the score section of {path}")

# %% [markdown]
# ## The band of a richness-led reading and of the default
#
# A reading that divides sim by $\max(n, m)$, counts label words as terms and weighs richness by
# $\lambda = 5$, against the default: the best views of the same room under each. Under the
# richness-led reading a caption naming two of twelve objects has sim 2/12, so the band is decided
# by richness almost alone; dividing by the caption's nouns asks for captions that are right.

# %%
fig_rows = []
for name, reading in (("richness-led", readings[RICHNESS_LED]), ("default", config.score)):
    s = rescore(world.scores, reading)["score"]
    top = np.argsort(-s, kind="stable")[:5]
    fig_rows.append((name, top, s))
fig, axes = plt.subplots(2, 5, figsize=(8.5, 5.2))  # a notebook column wide: titles stay at 8 pt
for row, (name, top, s) in enumerate(fig_rows):
    for ax, v in zip(axes[row], top):
        ax.imshow(views.rgb[v])
        ax.axis("off")
        # |O(I)|, the detections the richness term counts
        detected = round(float(world.scores.richness[v]) * N)
        ax.set_title(f"{name}: {s[v] / s.max():.2f} s_max, |O| = {detected}\n"
                     + wrap(str(world.scores.captions[v]), 22), fontsize=8)
fig.tight_layout(h_pad=1.5)  # room for the four-line titles between the rows

# %% [markdown]
# ## Score heatmaps over the rooms
#
# Each grid cell shows the best score over its 8 headings, **relative to its room's $s_{max}$**;
# the star is the best viewpoint $(x^*, z^*, \phi^*)$ with its heading. Most cells are close to 1,
# so the colour scale is clipped to the range the cells take (the same for all rooms; cells below
# its bottom take its lowest colour), which shows where in a room the good headings are.

# %%
best_rel = [best_per_position(w.score) / w.s_max for w in worlds]
lo, hi = clipped_scale(best_rel)
ncols = 2  # two maps a row: the figure fits a notebook column (about 850 px) at 8-pt text
nrows = -(-len(worlds) // ncols)
fig, axes = plt.subplots(nrows, ncols, figsize=(8.5, 4.1 * nrows), squeeze=False)
for ax in axes.flat[len(worlds):]:
    ax.axis("off")
for ax, w, rel in zip(axes.flat, worlds, best_rel):
    plot_room_map(w.room, ax=ax, values=rel, vmin=lo, vmax=hi, best=w.viewpoint(w.best),
                  label_objects=False, colorbar_label="best heading's score / s_max", extend="min",
                  legend=ax is axes[0, 0])
fig.tight_layout()
share = np.concatenate(best_rel)
turn_share, turn_band = float((share >= 0.9).mean()), float((share >= 0.95).mean())
per_room = ", ".join(f"{w.room_id} {(r >= 0.9).mean():.0%}" for w, r in zip(worlds, best_rel))
display(Markdown(
    f"**Turning on the spot is nearly enough.** At {turn_share:.0%} of the val/test rooms' "
    f"positions ({per_room}) one of the 8 headings scores at least 0.9 s_max, and at "
    f"{turn_band:.0%} one is in the target band [0.95 s_max, s_max]: an agent that only turns "
    f"and keeps its best view (Look around, notebook 06) reaches 0.9 s_max from most starts, "
    f"and walking is needed for the last tenth, to the band, most of all from the darker cells."))
assert 0 < turn_share <= 1

# %% [markdown]
# ## Score distribution over the run's rooms
#
# Per category: $s_{max}$, the share of viewpoints in the target band (the demonstrations'
# targets) and the median score relative to $s_{max}$. For the band to be a target worth walking
# to, it must be a small part of the room and the typical view well below the best; the cell
# checks each category's mean band under 20 % of the viewpoints and its median view under
# 0.9 $s_{max}$, and says which category comes closest.

# %%
from collections import defaultdict

by_cat = defaultdict(list)
for w in train_worlds + worlds:
    by_cat[w.room.category].append((w.s_max, len(w.targets()) / w.num_viewpoints,
                                    float(np.median(w.score)) / w.s_max))
by_cat = {cat: np.array(vals) for cat, vals in by_cat.items()}
display(Table(["category", "rooms", "s_max mean", "s_max min", "s_max max", "band share",
               "median / s_max"],
              [[cat, len(a), a[:, 0].mean(), a[:, 0].min(), a[:, 0].max(), f"{a[:, 1].mean():.1%}",
                f"{a[:, 2].mean():.2f}"] for cat, a in by_cat.items()], align="lrrrrrr"))
band_share = {cat: float(a[:, 1].mean()) for cat, a in by_cat.items()}
widest = max(band_share, key=band_share.get)
display(Markdown(
    f"The band holds {min(band_share.values()):.1%} to {band_share[widest]:.1%} of a category's "
    f"viewpoints on average; it is widest in the {widest} rooms, with {band_share[widest] * 8:.2f} "
    f"band views per position (of its 8 headings) on average."))
for cat, a in by_cat.items():
    assert a[:, 1].mean() < 0.2, f"{cat}: the target band holds too many viewpoints"
    assert a[:, 2].mean() < 0.9, f"{cat}: the median viewpoint is nearly as good as the best"

# %% [markdown]
# ## The score's spatial structure: what walking can gain
#
# Where the good views lie decides which agent can find them. Within a room, in units of its
# $s_{max}$, a view's score splits into its position's mean over the 8 headings and the deviation of
# its heading from that mean, and the variance splits the same way:
#
# $$\operatorname{Var}[s] = \underbrace{\mathbb E_p\big[\operatorname{Var}_h\, s(p, h)\big]}_{\text{between the headings of a position}}
#   + \underbrace{\operatorname{Var}_p\big[\mathbb E_h\, s(p, h)\big]}_{\text{between positions}}$$
#
# The first part is what turning on the spot explores, the second what walking does. Beside it,
# the correlation of a view's score with its neighbour's after one action (the transition table's
# own moves and turns, `esd_lib.agent.lookahead.neighbour_correlations`) says how much the views the
# agent has seen tell it about the views one step away.

# %%
from esd_lib.agent.lookahead import neighbour_correlations
from esd_lib.agent.navigation import nav_graph


def variance_split(world) -> tuple[float, float, float]:
    """(total, between headings, between positions) variance of the score / s_max of ``world``."""
    rel = world.score.reshape(-1, 8) / world.s_max  # (positions, headings)
    return float(rel.var()), float(rel.var(axis=1).mean()), float(rel.mean(axis=1).var())


splits = np.array([variance_split(w) for w in train_worlds + worlds])
assert np.allclose(splits[:, 0], splits[:, 1] + splits[:, 2])  # exact, room by room
heading_share = float(splits[:, 1].sum() / splits[:, 0].sum())
correlations = {"train rooms": neighbour_correlations(train_worlds),
                "val/test rooms": neighbour_correlations(worlds)}


def one_move_gain(world) -> np.ndarray:
    """Per position: the best view one move away minus the best of its own 8 headings (s_max)."""
    best = world.score.reshape(-1, 8).max(1) / world.s_max
    near = nav_graph(world.room).distances == 1
    return np.where(near, best[None, :], -np.inf).max(1) - best


gain = np.concatenate([one_move_gain(w) for w in worlds])
gain = gain[np.isfinite(gain)]
shown = ("move forward", "move right", "move back", "turn 45", "turn 90", "turn 180",
         "forward, turn 45")
fig, ax = plt.subplots(figsize=(8.5, 3.2))
for k, (name, corr) in enumerate(correlations.items()):
    ax.bar(np.arange(len(shown)) + 0.4 * k - 0.2, [corr[a] for a in shown], width=0.4, label=name)
ax.set_xticks(range(len(shown)), shown, fontsize=8)
ax.axhline(0, color="k", lw=0.6)
ax.set_ylabel("corr(score here, score after)")
ax.set_title("How much a seen view tells about the views one action away")
ax.legend(fontsize=8)
fig.tight_layout()
forward = correlations["val/test rooms"]["move forward"]
turn90 = correlations["val/test rooms"]["turn 90"]
display(Markdown(
    f"**{heading_share:.0%} of the score's variance lies between the headings of one position**, "
    f"{1 - heading_share:.0%} between positions. A view and the view one step forward on the same "
    f"heading correlate by {forward:.2f} on the val/test rooms, a 90° turn by {turn90:.2f}: the "
    "field is smooth along positions and rough along headings. So turning (Look around) finds most "
    "of what there is, and what the agent saw while turning predicts the views one step away. "
    f"Walking adds the rest: a best view one move away beats the best of the position's own 8 "
    f"headings at {(gain > 0).mean():.0%} of the positions, by {gain[gain > 0].mean():.3f} s_max "
    "on average there. An agent that looks around and then probes the neighbours its seen headings "
    "predict best (the table's *Look around, then probe*, notebook 06) uses exactly this; an agent "
    "that must learn it from one view at a time (notebook 04) has to discover it."))
# turning explores most of the variance; a move keeps the view, a turn changes it
assert heading_share > 0.5 and forward > turn90

# %% [markdown]
# ## What $\lambda$ weighs
#
# The two terms do not span the same range: sim runs from 0 to 1, while the richness term
# $|\mathcal O(\boldsymbol I)| / N$ is bounded by how many of the $N$ detectable classes one view
# can hold. Measured on every viewpoint of the run's rooms:

# %%
all_sim = np.concatenate([w.scores.sim for w in train_worlds + worlds])
all_rich = np.concatenate([w.scores.richness for w in train_worlds + worlds])
lam = config.score.lam
print(f"sim: median {np.median(all_sim):.3f}, max {all_sim.max():.3f}; "
      f"richness |O|/N: median {np.median(all_rich):.3f}, max {all_rich.max():.3f} "
      f"(at most {round(all_rich.max() * N)} of N = {N} classes in one view)")
print(f"with lambda = {lam:g}: a view's richness bonus is at most {lam * all_rich.max():.3f}, "
      f"{lam * all_rich.max() / max(all_sim.max(), 1e-9):.0%} of sim's largest value, so sim "
      f"(a right caption) decides first and richness ranks the views whose captions are right")
assert all_sim.max() <= 1 + 1e-9 and lam * all_rich.max() < all_sim.max()

# %% [markdown]
# ## Takeaway
#
# The score is a matching plus a richness bonus, and the paper's formula leaves its readings open.
# Measured, dividing the matched total by the caption's nouns (with one term per class, walls and
# doors left out on both sides, and the $\lambda$ measured above) puts only views with right
# captions and many visible objects in the target band; the table above is the evidence, and `perception.json` in
# the run folder keeps it.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/02_viewpoint_scoring.py`.
#
# **1.** Weigh richness five times (`score.lam=5`): rescore the val/test rooms' cached captions and
# detections with `rescore(w.scores, dataclasses.replace(config.score, lam=5))` and give the mean
# band size. How do the band's objects change, and what would it do to Stay's SoL / s_max?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

# a float: mean number of viewpoints in [0.95 s_max, s_max] per val/test room with lam=5
answer = None
check("02.1", answer, worlds=worlds, score=config.score)

# %% [markdown]
# **2.** Count doors and windows (`score.structural=openings`): which of the labels Sofa, Window,
# Door, Wall become object terms (`object_terms`), and why do viewpoints that see no furniture now
# score above zero?

# %%
answer = None  # a list of terms
check("02.2", answer, score=config.score)

# %% [markdown]
# **3.** Change `room_index` and find a band viewpoint whose caption names something that is not
# visible (`is_grounded` from `esd_lib.evaluation.perception`); answer `"none"` if every band
# caption of the room is right. What did the detector see there?

# %%
answer = None  # a viewpoint index of world, or "none"
check("02.3", answer, world=world, class_ids=views.class_ids, score=config.score)

# %% [markdown]
# **4.** Write the score of a cached viewpoint yourself, `score_of(world, v, score)`: the matching
# over `world.scores.terms_of(v)` plus $\lambda |\mathcal O(\boldsymbol I)| / N$. The check compares
# it with the run's `world.scores.score` on 16 viewpoints.

# %%
answer = None  # a function score_of(world, v, score)
check("02.4", answer, world=world, score=config.score)
