"""An optional adapter for a Hugging Face image captioner as a :class:`~esd_lib.describers.interface.Describer`.

:class:`HFDescriber` loads BLIP, ViT-GPT2 or any ``VisionEncoderDecoderModel`` saved in a **local**
folder (``save_pretrained`` output); it never downloads anything. Needs ``pip install esd-kit[hf]``.
"""
from __future__ import annotations

from pathlib import Path

import torch

from esd_lib.core.cache import folder_sha256
from esd_lib.core.runtime import default_device
from esd_lib.describers.files import describer_key
from esd_lib.describers.interface import Description, as_images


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

    dense = False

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
            self._key = describer_key(self.name, folder_sha256(self.path)[:16], settings)
        return self._key

    @torch.no_grad()
    def describe(self, images) -> list[Description]:
        images = as_images(images)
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
