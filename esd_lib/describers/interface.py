"""The description operator U(I) of the paper, behind one interface: images in, descriptions out.

A :class:`Describer` turns a batch of uint8 RGB images into :class:`Description` objects. A plain
captioner fills ``caption`` only; a dense captioner also fills ``regions`` with (box, text,
confidence), which the score uses for k(o, w) = IoU(box(o), box(w)) * confidence(w).

``key`` identifies the model and decoding settings: anything cached from a describer's output
(captions of every viewpoint, scores) is keyed on it, so a retrained or swapped model rebuilds it.
``dense`` says whether the describer is a dense captioner: the score then needs a box for every
phrase and keeps the regions with the cached scores (:mod:`esd_lib.scoring.scored_views`).

Implementations, each beside its model:

* :class:`~esd_lib.describers.show_and_tell.ShowAndTellDescriber` - the kit's own captioner;
  :func:`esd_lib.describers.registry.default_describer` loads the shipped weights (``data/captioner/``).
* :class:`~esd_lib.describers.dense.DenseDescriber` and
  :class:`~esd_lib.describers.paragraph.ParagraphDescriber` - the paper's other two tasks, dense
  captioning (regions) and image paragraphing.
* :class:`~esd_lib.describers.hf.HFDescriber` - optional adapter for a Hugging Face image captioner
  (BLIP, ViT-GPT2, any ``VisionEncoderDecoderModel``) saved in a **local** folder; it never downloads
  anything. Needs ``pip install esd-kit[hf]``.

:func:`esd_lib.describers.registry.describer_by_name` builds any of the kit's three from the run
configuration's name. Also here: the regions of many descriptions as flat arrays, as the score
cache stores them (:func:`regions_array`, :func:`regions_from_arrays`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch


class Region(NamedTuple):
    """One dense-captioning region: box (x0, y0, x1, y1) in pixels, its text and confidence."""

    box: tuple[float, float, float, float]
    text: str
    confidence: float


@dataclass
class Description:
    """What a describer says about one image."""

    caption: str
    """the whole description (a caption, or a paragraph)"""
    regions: list[Region] = field(default_factory=list)
    """dense-captioning regions; empty for plain captions"""


@runtime_checkable
class Describer(Protocol):
    """Anything that describes images. ``key`` changes whenever the output could change; ``dense``
    is True for a dense captioner, whose every phrase must come with a box (k = IoU * C)."""

    name: str
    key: str
    dense: bool

    def describe(self, images: np.ndarray) -> list[Description]:
        """uint8 (N, H, W, 3) RGB images -> N descriptions."""
        ...


def as_images(images) -> np.ndarray:
    """``images`` (array or tensor) as a uint8 (N, H, W, 3) numpy array; ValueError otherwise."""
    arr = images.cpu().numpy() if torch.is_tensor(images) else np.asarray(images)
    if arr.dtype != np.uint8 or arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (N, H, W, 3), got {arr.shape} {arr.dtype}")
    return arr


# ----------------------------------------------------------------------------- regions as arrays
def regions_array(descriptions: list[Description]) -> dict[str, np.ndarray]:
    """The regions of N descriptions as flat arrays: ``region_view`` int32 (R,), ``region_boxes``
    float32 (R, 4) pixels, ``region_conf`` float32 (R,), ``region_text`` str (R,)."""
    rows = [(v, Region(*r)) for v, d in enumerate(descriptions) for r in d.regions]  # plain tuples too
    return {"region_view": np.array([v for v, _ in rows], dtype=np.int32),
            "region_boxes": np.array([r.box for _, r in rows], dtype=np.float32).reshape(-1, 4),
            "region_conf": np.array([r.confidence for _, r in rows], dtype=np.float32),
            "region_text": np.array([r.text for _, r in rows], dtype=str)}


def regions_from_arrays(arrays, n_views: int) -> list[list[Region]]:
    """Inverse of :func:`regions_array`: per view the list of its :class:`Region` objects."""
    out: list[list[Region]] = [[] for _ in range(n_views)]
    for v, box, conf, text in zip(arrays["region_view"], arrays["region_boxes"], arrays["region_conf"],
                                  arrays["region_text"]):
        out[int(v)].append(Region(tuple(float(b) for b in box), str(text), float(conf)))
    return out
