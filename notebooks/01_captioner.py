# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 01 · The scene describer U(I): a Show-and-Tell captioner
#
# room → viewpoints → renders → **descriptions** and detections → scores → demonstrations → policy → episodes → metrics → table
#
# The paper uses an off-the-shelf image captioner $\mathcal{U}$ and judges each viewpoint by how well
# its caption $\mathcal{U}(\boldsymbol I)$ agrees with what a detector finds in $\boldsymbol I$. The method only makes
# sense when the captioner is *imperfect in realistic ways*: it says the same few words of a bare wall,
# names a couch that is not there, misses small things. So the kit's $\mathcal{U}$ is a real learned model, a small
# Show-and-Tell network (Vinyals et al. 2015): a CNN encodes the image, its embedding is the first
# input of an LSTM that then emits one word per step,
#
# $$p(w_{t+1} \mid \boldsymbol I, w_{1..t}) = \mathrm{softmax}(W_o\, h_{t+1}),\qquad h_{t+1} = \mathrm{LSTM}(E\,w_t, h_t),\quad h_0 = \mathrm{LSTM}(\mathrm{CNN}(\boldsymbol I)).$$
#
# It is trained on renders of the **train rooms only**, against reference captions generated from
# what each view really shows, in COCO-style words (couch, tv, refrigerator, dining table), so the
# vocabularies of $\mathcal{U}$ and of the detector $\mathcal{O}$ (AI2-THOR labels: Sofa, Television,
# Fridge, DiningTable) differ as in the paper and only word vectors bridge them.

# %% tags=["parameters"]
preset = "quick"
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"
epochs = 3              # a short demonstration run; the shipped weights trained much longer
stride = 2              # every n-th viewpoint of the train rooms
max_train_views = 6000  # cap on the demonstration run's images, whatever the preset

# %%
import json

import numpy as np
from IPython.display import display

from esd_lib.annotations.corpus import caption_corpus, mistake_kind, mistakes
from esd_lib.annotations.references import references_for_views
from esd_lib.app.plots import plot_score_curves, show_views
from esd_lib.app.tables import Table
from esd_lib.config import load_config
from esd_lib.describers.show_and_tell import (
    DEFAULT_CAPTIONER,
    CaptionerConfig,
    caption_images,
    load_captioner,
)
from esd_lib.describers.show_and_tell_training import assert_loss_fell, train_captioner
from esd_lib.evaluation.caption_metrics import caption_metrics
from esd_lib.pipeline import run_folder
from esd_lib.renders.views import build_views, load_views
from esd_lib.sim import load_room

config = load_config(preset, overrides)
spec = config.render
run_dir = run_folder(run_dir)
build_views(config.all_rooms(), spec);

# %% [markdown]
# ## Reference captions: what each view really shows
#
# For every view the kit measures which objects are visible and how much of the image each covers
# (from the renderer's instance segmentation), and writes five references with varied wording: the
# scene type, the one to three most salient objects, colours, or, for views dominated by a wall,
# what is on that wall. Here are views of a train room with their first two references.

# %%
room_id = config.rooms("train")[2]
views = load_views(room_id, spec)
refs = references_for_views(views, load_room(room_id), n=5)
pick = np.linspace(0, len(views) - 1, 8).astype(int)
# 8.4 in: a notebook column
show_views(views.rgb[pick], titles=[f"v{v}" for v in pick], ncols=4, size=2.1);
for v in pick:
    print(f"v{v:<5d}", " | ".join(refs[v][:2]))

# %% [markdown]
# ## Training a captioner (small, to see it learn)
#
# Teacher forcing with cross-entropy: at each epoch every image is paired with one of its five
# references at random. This run is short; the weights the kit ships (`data/captioner/`) were
# trained by `tools/train_captioner.py` on all 100 train rooms of the paper preset.

# %%
rooms = config.rooms("train")
stride = max(stride, int(np.ceil(sum(len(load_room(r).all_viewpoints()) for r in rooms)
                                 / max_train_views)))
train = caption_corpus(rooms, spec, stride=stride)
val = caption_corpus(config.rooms("valtest"), spec, stride=4)
print(f"{len(train)} train views, {len(val)} val/test views")
model, history = train_captioner(train.images, train.references, CaptionerConfig(epochs=epochs),
                                 val=(val.images, val.references))
plot_score_curves(history, ["train_loss", "val_loss"], title="captioner cross-entropy",
                  ylabel="cross-entropy (nats per word)");
assert_loss_fell(history)
print(f"{history['num_parameters']} parameters, {np.mean(history['images_per_s']):.0f} images/s")

# %% [markdown]
# ## The shipped captioner
#
# Trained on the paper preset's 100 train rooms. Its report was written by the training command;
# below we re-measure it on this preset's val/test views (rooms it never saw), against the small
# model just trained. BLEU and CIDEr are computed by `esd_lib.evaluation.caption_metrics`
# (pycocoevalcap), the whole corpus in one call.

# %%
shipped, meta = load_captioner(DEFAULT_CAPTIONER)
print("report of the shipped weights:",
      json.dumps(meta["report"].get("metrics_on_valtest_views", {}), indent=1))
cand_small = caption_images(model, val.images)
cand_shipped = caption_images(shipped, val.images)
table = {}
for name, cands in [("small run (this notebook)", cand_small), ("shipped weights", cand_shipped)]:
    references, candidates = val.as_dicts(cands)
    table[name] = caption_metrics(references, candidates,
                                  metrics=("BLEU-1", "BLEU-4", "ROUGE_L", "CIDEr"))
for name, row in table.items():
    print(f"{name:28s}", "  ".join(f"{k} {v:.3f}" for k, v in row.items()))
assert table["shipped weights"]["CIDEr"] > table["small run (this notebook)"]["CIDEr"] * 0.9

# %% [markdown]
# ## The equation in code
#
# Greedy decoding is the equation above read left to right: the image embedding $\mathrm{CNN}(\boldsymbol I)$ is
# the LSTM's first input, then each step feeds the previous word $E\,w_t$ and takes the most likely
# next word of $\mathrm{softmax}(W_o h_{t+1})$ until `<eos>`. Written out with the model's own layers
# (`cnn` + `image_proj`, `embed` = $E$, `lstm`, `out` = $W_o$), it must give the library's captions.

# %%
import torch
import torch.nn.functional as F

from esd_lib.describers.decoder import BOS_ID, EOS_ID, PAD_ID


@torch.no_grad()
def greedy_caption(model, image, max_len=16):
    """Caption of one uint8 (H, W, 3) image, one LSTM step per word."""
    # h_0 = LSTM(CNN(I))
    _, state = model.lstm(model.encode_images(torch.as_tensor(image)[None]).unsqueeze(1))
    word, words = BOS_ID, []
    for _ in range(max_len):
        # h_{t+1} = LSTM(E w_t, h_t)
        h, state = model.lstm(model.embed(torch.tensor([[word]])), state)
        logits = model.out(h[0, 0])                                          # W_o h_{t+1}
        logits[[PAD_ID, BOS_ID]] = -float("inf")                             # not words
        word = int(F.softmax(logits, dim=-1).argmax())
        if word == EOS_ID:
            break
        words.append(model.vocab.words[word])
    return " ".join(words)


probe = val.images[:8]
mine = [greedy_caption(shipped.eval(), im) for im in probe]
assert mine == caption_images(shipped, probe), (mine, caption_images(shipped, probe))
for c in mine[:4]:
    print(c)

# %% [markdown]
# ## Captions on good and bad views
#
# The six richest views of a val/test room and its six barest, with their captions. An object is
# counted when its class covers at least `MIN_OBJECT_FRACTION` of the view, the objects a
# reference caption would name; smaller ones are listed apart (the list says which), so a "bare"
# view can still show furniture, each piece too small to be named. The sentence below the list
# counts what the captions name. The score of notebook 02 exploits this difference.

# %%
from collections import Counter

from esd_lib.annotations.contents import MIN_OBJECT_FRACTION, view_contents
from esd_lib.scoring.matching import noun_terms
from esd_lib.sim import CLASS_NAMES, STRUCTURAL

room_id = config.rooms("valtest")[1]
views = load_views(room_id, spec)
room = load_room(room_id)
counts = np.array([len(view_contents(views.class_ids[v], views.instance_ids[v],
                                     room.instance_class).objects)
                   for v in range(len(views))])
rich, bare = np.argsort(-counts, kind="stable")[:6], np.argsort(counts, kind="stable")[:6]
shown = np.concatenate([rich, bare])
captions = caption_images(shipped, views.rgb[shown])


def smaller_objects(v: int) -> list[str]:
    """Classes of view ``v`` that are objects but cover less than MIN_OBJECT_FRACTION of it."""
    ids, pixels = np.unique(views.class_ids[v], return_counts=True)
    return [CLASS_NAMES[i] for i, n in zip(ids, pixels)
            if i not in STRUCTURAL and n / views.class_ids[v].size < MIN_OBJECT_FRACTION]


kinds = ["rich" if v in rich else "bare" for v in shown]
titles = [f"{k} v{v}: {counts[v]} objects. {c}" for k, v, c in zip(kinds, shown, captions)]
show_views(views.rgb[shown], titles=titles, ncols=4, size=2.1);
for k, v, c in zip(kinds, shown, captions):
    small = smaller_objects(v)
    print(f"{k} v{v:<5d} {counts[v]} objects"
          + (f" (+ smaller: {', '.join(small)})" if small else "") + f": {c}")
# object nouns as the score reads them (walls, floors, doors and windows are not objects)
names_object = [bool(noun_terms(c, config.score)) for c in captions]
rich_named, bare_named = sum(names_object[:len(rich)]), sum(names_object[len(rich):])
bare_said = Counter(captions[len(rich):]).most_common(1)[0]
print(f"\n{rich_named} of the {len(rich)} rich views' captions name an object, "
      f"{bare_named} of the {len(bare)} bare views' do; the barest views are most often called "
      f"{bare_said[0]!r} ({bare_said[1]} of {len(bare)})")
assert rich_named > bare_named, (rich_named, bare_named)

# %% [markdown]
# ## Typical mistakes
#
# Nouns in a caption that none of the view's references name (hallucinations), and rich views
# described without any of their objects (omissions), on val/test views: up to five of each.

# %%
found = mistakes(val, cand_shipped, limit=5)
display(Table(["kind", "view", "caption", "a reference", "wrong nouns"],
              [[m["kind"], m["view"], m["caption"], m["reference"], m["wrong"]] for m in found]))
kinds = Counter(mistake_kind(refs, c)[0] for refs, c in zip(val.references, cand_shipped))
print(f"of the {len(val)} val/test views: {kinds['hallucination']} captions name a noun "
      f"no reference names, {kinds['omission']} rich views are described without any of "
      f"their objects")
assert all(bool(m["wrong"]) == (m["kind"] == "hallucination") for m in found), found

# %% [markdown]
# ## Takeaway
#
# $\mathcal{U}$ is a learned captioner trained only on train rooms; on unseen rooms it names the
# objects of rich views often and describes bare walls vaguely, and it makes the hallucinations
# and omissions listed above. Those imperfections are what the score of notebook 02 measures.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/01_captioner.py`.
#
# **1.** Set `epochs = 10` in the parameters cell and re-run: what fraction of the shipped weights'
# CIDEr does the small run reach (the table above)?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # a float: small run's CIDEr / shipped weights' CIDEr
check("01.1", answer, table=table)

# %% [markdown]
# **2.** Caption the rich views with `caption_images(shipped, images, method="beam")`: does beam
# search name more of the view's objects than greedy decoding?

# %%
answer = None  # the list of beam-search captions of views.rgb[rich]
check("01.2", answer, model=shipped, images=views.rgb[rich])

# %% [markdown]
# **3.** Write `sample_caption(model, image, temperature)`: `greedy_caption` with the next word
# sampled from $\mathrm{softmax}(W_o h_{t+1} / \tau)$ (`torch.multinomial`) instead of the argmax.
# Near $\tau = 0$ it must give the greedy captions; the check then samples the bare walls at $\tau =
# 1$ and says how often a caption names an object.

# %%
answer = None  # a function sample_caption(model, image, temperature)
check("01.3", answer, model=shipped.eval(), images=views.rgb[rich[:2]], bare=views.rgb[bare[:2]])
