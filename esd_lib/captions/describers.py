"""The description operator U(I) of the paper, behind one interface: images in, descriptions out.

A :class:`Describer` turns a batch of uint8 RGB images into :class:`Description` objects. A plain
captioner fills ``caption`` only; a dense captioner also fills ``regions`` with (box, text,
confidence), which the score uses for k(o, w) = IoU(box(o), box(w)) * confidence(w).

``key`` identifies the model and decoding settings: anything cached from a describer's output
(captions of every viewpoint, scores) is keyed on it, so a retrained or swapped model rebuilds it.

Implementations:

* :class:`ShowAndTellDescriber` - the kit's own captioner (:mod:`esd_lib.captions.model`);
  :func:`default_describer` loads the shipped weights (``data/captioner/``).
* :class:`HFDescriber` - optional adapter for a Hugging Face image captioner (BLIP, ViT-GPT2, any
  ``VisionEncoderDecoderModel``) saved in a **local** folder; it never downloads anything.
  Needs ``pip install esd-kit[hf]``.

The paper's other two tasks, dense captioning (regions) and image paragraphing, are in
:mod:`esd_lib.captions.task_describers`; ``describer_by_name`` there builds any of the three
from the run configuration's name.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import torch

from esd_lib.captions.files import load_captioner
from esd_lib.captions.model import Vocabulary, caption_images
from esd_lib.core.cache import REPO, content_key, file_sha256, folder_sha256, key_hash
from esd_lib.core.checkpoints import state_dict_sha256
from esd_lib.core.runtime import default_device

#: The shipped captioner weights (made by ``tools/train_captioner.py``, see data/README.md).
DEFAULT_CAPTIONER = REPO / "data" / "captioner" / "show_and_tell.pt"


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
    """Anything that describes images. ``key`` changes whenever the output could change."""

    name: str
    key: str

    def describe(self, images: np.ndarray) -> list[Description]:
        """uint8 (N, H, W, 3) RGB images -> N descriptions."""
        ...


def _as_images(images) -> np.ndarray:
    arr = images.cpu().numpy() if torch.is_tensor(images) else np.asarray(images)
    if arr.dtype != np.uint8 or arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (N, H, W, 3), got {arr.shape} {arr.dtype}")
    return arr


# ----------------------------------------------------------------------------- Show and Tell
class ShowAndTellDescriber:
    """The kit's Show-and-Tell captioner as a :class:`Describer`.

    ``source`` is a file written by :func:`esd_lib.captions.files.save_captioner`, or a trained
    :class:`~esd_lib.captions.model.ShowAndTell` model (its ``vocab`` is used unless ``vocab`` is given).
    """

    def __init__(self, source, vocab: Vocabulary | None = None, method: str = "greedy",
                 beam_size: int = 3, max_len: int | None = None, batch: int = 512, device=None):
        if method not in ("greedy", "beam"):
            raise ValueError(f"method must be 'greedy' or 'beam', got {method!r}")
        if isinstance(source, torch.nn.Module):
            self.model = source.to(default_device(device)) if device is not None else source
            if vocab is not None:
                self.model.vocab = vocab
            # Hashed now: train the model further and wrap it again to get a new key.
            weights = "state-" + state_dict_sha256(self.model)[:16]
        else:
            self.model, _ = load_captioner(source, device=device)
            weights = "file-" + file_sha256(source)[:16]
        self.model.eval()
        self.method, self.beam_size, self.batch = method, beam_size, batch
        self.max_len = max_len or self.model.config.max_len
        self.name = "show-and-tell-" + ("greedy" if method == "greedy" else f"beam{beam_size}")
        settings = {"method": method, "beam_size": beam_size if method == "beam" else None,
                    "max_len": self.max_len, "vocab": self.model.vocab.to_json()}
        self.key = f"{self.name}:{weights}:{key_hash(content_key(**settings), 16)}"

    def describe(self, images) -> list[Description]:
        captions = caption_images(self.model, _as_images(images), method=self.method, batch=self.batch,
                                      beam_size=self.beam_size, max_len=self.max_len)
        return [Description(c) for c in captions]

    def __repr__(self) -> str:
        return f"ShowAndTellDescriber(name={self.name!r}, key={self.key!r})"


# ----------------------------------------------------------------------------- Hugging Face
def _import_transformers():
    try:
        import transformers
    except ImportError as e:
        raise ImportError("HFDescriber needs the optional Hugging Face extra: pip install esd-kit[hf]") from e
    return transformers


class HFDescriber:
    """A Hugging Face image captioner loaded from a LOCAL folder (``save_pretrained`` output).

    ``config.model_type == "blip"`` loads ``BlipForConditionalGeneration`` + ``AutoProcessor``;
    anything else loads ``VisionEncoderDecoderModel`` + ``AutoImageProcessor`` + ``AutoTokenizer``
    (e.g. nlpconnect/vit-gpt2-image-captioning downloaded beforehand by the user).
    """

    def __init__(self, model_path, device=None, max_new_tokens: int = 20, num_beams: int = 1, batch: int = 32):
        tf = _import_transformers()
        path = Path(model_path)
        if not path.is_dir():
            raise FileNotFoundError(f"HFDescriber loads local folders only (no downloads); not a folder: {path}")
        self.path, self.device = path, default_device(device)
        self.max_new_tokens, self.num_beams, self.batch = max_new_tokens, num_beams, batch
        config = tf.AutoConfig.from_pretrained(path, local_files_only=True)
        if config.model_type == "blip":
            self.processor = tf.AutoProcessor.from_pretrained(path, local_files_only=True)
            self.image_processor = self.processor.image_processor
            self.tokenizer = self.processor.tokenizer
            self.model = tf.BlipForConditionalGeneration.from_pretrained(path, local_files_only=True)
        else:
            self.image_processor = tf.AutoImageProcessor.from_pretrained(path, local_files_only=True)
            self.tokenizer = tf.AutoTokenizer.from_pretrained(path, local_files_only=True)
            self.model = tf.VisionEncoderDecoderModel.from_pretrained(path, local_files_only=True)
        self.model.to(self.device).eval()
        self._fill_generation_ids()
        self.name = f"hf-{config.model_type}-{path.name}"
        self._key: str | None = None

    def _fill_generation_ids(self) -> None:
        """Models saved without decoder start / pad ids cannot generate; take them from the tokenizer."""
        gen, tok = self.model.generation_config, self.tokenizer
        if getattr(self.model.config, "model_type", "") == "blip":
            return
        if gen.decoder_start_token_id is None:
            gen.decoder_start_token_id = _first_id(self.model.config.decoder_start_token_id,
                                                   tok.bos_token_id, tok.cls_token_id)
        if gen.pad_token_id is None:
            gen.pad_token_id = _first_id(self.model.config.pad_token_id, tok.pad_token_id, tok.eos_token_id)
        if gen.eos_token_id is None:
            gen.eos_token_id = _first_id(tok.eos_token_id, tok.sep_token_id)

    @property
    def key(self) -> str:
        """Hash of the folder's files and the generation settings (computed once; large models take seconds)."""
        if self._key is None:
            settings = {"max_new_tokens": self.max_new_tokens, "num_beams": self.num_beams}
            self._key = f"{self.name}:{folder_sha256(self.path)[:16]}:{key_hash(content_key(**settings), 16)}"
        return self._key

    @torch.no_grad()
    def describe(self, images) -> list[Description]:
        images = _as_images(images)
        out: list[Description] = []
        for s in range(0, len(images), self.batch):
            chunk = list(images[s : s + self.batch])  # processors take a list of HWC arrays
            pixels = self.image_processor(images=chunk, return_tensors="pt")["pixel_values"].to(self.device)
            ids = self.model.generate(pixel_values=pixels, max_new_tokens=self.max_new_tokens,
                                      num_beams=self.num_beams, do_sample=False)
            texts = self.tokenizer.batch_decode(ids, skip_special_tokens=True)
            out.extend(Description(" ".join(t.split())) for t in texts)
        return out

    def __repr__(self) -> str:
        return f"HFDescriber(path={str(self.path)!r}, name={self.name!r})"


def _first_id(*ids):
    """The first id that is not None (0 is a valid token id, so no ``or`` chains)."""
    return next((i for i in ids if i is not None), None)


def default_describer(method: str = "greedy", device=None) -> ShowAndTellDescriber:
    """The kit's shipped captioner (``data/captioner/``) as a Describer."""
    if not DEFAULT_CAPTIONER.exists():
        raise FileNotFoundError(f"the shipped captioner weights {DEFAULT_CAPTIONER} are missing; retrain them "
                                "with `python tools/train_captioner.py` (see data/README.md)")
    return ShowAndTellDescriber(DEFAULT_CAPTIONER, method=method, device=device)
