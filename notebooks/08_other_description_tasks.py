# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 08 · The paper's other description tasks: dense captioning and image paragraphing
#
# room → viewpoints → renders → **descriptions** and detections → **scores** → demonstrations → policy → episodes → **metrics**
#
# The paper's description operator $\mathcal{U}(\boldsymbol I)$ "can be easily implemented by existing work,
# such as *Image Captioning*, *Dense Captioning*, *Image Paragraphing*" (Problem Formulation). The
# rest of the series uses a captioner; this notebook runs the other two, each a model the kit
# trains on the **train rooms only** (weights in `data/dense_captioner/` and `data/paragraph/`,
# with the command that made them in the `REPORT.md` beside each):
#
# - **dense captioner** (`describer=dense`, DenseCap-style): boxes, a short phrase and a confidence
#   $C(w)$ per region — a CNN with an 8 × 8 grid box head, RoI features, an LSTM phrase decoder;
# - **paragraph describer** (`describer=paragraph`, Krause et al. style): a sentence RNN that emits
#   a topic vector per sentence and when to stop, and a word LSTM that writes each sentence.
#
# The whole pipeline runs with either: `python -m esd_lib reproduce --preset quick --set describer=dense`
# writes its results to `runs/quick-dense/` (scores, demonstrations, IL, RL, evaluation; every cache
# is keyed by the describer's weights). Here: (1) what changes in the score, (2) what each describer
# says, good and bad, with its own measure, (3) the score and the baselines under each describer,
# computed now on the val/test rooms, and (4) the three tasks' full quick-preset tables side by side,
# read from the committed result files of those runs (the full series per describer takes too long
# for CI).

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
stride = 10  # every n-th viewpoint of the val/test rooms for the describers' own measures

# %%
import dataclasses
import inspect
import json
from collections import Counter

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from esd_lib.agent.episodes import run_episodes
from esd_lib.annotations.references import references_for_views
from esd_lib.annotations.regions import join_sentences, room_targets, target_corpus
from esd_lib.app.plots import draw_regions, use_style, wrap
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.describers.interface import Description, Region
from esd_lib.describers.registry import describer_by_name
from esd_lib.evaluation.caption_metrics import ALL_METRICS, caption_metrics_many
from esd_lib.evaluation.dense_metrics import dense_ap, text_match, whole_view_baseline
from esd_lib.evaluation.table import baseline_runs, evaluate_runs, evaluation_starts
from esd_lib.lexicon import caption_nouns
from esd_lib.perception.detector import Detection
from esd_lib.pipeline import load_worlds, run_folder
from esd_lib.renders.views import load_spec_room, load_views
from esd_lib.scoring import vectors
from esd_lib.scoring.matching import box_iou, dense_weights, noun_terms
from esd_lib.scoring.scored_views import rescore, score_description
from esd_lib.sim import CLASS_ID

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)
metrics = ALL_METRICS if config.meteor else tuple(m for m in ALL_METRICS if m != "METEOR")
TASKS = ("captioner", "dense", "paragraph")
describers = {name: describer_by_name(name) for name in TASKS}
V = vectors.load_default()
for name, d in describers.items():
    print(f"{name:10s} {d.key}")

# %% [markdown]
# ## 1 · What changes in the score
#
# $$R(o_i, w_j) = k(o_i, w_j)\,\cos\langle o_i, w_j\rangle,\qquad
#   \mathrm{score}(\boldsymbol I) = \mathrm{sim}(\boldsymbol I, \mathcal{U}(\boldsymbol I)) + \lambda\frac{|\mathcal{O}(\boldsymbol I)|}{N}$$
#
# For a caption and for a paragraph $k = 1$: the nouns of the whole text are matched with the
# detected objects, a paragraph simply has more of them. For dense captions every noun $w$ comes
# from a region with a box $BB(w)$ and a confidence $C(w)$, every object $o$ from a detection with a
# box $BB(o)$, and
#
# $$k(o, w) = \mathrm{IoU}(BB(o), BB(w)) \cdot C(w),$$
#
# so a phrase counts only as much as its box lies on the object and the model believes it. The code
# (`esd_lib/scoring/matching.py`), then a hand-checked example: a sofa detected at
# $[0, 10] \times [0, 10]$ px and the region "a sofa" at $[5, 15] \times [0, 10]$ with $C = 0.8$:
# IoU = 50 / 150 = 1/3, $\cos = 1$, so $R = 0.8/3 = 0.267$ and, with one noun, sim = 0.267 (a caption
# "a sofa" gets sim = 1). The richness term $\lambda |\mathcal{O}| / N$ has the same form for every
# task; its weight is $\lambda = 1$ for captions and paragraphs (`config.score`, used in this example
# for both) and $\lambda = 5$ for dense captions (`config.dense_score`: section 3 shows why).

# %%
print(inspect.getsource(dense_weights))
sofa = Detection("Sofa", CLASS_ID["Sofa"], 1, (0.0, 0.0, 10.0, 10.0), 1.0, 100)
region = Region((5.0, 0.0, 15.0, 10.0), "a sofa", 0.8)
k = dense_weights([sofa.box], [region.box], [region.confidence])
dense_terms, _, _ = score_description([sofa], Description("a sofa", [region]), config.score, V)
plain_terms, _, _ = score_description([sofa], Description("a sofa"), config.score, V)
print(f"k = {k[0, 0]:.4f}; sim dense = {dense_terms.sim:.4f}, sim caption = {plain_terms.sim:.4f}; "
      f"richness {dense_terms.richness:.4f} both")
assert (abs(k[0, 0] - 0.8 / 3) < 1e-9 and abs(dense_terms.sim - 0.8 / 3) < 1e-6
        and abs(plain_terms.sim - 1) < 1e-6)
paragraph = "a living room with a sofa. there is a lamp on the left. the wall is white."
print(f"paragraph nouns W(U(I)) = {noun_terms(paragraph, config.score)} "
      f"(k = 1; the wall is structural)")

# %% [markdown]
# ## 2 · What each describer says, measured on its own task
#
# Every `stride`-th view of the val/test rooms (never seen in training), with the targets each task
# is trained on (`esd_lib/annotations/regions.py`, from the renderer's instance segmentation): the view's
# **true regions** (every object instance covering ≥ 1 % of the image, its tight box and 3 reference
# phrases) and **3 reference paragraphs**; the captioner's 5 reference captions for comparison.
#
# **Dense captions: mean AP.** DenseCap's measure: a predicted region is a hit when it overlaps a
# still-unmatched true region by IoU ≥ t and its phrase is good enough; AP is averaged over
# t ∈ {0.3, …, 0.7} and text criteria. DenseCap's text criterion is METEOR ≥ m; the kit's phrases
# come from a closed set of COCO-style names ("a blue couch", "a sofa"), where METEOR on 2–3 words
# mostly measures the article, so the kit uses three exact criteria instead: the box only (**any**,
# DenseCap's m = 0), the phrase names the object (**noun**: what the score reads from it), and the
# phrase is one of the references (**exact**). The trivial baseline calls the whole view a region
# with the most frequent training phrase.
#
# **Paragraphs: BLEU / METEOR / ROUGE_L / CIDEr** against the 3 reference paragraphs; beside it the
# captioner's one sentence and a fixed paragraph (the most frequent training paragraph) against the
# same references.

# %%
rooms = config.rooms("valtest")
corpus = target_corpus(rooms, config.render, stride=stride)
train_corpus = target_corpus(config.rooms("train"), config.render, stride=4 * stride)
captions_refs = []
for rid in rooms:  # the captioner's own references of the same views
    views = load_views(rid, config.render)
    room_refs = references_for_views(views, load_spec_room(rid, config.render), n=5)
    captions_refs.extend(room_refs[v] for r, v in corpus.index if r == rid)
outputs = {name: d.describe(corpus.images) for name, d in describers.items()}
print(f"{len(corpus)} views of {len(rooms)} val/test rooms, "
      f"{sum(len(r) for r in corpus.regions)} true regions")

# %%
common = Counter(r.phrases[0] for regs in train_corpus.regions for r in regs).most_common(1)[0][0]
ap = dense_ap([d.regions for d in outputs["dense"]], corpus.regions)
ap_base = dense_ap(whole_view_baseline(len(corpus), common, config.render.size), corpus.regions)
rows = [f"| {c} | " + " | ".join(f"{v:.3f}" for v in ap["AP"][c].values()) +
        f" | **{ap['per_criterion'][c]:.3f}** | {ap_base['per_criterion'][c]:.3f} |"
        for c in ap["AP"]]
display(Markdown("| text criterion | " + " | ".join(f"IoU {t}" for t in ap["AP"]["any"])
                 + " | mean | baseline |\n" + "|---" * 8 + "|\n" + "\n".join(rows)))
print(f"dense captioner mean AP {ap['mAP']:.3f} ({ap['n_predicted']} regions for "
      f"{ap['n_true']} true ones); whole-view baseline '{common}': {ap_base['mAP']:.3f}")
assert ap["mAP"] > ap_base["mAP"] + 0.05, "the dense captioner must beat the whole-view baseline"
assert ap["per_criterion"]["noun"] > ap_base["per_criterion"]["noun"], \
    "its phrases must name objects"

# %%
keys = [f"{r}/{v}" for r, v in corpus.index]
par_refs = {k: [join_sentences(p) for p in ps] for k, ps in zip(keys, corpus.paragraphs)}
fixed = Counter(join_sentences(ps[0]) for ps in train_corpus.paragraphs).most_common(1)[0][0]
corpora = {
    "paragraph describer vs reference paragraphs":
        (par_refs, {k: d.caption for k, d in zip(keys, outputs["paragraph"])}),
    "captioner vs reference paragraphs":
        (par_refs, {k: d.caption for k, d in zip(keys, outputs["captioner"])}),
    f"fixed paragraph '{fixed}'": (par_refs, {k: fixed for k in keys}),
    "captioner vs reference captions": (dict(zip(keys, captions_refs)),
                                        {k: d.caption for k, d in zip(keys, outputs["captioner"])}),
}
text_scores = caption_metrics_many(corpora, metrics=metrics)
display(Markdown("| describer vs references | " + " | ".join(metrics) + " |\n"
                 + "|---" * (len(metrics) + 1) + "|\n"
                 + "\n".join(f"| {name} | " + " | ".join(f"{s[m]:.3f}" for m in metrics) + " |"
                             for name, s in text_scores.items())))
par = text_scores["paragraph describer vs reference paragraphs"]
for other in list(text_scores)[1:3]:
    assert par["CIDEr"] > text_scores[other]["CIDEr"], \
        f"the paragraph describer must beat {other} on CIDEr"

# %% [markdown]
# ### Good and bad outputs
#
# Dense: views ranked by the F1 of their regions (a predicted region is right when IoU ≥ 0.5 with a
# true region whose phrases share its noun); predicted regions in yellow, the true ones in cyan
# below. Paragraphs: views ranked by the F1 of the paragraph's nouns against the true regions' nouns.


# %%
def region_f1(pred, true):
    """F1 of one view's regions: a prediction is right when IoU >= 0.5 with a still-unmatched true
    region whose reference phrases share a noun with it (greedy, most confident first)."""
    if not pred or not true:
        return float(not pred and not true)
    iou = box_iou([p.box for p in pred], [t.box for t in true])
    free, hits = np.ones(len(true), bool), 0
    for i in np.argsort([-p.confidence for p in pred], kind="stable"):
        ok = [j for j in np.argsort(-iou[i]) if free[j] and iou[i, j] >= 0.5
              and text_match(pred[i].text, true[j].phrases, "noun")]
        if ok:
            free[ok[0]], hits = False, hits + 1
    return 2 * hits / (len(pred) + len(true))


def noun_f1(text, true):
    """F1 of a text's nouns against the nouns of a view's true regions' phrases."""
    said, there = (set(caption_nouns(text)),
                   {n for t in true for p in t.phrases for n in caption_nouns(p)})
    if not said and not there:
        return 1.0
    return 2 * len(said & there) / (len(said) + len(there))


rich = [i for i, regs in enumerate(corpus.regions) if len(regs) >= 2]
f1 = np.array([region_f1(list(outputs["dense"][i].regions), corpus.regions[i]) for i in rich])
order = np.argsort(-f1, kind="stable")
picks = [rich[i] for i in order[:3]] + [rich[i] for i in order[::-1][:3]]
# three views a row, each above its true regions; numbered boxes with their phrases listed below
fig, axes = plt.subplots(4, 3, figsize=(8.5, 14))
for c, i in enumerate(picks):
    tag = "good" if c < 3 else "bad"
    row, col = 2 * (c // 3), c % 3
    draw_regions(axes[row, col], corpus.images[i], outputs["dense"][i].regions,
                 f"{tag}: {corpus.index[i][0]}/{corpus.index[i][1]}, "
                 f"F1 {f1[list(rich).index(i)]:.2f}")
    draw_regions(axes[row + 1, col], corpus.images[i], corpus.regions[i], "true regions",
                 colour="#7fe7ff")
fig.tight_layout()

# %%
pf1 = np.array([noun_f1(outputs["paragraph"][i].caption, corpus.regions[i]) for i in rich])
order = np.argsort(-pf1, kind="stable")
picks = [rich[i] for i in order[:3]] + [rich[i] for i in order[::-1][:3]]
fig, axes = plt.subplots(2, 3, figsize=(8.5, 7.4))  # three a row: 8-pt text in a notebook column
for c, (ax, i) in enumerate(zip(axes.flat, picks)):
    ax.imshow(corpus.images[i], interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{'good' if c < 3 else 'bad'} (noun F1 {pf1[list(rich).index(i)]:.2f})",
                 fontsize=9)
    sentences = [wrap(s.strip(), 40) for s in outputs["paragraph"][i].caption.split(". ")]
    ax.set_xlabel("\n".join(sentences), fontsize=8, loc="left")
fig.tight_layout()
print("a bad paragraph beside one of its references:")
i = picks[-1]
print("  said:", outputs["paragraph"][i].caption,
      "\n  reference:", join_sentences(corpus.paragraphs[i][0]))

# %% [markdown]
# ## 3 · The score and the baselines under each describer (val/test rooms, computed now)
#
# Each describer gives every viewpoint its own score, so each has its own best viewpoint and band.
# Stay, Random and Oracle need no training, so they run here for all three; the region-level
# measure of the dense task is the mean AP of the dense captioner's regions at the views where the
# episodes ended (against those views' true regions): does walking to the best viewpoint give views
# the dense captioner describes better?
#
# **The dense score's reading.** With $k = \mathrm{IoU} \cdot C$ divided by the number of phrases, one
# big, well-boxed object makes sim close to 1 while a rich view of small, partly hidden objects
# scores low, so with $\lambda = 1$ the band holds views of one object. The dense reading is chosen
# like the captioner's, on the train rooms (`benchmarks/bench_score_readings.py --preset quick --set
# describer=dense`, committed as `benchmarks/results/score_readings_quick_dense.jsonl`): a grounded
# band that sees more objects than the room's median in the most rooms. Below, the committed study,
# then both readings' bands on this run's val/test rooms.

# %%
study = [json.loads(line)
         for line in (REPO / "benchmarks" / "results" / "score_readings_quick_dense.jsonl")
         .read_text().splitlines()]
chosen = study[-1]["chosen"]
by_name = {row["reading"]: row for row in study if "reading" in row}
for name_ in dict.fromkeys(("lam=1", "lam=3", "default", chosen)):
    row = by_name[name_]
    print(f"{name_:10s} lambda {row['settings']['lam']:g}: "
          f"grounded {row['band_grounded_fraction']:.3f}, band richer than the median in "
          f"{row['rooms_with_band_above_median']} of {study[-1]['num_rooms']} train rooms, "
          f"{row['band_size']:.1f} band viewpoints per room")
assert by_name[chosen]["settings"]["lam"] == config.dense_score.lam, \
    "the dense reading is the one the study chose"

# %%
def true_regions_at(views_of_rooms):
    """The true regions of (room id, viewpoint) pairs, each room's targets computed once."""
    out, by_room = {}, {}
    for rid, v in views_of_rooms:
        by_room.setdefault(rid, set()).add(v)
    for rid, vs in by_room.items():
        keep = sorted(vs)
        regs, _ = room_targets(load_views(rid, config.render), load_spec_room(rid, config.render),
                               keep=keep)
        out.update({(rid, v): r for v, r in zip(keep, regs)})
    return [out[p] for p in views_of_rooms]


ended_ap, all_runs, dense_bands = {}, [], {}
for name in TASKS:
    worlds = load_worlds(config.replace(describer=name), "valtest", describer=describers[name])
    runs = baseline_runs(worlds, config.seeds[:1],
                         methods=("Stay", "Random", "Look around", "Oracle"))
    all_runs += [dataclasses.replace(r, method=f"{name}|{r.method}") for r in runs]
    if name == "dense":
        per_view = np.array([len(r) for w in worlds for r in w.scores.regions])
        for reading_name, reading in (("lambda = 1, as for captions", config.score),
                                      (f"lambda = {config.dense_score.lam:g}, the dense reading",
                                       config.dense_score)):
            bands = [(w, np.flatnonzero(s >= 0.95 * s.max())) for w in worlds
                     for s in [rescore(w.scores, reading, V)["score"]]]
            at_best = np.array([len(w.scores.regions[v]) for w, band in bands for v in band])
            dense_bands[reading_name] = at_best
            print(f"dense, {reading_name}: {at_best.mean():.2f} regions per band viewpoint against "
                  f"{per_view.mean():.2f} per viewpoint ({np.mean(at_best <= 1):.0%} of the band's "
                  f"views have at most one region)")
        starts = {s: evaluation_starts(worlds, s) for s in ("val", "test")}
        for run in runs:
            ep = run_episodes(run.policy, worlds, starts["test"], greedy=run.greedy, seed=run.seed)
            last = [(worlds[int(ep.world_index[i])], int(ep.trajectory(i)[-1]))
                    for i in range(len(ep))]
            truths = true_regions_at([(w.room_id, v) for w, v in last])
            ended_ap[run.method] = dense_ap([list(w.scores.regions[v]) for w, v in last],
                                            truths)["mAP"]
rows_all = evaluate_runs(all_runs, metrics=metrics)  # one METEOR start for all nine rows
live = {name: {m.split("|")[1]: r for m, r in rows_all.items() if m.startswith(name + "|")}
        for name in TASKS}
cols = ("SoL/s_max", "NoS", "stop_rate", "BLEU-4", "CIDEr")
lines = ["| describer | method | " + " | ".join(cols) + " | region mAP at the end |",
         "|---" * (len(cols) + 3) + "|"]
for name, rows in live.items():
    for method in ("Stay", "Random", "Look around", "Oracle"):
        extra = f"{ended_ap[method]:.3f}" if name == "dense" else ""
        lines.append(f"| {name} | {method} | " + " | ".join(f"{rows[method][c]:.3f}" for c in cols)
                     + f" | {extra} |")
display(Markdown("\n".join(lines)))
for name, rows in live.items():
    assert (rows["Oracle"]["SoL/s_max"]
            >= max(rows["Stay"]["SoL/s_max"], rows["Random"]["SoL/s_max"])), name
    assert rows["Oracle"]["SoL/s_max"] > 0.99, f"{name}: the oracle reaches the best viewpoint"

# %% [markdown]
# ## 4 · The three tasks side by side: the full quick-preset series of each
#
# The table notebook 06 writes, for each describer, from `python -m esd_lib reproduce --preset quick`
# with `--set describer=dense` or `paragraph`: SoL/s_max, NoS and the stop rate of every method, and
# the sentence metrics of its final descriptions against its band references (for the dense task,
# the phrases of its regions joined). This run's own table is read from `run_dir`; the other tasks'
# from the committed files `data/results/quick-<describer>/results.json` made by the commands in the
# docs/tasks.md, "Other description tasks" (they are not recomputed here: the series takes minutes
# per describer).

# %%
tables = {}
for name in TASKS:
    here = run_dir / "results.json"
    committed = REPO / "data" / "results" / f"quick-{name}" / "results.json"
    if config.describer == name and here.exists():
        tables[name] = (json.loads(here.read_text()), str(here))
    elif committed.exists():
        tables[name] = (json.loads(committed.read_text()), str(committed.relative_to(REPO)))
for name, (_, src) in tables.items():
    print(f"{name:10s} from {src}")
print("missing:", [n for n in TASKS if n not in tables] or "none")
assert tables, \
    "no results table of any describer: run notebook 06 or the commands of docs/tasks.md first"
methods = ("Stay", "Random", "IL (RGB+Segm.)", "RL (RGB+Segm.)", "IL+RL (RGB+Segm.)", "Oracle")
cols = ("SoL/s_max", "NoS", "stop_rate", "BLEU-4", "METEOR", "ROUGE_L", "CIDEr")
lines = ["| method | describer | " + " | ".join(cols) + " |", "|---" * (len(cols) + 2) + "|"]
for m in methods:
    for name, (table, _) in tables.items():
        rows = table.get("rows", table)
        if m in rows:
            lines.append(f"| {m} | {name} | " + " | ".join(
                f"{rows[m][c]:.3f}" if isinstance(rows[m].get(c), (int, float)) else "–"
                for c in cols) + " |")
display(Markdown("\n".join(lines)))
for name, (table, _) in tables.items():
    rows = table.get("rows", table)
    best = max(rows[m]["SoL/s_max"] for m in methods if m in rows)
    assert rows["Oracle"]["SoL/s_max"] >= best - 1e-9, f"{name}: the oracle must be on top"

# %% [markdown]
# ## Takeaway
#
# The navigation problem does not care which description task defines the score: the same pipeline
# runs with a caption, dense regions or a paragraph. What changes is what a viewpoint is worth. A
# paragraph names more objects than a caption but its nouns are read the same way (k = 1). Dense
# captions only earn what their boxes cover and their confidence allows (k = IoU · C), which is why
# their reading weighs richness more. The numbers, from this notebook's own runs:

# %%
lines = []
for name, rows in live.items():
    lines.append(f"- **{name}**: Stay {rows['Stay']['SoL/s_max']:.3f}, "
                 f"Random {rows['Random']['SoL/s_max']:.3f}, "
                 f"Look around {rows['Look around']['SoL/s_max']:.3f} of s_max "
                 f"(val/test rooms, section 3).")
for name, (table, src) in tables.items():
    rows = table.get("rows", table)
    learned = [m for m in ("IL (RGB+Segm.)", "IL+RL (RGB+Segm.)") if m in rows]
    if learned:
        best = max(learned, key=lambda m: rows[m]["SoL/s_max"])
        lines.append(f"- {name}, full series ({src}): best learned row {best} "
                     f"{rows[best]['SoL/s_max']:.3f}, "
                     f"""{rows[best]['SoL/s_max']
                          - max(rows['Stay']['SoL/s_max'], rows['Random']['SoL/s_max']):+.3f} """
                     "over the better of Stay and Random.")
names = list(dense_bands)
lines.append(f"- dense bands: {dense_bands[names[0]].mean():.2f} regions per band viewpoint "
             f"with {names[0]}, {dense_bands[names[1]].mean():.2f} with {names[1]}.")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/08_other_description_tasks.py`.
#
# **1.** A stricter dense describer: how many regions does `DenseDescriber(min_confidence=0.6)` keep
# for each of the first 6 views of the corpus (the default keeps those at 0.4 and above)? Which
# views lose phrases, and so score?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # a list of 6 ints
check("08.1", answer, images=corpus.images[:6])

# %% [markdown]
# **2.** Drop the boxes ($k = 1$): for the first 6 corpus views, the sim of their dense descriptions
# with `Description(d.caption)` against the same detections. How does it compare with $k =
# \mathrm{IoU} \cdot C$?

# %%
# the detections do not depend on the describer
by_room = {w.room_id: w for w in load_worlds(config, "valtest")}
exercise_detections = [by_room[r].scores.detections[v] for r, v in corpus.index[:6]]
answer = None  # a list of 6 floats
check("08.2", answer, detections=exercise_detections, descriptions=outputs["dense"][:6],
      score=config.score, vectors=V)

# %% [markdown]
# **3.** Find a view whose paragraph names an object that none of its true regions names (a
# hallucination), and one where the paragraph names an object the captioner misses. Which kind is
# more common?

# %%
answer = None  # an index into corpus of a view with a hallucinated object
check("08.3", answer, paragraphs=[d.caption for d in outputs["paragraph"]], regions=corpus.regions,
      score=config.score)

# %% [markdown]
# **4.** Write $k(o, w) = \mathrm{IoU}(BB(o), BB(w)) \cdot C(w)$ yourself: `k(object_boxes,
# region_boxes, confidences) -> (n, m)`; the check compares it with `dense_weights` on random boxes.

# %%
answer = None  # a function k(object_boxes, region_boxes, confidences)
check("08.4", answer)
