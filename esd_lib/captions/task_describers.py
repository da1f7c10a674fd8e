"""The paper's other two description tasks behind the :class:`~esd_lib.captions.describers.Describer` interface.

* :class:`DenseDescriber` (``task = "dense"``): the dense captioner of :mod:`esd_lib.captions.dense`;
  each :class:`~esd_lib.captions.describers.Description` carries its regions (box in pixels of
  the input image, phrase, confidence) and a caption that lists the phrases. The score weighs
  each (object, phrase) pair by k = IoU(BB(o), BB(w)) * C(w).
* :class:`ParagraphDescriber` (``task = "paragraph"``): the paragraph model of
  :mod:`esd_lib.captions.paragraph`; the caption is the whole paragraph, k = 1.

:func:`describer_by_name` builds the kit's describer of a run-configuration name
("captioner", "dense", "paragraph") from the shipped weights.
"""
from __future__ import annotations

import numpy as np

from esd_lib.captions.dense import dense_regions, load_dense
from esd_lib.captions.describers import Description, Region, default_describer
from esd_lib.captions.model import check_images
from esd_lib.captions.paragraph import load_paragraph, paragraph_texts
from esd_lib.core.cache import REPO, content_key, file_sha256, key_hash

#: The shipped weights (see data/README.md and the REPORT.md beside each).
DEFAULT_DENSE = REPO / "data" / "dense_captioner" / "dense_captioner.pt"
DEFAULT_PARAGRAPH = REPO / "data" / "paragraph" / "paragraph.pt"
#: The run configuration's describer names -> what they are.
TASKS = {"captioner": "caption", "dense": "dense", "paragraph": "paragraph"}


class DenseDescriber:
    """Dense captions of a file written by :func:`esd_lib.captions.dense.save_dense`.

    ``min_confidence``: regions below it are dropped (C(w) still weighs the rest);
    ``max_regions``: at most this many per view after non-maximum suppression.
    """

    task = "dense"

    def __init__(self, path=DEFAULT_DENSE, min_confidence: float = 0.4, max_regions: int = 6,
                 batch: int = 256, device=None):
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in [0, 1], got {min_confidence!r}")
        self.model, _ = load_dense(path, device=device)
        self.min_confidence, self.max_regions, self.batch = min_confidence, max_regions, batch
        self.name = "dense-captioner"
        settings = {"min_confidence": min_confidence, "max_regions": max_regions}
        self.key = f"{self.name}:file-{file_sha256(path)[:16]}:{key_hash(content_key(**settings), 16)}"

    def describe(self, images) -> list[Description]:
        """uint8 (N, H, W, 3) -> N descriptions with regions (boxes in the images' pixels)."""
        out = []
        for regs in dense_regions(self.model, check_images(images), self.min_confidence, self.max_regions,
                                  batch=self.batch):
            regions = [Region(box, text, conf) for box, text, conf in regs if text]
            out.append(Description(", ".join(r.text for r in regions), regions))
        return out

    def __repr__(self) -> str:
        return f"DenseDescriber(key={self.key!r})"


class ParagraphDescriber:
    """Paragraphs of a file written by :func:`esd_lib.captions.paragraph.save_paragraph`."""

    task = "paragraph"

    def __init__(self, path=DEFAULT_PARAGRAPH, batch: int = 256, device=None):
        self.model, _ = load_paragraph(path, device=device)
        self.batch = batch
        self.name = "paragraph"
        settings = {"decoding": "greedy", "max_sentences": self.model.config.max_sentences}
        self.key = f"{self.name}:file-{file_sha256(path)[:16]}:{key_hash(content_key(**settings), 16)}"

    def describe(self, images) -> list[Description]:
        """uint8 (N, H, W, 3) -> N paragraph descriptions (no regions)."""
        return [Description(t) for t in paragraph_texts(self.model, check_images(images), self.batch)]

    def __repr__(self) -> str:
        return f"ParagraphDescriber(key={self.key!r})"


def describer_by_name(name: str, device=None):
    """The kit's describer called ``name`` (:data:`TASKS`) from its shipped weights."""
    if name not in TASKS:
        raise ValueError(f"unknown describer {name!r}; expected one of {list(TASKS)}")
    if name == "captioner":
        return default_describer(device=device)
    path = DEFAULT_DENSE if name == "dense" else DEFAULT_PARAGRAPH
    if not path.exists():
        tool = "train_dense_captioner" if name == "dense" else "train_paragraph"
        raise FileNotFoundError(f"the shipped {name} weights {path} are missing; retrain them with "
                                f"`python tools/{tool}.py` (see data/README.md)")
    return DenseDescriber(path, device=device) if name == "dense" else ParagraphDescriber(path, device=device)


def task_of(describer) -> str:
    """"caption", "dense" or "paragraph": what a describer's output is (``describer.task``, default caption)."""
    return getattr(describer, "task", "caption")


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
