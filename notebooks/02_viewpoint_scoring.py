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
# The paper scores an image $\bm I$ by how well its description agrees with the objects a detector
# finds in it. Let $\mathcal{O}(\bm I) = \{o_1..o_n\}$ be the words of the detected object labels
# (CoffeeTable → coffee, table) and $\mathcal{W}(\mathcal{U}(\bm I)) = \{w_1..w_m\}$ the nouns of the
# caption. With word vectors, each pair has a weight
#
# $$R(o_i, w_j) = k(o_i, w_j)\,\cos\langle o_i, w_j\rangle,$$
#
# $k = 1$ for captions ($k = \mathrm{IoU}(\text{box}(o), \text{box}(w))\cdot C(w)$ for dense captions),
# and $\mathrm{sim}(\bm I, \mathcal U(\bm I))$ is the maximum one-to-one matching (Hungarian algorithm),
# normalised to $[0, 1]$. The score adds a richness term:
#
# $$\mathrm{score}(\bm I) = \mathrm{sim}(\bm I, \mathcal{U}(\bm I)) + \lambda \frac{|\mathcal{O}(\bm I)|}{N}.$$
#
# The paper does not give the normalisation, $\lambda$ or $N$. The kit divides the matched total by
# $\max(n, m)$ (so unmatched objects *and* unmatched nouns both lower sim, it is symmetric, and 1
# exactly for identical sets), takes $N$ = the number of object words the detector can report, and
# $\lambda = 5$ (with $\lambda = 1$ the best viewpoint is a close-up of one object its caption names exactly; the table below shows why); this notebook shows what these choices do.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"

# %%
import dataclasses

import matplotlib.pyplot as plt
import numpy as np

from esd_lib.app.plots import best_per_position, draw_matching, plot_room_map, show_views
from esd_lib.captions.words import caption_noun_words
from esd_lib.config import load_config
from esd_lib.pipeline import make_describer, run_folder
from esd_lib.renders.views import load_views
from esd_lib.scoring import vectors
from esd_lib.scoring.detector import object_words
from esd_lib.scoring.matching import match, match_similarity, resolved_n
from esd_lib.scoring.scored_views import build_scores, load_scores, score_views
from esd_lib.sim import load_room

config = load_config(preset, overrides)
spec = config.render
run_dir = run_folder(run_dir)
v = vectors.load_default()
describer = make_describer(config)
print(f"word vectors: {len(v.index_to_key)} words x {v.vector_size} (GloVe 6B); N = {resolved_n(config.score)} object words")

# %% [markdown]
# ## Word vectors bridge the two vocabularies
#
# The detector says *Sofa*, the captioner says *couch*. Only the cosine of their GloVe vectors
# connects them.

# %%
pairs = [("sofa", "couch"), ("television", "tv"), ("fridge", "refrigerator"), ("dining", "kitchen"),
         ("desk", "table"), ("toilet", "bathtub"), ("sofa", "wall"), ("desk", "banana")]
for a, b in pairs:
    print(f"cos({a:>10s}, {b:<12s}) = {vectors.cosine(v, a, b):.3f}")
cases = {
    "a living room with a couch and a tv": None,
    "a couch in a living room": None,
    "a white wall": None,
    "a kitchen with a refrigerator": None,
}
for caption in cases:
    cases[caption] = match_similarity(["sofa", "television"], caption_noun_words(caption), v)
    print(f"sim(O = [sofa, television], {caption!r:40s}) = {cases[caption]:.3f}")
assert cases["a living room with a couch and a tv"] > 2 * cases["a white wall"]

# %% [markdown]
# ## One view, step by step
#
# Detections (with the detector's misses and confusions), the caption, its nouns, and the
# matching drawn as a bipartite graph: every grey edge is a cosine, the red ones are the
# maximum one-to-one matching.

# %%
room_ids = config.all_rooms()
build_scores(room_ids, describer, spec, config.detector, config.score)
room_id = config.rooms("valtest")[1]
scores = load_scores(room_id, describer, spec, config.detector, config.score)
views = load_views(room_id, spec)
room = load_room(room_id)
v_best = scores.best
dets = scores.detections[v_best]
print("caption U(I):", scores.captions[v_best])
print("detections  :", [(d.label, round(d.confidence, 2)) for d in dets])
m = match(object_words(dets), caption_noun_words(scores.captions[v_best]), v)
fig, (a0, a1) = plt.subplots(1, 2, figsize=(10, 3.5), gridspec_kw={"width_ratios": [1, 1.6]})
a0.imshow(views.rgb[v_best])
a0.axis("off")
a0.set_title(f"{room_id} best view v{v_best}")
for d in dets:
    x0, y0, x1, y1 = d.box
    a0.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, ec="yellow", lw=1))
draw_matching(m, ax=a1)
print(f"sim = {scores.sim[v_best]:.3f}, richness = lambda |O|/N = {scores.richness[v_best]:.3f}, score = {scores.score[v_best]:.3f}")

# %% [markdown]
# ## Score heatmaps over the room
#
# Each grid cell shows the best score over its 8 headings; the star is the best viewpoint
# $(x^*, z^*, \phi^*)$ with its heading. High scores sit where the camera faces the room's furniture.

# %%
test_rooms = config.rooms("valtest")
fig, axes = plt.subplots(1, len(test_rooms), figsize=(5 * len(test_rooms), 5), squeeze=False)
for ax, rid in zip(axes[0], test_rooms):
    s = load_scores(rid, describer, spec, config.detector, config.score)
    r = load_room(rid)
    plot_room_map(r, ax=ax, values=best_per_position(s.score), best=r.all_viewpoints()[s.best],
                  label_objects=False, colorbar_label="best score over headings")
fig.tight_layout()

# %% [markdown]
# ## Best and worst views
#
# The best views of a room name its furniture; the worst are walls, corners and doors, where the
# caption has nothing the detector can confirm.

# %%
order = np.argsort(-scores.score, kind="stable")
pick = np.concatenate([order[:5], order[-5:]])
show_views(views.rgb[pick], titles=[f"{scores.score[i]:.2f}: {scores.captions[i][:22]}" for i in pick], ncols=5, size=2.6);
for i in pick:
    print(f"{scores.score[i]:.3f}  U: {str(scores.captions[i])!r:48s} O: {scores.object_words[i]}")

# %% [markdown]
# ## When caption and detection disagree
#
# Views with many detected objects but a low sim (the captioner missed or mis-named them), and views
# whose caption names objects the detector did not confirm.

# %%
n_obj = np.array([len(o.split()) for o in scores.object_words])
rich_but_poor = np.nonzero((n_obj >= 4) & (scores.sim < np.quantile(scores.sim, 0.25)))[0][:5]
named_not_seen = [i for i in range(len(scores.score))
                  if scores.noun_words[i] and not scores.object_words[i] and "wall" not in scores.noun_words[i]][:5]
pick = np.array(list(rich_but_poor) + list(named_not_seen), dtype=int)
if len(pick):
    show_views(views.rgb[pick], titles=[scores.captions[i][:26] for i in pick], ncols=5, size=2.6);
for i in pick:
    print(f"sim {scores.sim[i]:.2f}  U: {str(scores.captions[i])!r:48s} O: {scores.object_words[i] or '(nothing detected)'}")

# %% [markdown]
# ## The effect of lambda and of the normalisation
#
# Re-scoring the same room with other settings (from the cached renders): how s_max, the best
# viewpoint and the size of the target band $[0.95\, s_{max}, s_{max}]$ change. "min" divides by
# $\min(n, m)$ and rewards any single good match; "max" also penalises everything left unmatched;
# larger $\lambda$ pulls the best view towards object-rich views.

# %%
rows = []
for lam in (0.0, 1.0, 3.0, 5.0):
    for norm in ("max", "mean", "min"):
        arrays = score_views(views, describer, config.detector, dataclasses.replace(config.score, lam=lam, normalise=norm))
        s = arrays["score"]
        rows.append((lam, norm, s.max(), int(np.argmax(s)), float((s >= 0.95 * s.max()).mean()),
                     float(np.mean([len(o.split()) for o in arrays["object_words"][s >= 0.95 * s.max()]]))))
print(f"{'lambda':>6s} {'norm':>5s} {'s_max':>6s} {'best':>5s} {'band share':>10s} {'objects in band':>15s}")
for lam, norm, smax, best, share, objs in rows:
    print(f"{lam:6.1f} {norm:>5s} {smax:6.3f} {best:5d} {share:10.3%} {objs:15.2f}")

# %% [markdown]
# ## Score distribution over the preset
#
# Per category: s_max of each room and the share of viewpoints within $0.95\,s_{max}$ (the
# demonstrations' target candidates).

# %%
from collections import defaultdict

by_cat = defaultdict(list)
all_scores = []
for rid in room_ids:
    s = load_scores(rid, describer, spec, config.detector, config.score)
    all_scores.append(s.score)
    by_cat[load_room(rid).category].append((s.s_max, len(s.targets()) / len(s.score), float(np.median(s.score))))
for cat, vals in by_cat.items():
    a = np.array(vals)
    print(f"{cat:12s} rooms {len(a):3d}  s_max {a[:, 0].mean():.3f} (min {a[:, 0].min():.3f}, max {a[:, 0].max():.3f})  "
          f"share within 0.95 s_max {a[:, 1].mean():.2%}  median score {a[:, 2].mean():.3f}")
plt.figure(figsize=(5, 3))
plt.hist(np.concatenate(all_scores), bins=50)
plt.xlabel("score(I)")
plt.ylabel("viewpoints");
for cat, vals in by_cat.items():  # the score must single out a few viewpoints per room
    a = np.array(vals)
    assert a[:, 0].mean() > 1.25 * a[:, 2].mean(), f"{cat}: s_max is not well above the median viewpoint"
    assert a[:, 1].mean() < 0.2, f"{cat}: the target band holds too many viewpoints"
