"""What a view shows, region by region and as a paragraph: the targets of the other two describers.

renders -> **true regions** (dense captioning) and **reference paragraphs** (image paragraphing).
Both come from the renderer's instance segmentation, like the reference captions of
:mod:`esd_lib.annotations.references`, and use their COCO-style names:

* a :class:`TrueRegion` is one visible object instance (at least :data:`MIN_REGION_FRACTION` of
  the image): its tight box, class and a few reference phrases ("a blue couch", "a couch",
  "a sofa"), the first the usual one. DenseCap's Visual Genome regions are phrases of this kind;
* a reference paragraph is 2-4 sentences: one reference caption of the whole view, then a
  sentence about each further salient object with where it is ("there is a lamp on the left",
  "a blue chair is on the right"), sometimes the wall's colour last ("the wall is white").

Deterministic given the view (:func:`esd_lib.annotations.references.view_rng`)::

    regions = view_regions(views.class_ids[v], views.instance_ids[v], room.instance_class, room.category, views.rgb[v])
    paragraphs = reference_paragraphs(contents, regions, room.category, view_rng(room_id, v), n=3)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from esd_lib.annotations.contents import COLOURED, ViewContents, batch_contents, colour_name
from esd_lib.annotations.references import (
    PLURAL_NAMES,
    WALL_THINGS,
    object_name,
    reference_captions,
    view_rng,
    with_article,
)
from esd_lib.lexicon import CATEGORY_NAMES, COCO_NAMES, singularize, tokenize
from esd_lib.renders.stats import view_stats
from esd_lib.renders.views import load_spec_room, load_views
from esd_lib.sim import CLASS_NAMES

#: An instance covering less of the image is not a region (about 41 pixels of a 64 x 64 view).
MIN_REGION_FRACTION = 0.01
#: At most this many regions per view, biggest first.
MAX_REGIONS = 8


@dataclass
class TrueRegion:
    """One visible object of a view, as a dense captioner should report it."""

    box: tuple[float, float, float, float]
    """(x0, y0, x1, y1) pixels, x = column, the tight box of the visible mask."""
    class_name: str
    """AI2-THOR type of the instance."""
    phrases: list[str]
    """Reference phrases, the usual wording first."""
    pixels: int
    """Visible pixels."""


def region_phrases(class_name: str, category: str, colour: str | None, rng: np.random.Generator,
                   n: int = 3) -> list[str]:
    """``n`` distinct phrases of one object: "a blue couch" first when it has a colour word, then names."""
    out: list[str] = []
    names = [(CATEGORY_NAMES.get(category, {}).get(class_name) or COCO_NAMES[class_name])[0]]  # the usual name first
    for _ in range(4 * n):
        names.append(object_name(class_name, category, rng))
    for k, name in enumerate(names):
        phrases = [f"{colour} {name}", name] if colour and (k == 0 or rng.random() < 0.5) else [name]
        for p in phrases:
            p = p if name in PLURAL_NAMES else with_article(p)
            if p not in out:
                out.append(p)
        if len(out) >= n:
            break
    return out[:n]


def view_regions(class_ids, instance_ids, instance_class, category: str, rgb=None, rng=None,
                 n_phrases: int = 3) -> list[TrueRegion]:
    """The true regions of one view, biggest first (see the module docstring).

    Args:
        class_ids, instance_ids: (S, S) segmentation of the view.
        instance_class: (I,) class id of each instance id.
        category: the room category ("kitchen", ...), for room-dependent names.
        rgb: optional (S, S, 3) uint8 image: colour words for the classes that take one.
        rng: generator of the phrase variants (default: a fixed one).
    """
    return batch_regions(np.asarray(class_ids)[None], np.asarray(instance_ids)[None], instance_class, category,
                         None if rgb is None else np.asarray(rgb)[None], [rng], n_phrases)[0]


def batch_regions(class_ids, instance_ids, instance_class, category: str, rgb=None, rngs=None,
                  n_phrases: int = 3) -> list[list[TrueRegion]]:
    """:func:`view_regions` of every view: class_ids, instance_ids (V, S, S), rgb (V, S, S, 3) or None,
    ``rngs`` one generator per view (or None)."""
    instance_class = np.asarray(instance_class)
    size = np.shape(class_ids)[-1]
    pixels, boxes = view_stats(class_ids, instance_ids, len(instance_class))  # structural pixels skipped
    out = []
    for v in range(len(pixels)):
        rng = rngs[v] if rngs is not None and rngs[v] is not None else np.random.default_rng(0)
        keep = np.flatnonzero(pixels[v] >= MIN_REGION_FRACTION * size * size)
        keep = keep[np.argsort(-pixels[v][keep], kind="stable")][:MAX_REGIONS]
        regions = []
        for i in keep.tolist():
            name = CLASS_NAMES[int(instance_class[i])]
            colour = None
            if rgb is not None and name in COLOURED:
                mask = np.asarray(instance_ids[v]) == i
                colour = colour_name(np.asarray(rgb[v])[mask].mean(axis=0))
            box = tuple(float(b) for b in boxes[v, i])
            regions.append(TrueRegion(box, name, region_phrases(name, category, colour, rng, n_phrases),
                                      int(pixels[v, i])))
        out.append(regions)
    return out


# ----------------------------------------------------------------------------- paragraphs
def _where(box, size: int) -> str:
    """"on the left", "in the middle", "on the right" of the box centre's column."""
    centre = (box[0] + box[2]) / 2.0 / size
    return "on the left" if centre < 0.36 else "on the right" if centre > 0.64 else "in the middle"


def _object_sentence(region: TrueRegion, size: int, rng: np.random.Generator) -> str:
    phrase = region.phrases[int(rng.integers(min(2, len(region.phrases))))]
    where = _where(region.box, size)
    many = phrase.split()[-1] in PLURAL_NAMES  # "curtains are", not "curtains is"
    be, there, hang = ("are", "there are", "hang") if many else ("is", "there is", "hangs")
    if region.class_name in WALL_THINGS:
        forms = ["{p} {hang} on the wall", "{there} {p} on the wall", "{p} {be} {w}"]
    else:
        forms = ["{there} {p} {w}", "{p} {be} {w}", "{w} {there} {p}"]
    return forms[int(rng.integers(len(forms)))].format(p=phrase, w=where, be=be, there=there, hang=hang)


def reference_paragraphs(contents: ViewContents, regions: list[TrueRegion], category: str,
                         rng: np.random.Generator, n: int = 3, size: int = 64,
                         max_sentences: int = 4) -> list[list[str]]:
    """``n`` reference paragraphs of a view, each a list of 2..``max_sentences`` sentences.

    The first sentence is a reference caption of the view; then one sentence per further object
    that caption leaves unnamed (biggest first), and the wall's colour when there is room.
    """
    firsts = reference_captions(contents, category, rng, n)
    out = []
    for first in firsts:
        words = {singularize(w) for w in tokenize(first)}
        sentences, said = [first], set()
        for region in regions:
            if len(sentences) >= max_sentences - 1:
                break
            names = COCO_NAMES[region.class_name] + CATEGORY_NAMES.get(category, {}).get(region.class_name, ())
            if region.class_name in said or any(name.split()[-1] in words for name in names):
                continue  # the caption (or an earlier sentence) already names this kind of object
            sentences.append(_object_sentence(region, size, rng))
            said.add(region.class_name)
        wall = contents.surface_colours.get("Wall")
        if wall and (len(sentences) < 2 or rng.random() < 0.5) and len(sentences) < max_sentences:
            sentences.append(f"the wall is {wall}" if rng.random() < 0.6 else f"the walls are {wall}")
        if len(sentences) < 2:
            sentences.append("there is nothing else in view")
        out.append(sentences)
    return out


def room_targets(views, room, n_phrases: int = 3, n_paragraphs: int = 3, seed: int = 0, keep=None):
    """(true regions, reference paragraphs) of the views ``keep`` (indices, default all) of a room."""
    keep = np.arange(len(views)) if keep is None else np.asarray(keep)
    cls, inst, rgb = views.class_ids[keep], views.instance_ids[keep], views.rgb[keep]
    rngs = [view_rng(views.room_id, int(v), seed + 17) for v in keep]
    regions = batch_regions(cls, inst, room.instance_class, room.category, rgb, rngs, n_phrases)
    contents = batch_contents(cls, inst, room.instance_class, rgb)
    size = int(np.shape(cls)[-1])
    paragraphs = [reference_paragraphs(c, r, room.category, view_rng(views.room_id, int(v), seed + 29),
                                       n_paragraphs, size) for c, r, v in zip(contents, regions, keep)]
    return regions, paragraphs


def join_sentences(sentences: list[str]) -> str:
    """A paragraph's text: sentences joined with ". " and a final period."""
    return ". ".join(s.strip() for s in sentences if s.strip()) + "."


@dataclass
class TargetCorpus:
    """Views with their true regions and reference paragraphs (the two describers' training data).

    Attributes:
        images: uint8 (N, S, S, 3) renders.
        regions: N lists of :class:`TrueRegion` (biggest first; may be empty).
        paragraphs: N lists of reference paragraphs, each a list of sentences.
        index: N (room_id, viewpoint index) pairs.
    """

    images: np.ndarray
    regions: list[list[TrueRegion]]
    paragraphs: list[list[list[str]]]
    index: list[tuple[str, int]]

    def __len__(self) -> int:
        return len(self.images)


def target_corpus(room_ids, spec, stride: int = 1, seed: int = 0) -> TargetCorpus:
    """Every ``stride``-th viewpoint of the rooms (rendered views must be cached) with its targets."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    images, regions, paragraphs, index = [], [], [], []
    for rid in room_ids:
        views = load_views(rid, spec)
        keep = np.arange(0, len(views), stride)
        regs, pars = room_targets(views, load_spec_room(rid, spec), seed=seed, keep=keep)
        images.append(np.asarray(views.rgb[keep]))
        regions.extend(regs)
        paragraphs.extend(pars)
        index.extend((rid, int(v)) for v in keep)
    return TargetCorpus(np.concatenate(images), regions, paragraphs, index)
