"""The kit's describers by name: what a run configuration's ``describer`` setting builds.

:func:`describer_by_name` builds the kit's describer of a run-configuration name ("captioner",
"dense", "paragraph") from the shipped weights, each a
:class:`~esd_lib.describers.interface.Describer` defined beside its model:

* "captioner": :class:`~esd_lib.describers.show_and_tell.ShowAndTellDescriber`
  (:func:`default_describer`, ``data/captioner/``);
* "dense": :class:`~esd_lib.describers.dense.DenseDescriber`, the dense captioner; each
  :class:`~esd_lib.describers.interface.Description` carries its regions (box in pixels of the
  input image, phrase, confidence) and a caption that lists the phrases. The score weighs each
  (object, phrase) pair by k = IoU(BB(o), BB(w)) * C(w);
* "paragraph": :class:`~esd_lib.describers.paragraph.ParagraphDescriber`, the paragraph model; the
  caption is the whole paragraph, k = 1.
"""
from __future__ import annotations

from esd_lib.config import DescribeConfig
from esd_lib.describers.dense import DEFAULT_DENSE, DenseDescriber
from esd_lib.describers.paragraph import DEFAULT_PARAGRAPH, ParagraphDescriber
from esd_lib.describers.show_and_tell import DEFAULT_CAPTIONER, ShowAndTellDescriber

#: The run configuration's describer names -> what they are.
TASKS = {"captioner": "caption", "dense": "dense", "paragraph": "paragraph"}


def default_describer(method: str = "greedy", device=None, beam_size: int = 3) -> ShowAndTellDescriber:
    """The kit's shipped captioner (``data/captioner/``) as a Describer."""
    if not DEFAULT_CAPTIONER.exists():
        raise FileNotFoundError(f"the shipped captioner weights {DEFAULT_CAPTIONER} are missing; retrain them "
                                "with `python tools/train_captioner.py` (see data/README.md)")
    return ShowAndTellDescriber(DEFAULT_CAPTIONER, method=method, beam_size=beam_size, device=device)


def describer_by_name(name: str, device=None, settings: DescribeConfig = DescribeConfig()):
    """The kit's describer called ``name`` (:data:`TASKS`) from its shipped weights, describing as
    ``settings`` say (the run configuration's ``describe``)."""
    if name not in TASKS:
        raise ValueError(f"unknown describer {name!r}; expected one of {list(TASKS)}")
    if name == "captioner":
        return default_describer(settings.method, device=device, beam_size=settings.beam_size)
    path = DEFAULT_DENSE if name == "dense" else DEFAULT_PARAGRAPH
    if not path.exists():
        tool = "train_dense_captioner" if name == "dense" else "train_paragraph"
        raise FileNotFoundError(f"the shipped {name} weights {path} are missing; retrain them with "
                                f"`python tools/{tool}.py` (see data/README.md)")
    if name == "dense":
        return DenseDescriber(path, min_confidence=settings.dense_min_confidence,
                              max_regions=settings.dense_max_regions, device=device)
    return ParagraphDescriber(path, device=device)
