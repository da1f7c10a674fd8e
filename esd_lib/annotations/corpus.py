"""The captioner's data and its shipped weights: renders paired with reference captions.

renders -> reference captions -> (train) the Show-and-Tell captioner U. The references come
from what each view really shows (``esd_lib.annotations.references``), in COCO-style words, several per
view. The captioner is trained on *train* rooms only; its report measures it on val/test rooms.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from esd_lib.annotations.references import references_for_views
from esd_lib.config import RenderSpec
from esd_lib.lexicon import caption_nouns
from esd_lib.renders.views import load_spec_room, load_views


@dataclass
class CaptionCorpus:
    """Images with their reference captions.

    Attributes:
        images: uint8 (N, S, S, 3) renders.
        references: N lists of reference captions.
        index: N (room_id, viewpoint index) pairs saying where each image comes from.
    """

    images: np.ndarray
    references: list[list[str]]
    index: list[tuple[str, int]]

    def __len__(self) -> int:
        return len(self.images)

    def as_dicts(self, candidates: list[str]) -> tuple[dict[str, list[str]], dict[str, str]]:
        """(references, candidates) keyed by "room_id/v", the input of ``caption_metrics``."""
        keys = [f"{r}/{v}" for r, v in self.index]
        return dict(zip(keys, self.references)), dict(zip(keys, candidates))


def caption_corpus(room_ids, spec: RenderSpec = RenderSpec(), n_refs: int = 5, stride: int = 1,
                   seed: int = 0) -> CaptionCorpus:
    """Every ``stride``-th viewpoint of the rooms with ``n_refs`` references each (deterministic)."""
    images, refs, index = [], [], []
    for rid in room_ids:
        views = load_views(rid, spec)
        room_refs = references_for_views(views, load_spec_room(rid, spec), n=n_refs, seed=seed)
        keep = np.arange(0, len(views), stride)
        images.append(views.rgb[keep])
        refs.extend(room_refs[v] for v in keep)
        index.extend((rid, int(v)) for v in keep)
    return CaptionCorpus(np.concatenate(images), refs, index)


BARE_NOUNS = frozenset({"wall", "floor"})  # what even a view of no object shows


def mistake_kind(references: list[str], caption: str) -> tuple[str | None, list[str]]:
    """(kind, wrong nouns) of one caption against its view's references: ``"hallucination"`` when
    it names a noun that no reference names (those nouns, sorted), else ``"omission"`` when the
    view is rich (its references name objects besides wall and floor) and the caption names none
    of those objects, else ``None`` (no mistake of either kind)."""
    ref_nouns = {n for r in references for n in caption_nouns(r)}
    cand_nouns = set(caption_nouns(caption))
    wrong = sorted(cand_nouns - ref_nouns)
    if wrong:
        return "hallucination", wrong
    ref_objects = ref_nouns - BARE_NOUNS
    if ref_objects and not cand_nouns & ref_objects:
        return "omission", []
    return None, []


def mistakes(corpus: CaptionCorpus, candidates: list[str], limit: int = 8) -> list[dict]:
    """Typical errors, up to ``limit`` examples of each kind (see :func:`mistake_kind`), the
    hallucinations first: each a dict of ``kind``, ``view`` ("room_id/v"), ``caption``, its first
    ``reference`` and the ``wrong`` nouns (empty for an omission). Views are visited in a fixed
    random order, so the examples come from all rooms, not the first one."""
    out = {"hallucination": [], "omission": []}
    for i in np.random.default_rng(0).permutation(len(corpus)):
        (rid, v), refs, cand = corpus.index[i], corpus.references[i], candidates[i]
        kind, wrong = mistake_kind(refs, cand)
        if kind is not None and len(out[kind]) < limit:
            out[kind].append({"kind": kind, "view": f"{rid}/{v}", "caption": cand, "reference": refs[0],
                              "wrong": wrong})
    return out["hallucination"] + out["omission"]
