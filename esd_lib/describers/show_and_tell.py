"""A small Show-and-Tell captioner (Vinyals et al. 2015): CNN image embedding -> LSTM -> words.

The paper's description operator U(I) is "a pre-trained caption model". This module is the kit's
own, small enough to train on a CPU in minutes on 64x64 renders:

* a 5-block CNN (stride-2 conv 3x3, batch norm, ReLU; about 190k parameters) pools an image
  to one vector, projected to the word-embedding size;
* that image embedding is the LSTM's **first input only** (as in Show and Tell), then
  ``<bos>`` and the caption words follow; the LSTM outputs project to vocabulary logits.

This module holds the settings, the network, decoding (greedy or beam search, batched over
images), the captioner's files and :class:`ShowAndTellDescriber`, the model as a
:class:`~esd_lib.describers.interface.Describer`. The vocabulary and the greedy loop are the
describers' shared text decoder (:mod:`esd_lib.describers.decoder`), the file layout their shared
helper (:mod:`esd_lib.describers.files`); training is in
:mod:`esd_lib.describers.show_and_tell_training`::

    caption_images(model, images[:4], method="beam")   # ['a bedroom with a bed', ...]
    save_captioner("captioner.pt", model, report={"history": history})
    model, meta = load_captioner("captioner.pt")
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.core.cache import REPO
from esd_lib.core.checkpoints import CheckpointError, state_dict_sha256
from esd_lib.core.runtime import default_device
from esd_lib.describers.decoder import BOS_ID, EOS_ID, PAD_ID, Vocabulary, greedy_ids, word_step
from esd_lib.describers.files import TrainingSettings, describer_key, file_fingerprint, load_model_file, save_model_file
from esd_lib.describers.interface import Description, as_images

#: The shipped captioner weights (made by ``tools/train_captioner.py``, see data/README.md).
DEFAULT_CAPTIONER = REPO / "data" / "captioner" / "show_and_tell.pt"
FILE_FORMAT = "esd-show-and-tell"
FILE_VERSION = 2  # 2: the kit's checkpoint layout ("model" + "meta")


# ----------------------------------------------------------------------------- config
@dataclass
class CaptionerConfig(TrainingSettings):
    """Hyperparameters of the captioner and its training (one place, cleanrl style; the optimisation
    settings are those of :class:`~esd_lib.describers.files.TrainingSettings`)."""

    image_size: int = 64
    """side of the square uint8 RGB images the CNN sees; other sizes are resized to it"""
    cnn_widths: tuple[int, ...] = (16, 32, 64, 96, 128)
    """output channels of the conv blocks; each block halves the resolution"""
    embed_size: int = 256
    """size of the word embeddings and of the projected image embedding (the LSTM input)"""
    hidden_size: int = 256
    """LSTM hidden size"""
    dropout: float = 0.3
    """dropout on the LSTM inputs and outputs (training only)"""
    min_word_count: int = 2
    """words rarer than this in the training references become <unk>"""
    max_len: int = 16
    """longest caption in words: training references are cut to it, decoding stops at it"""
    batch_size: int = 128
    epochs: int = 20  # one random reference per image per pass


# ----------------------------------------------------------------------------- model
def conv_block(c_in: int, c_out: int) -> nn.Sequential:
    """Stride-2 conv 3x3 (no bias), batch norm, ReLU: halves the resolution (shared by the kit's describers)."""
    # A stride-2 conv halves the resolution: about 5x faster on CPU than conv + max pool at
    # full resolution, which matters when training on a laptop.
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),  # bias is redundant before batch norm
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class ShowAndTell(nn.Module):
    """CNN encoder + LSTM decoder. ``vocab`` and ``config`` ride along as plain attributes."""

    def __init__(self, vocab: Vocabulary, config: CaptionerConfig):
        super().__init__()
        self.vocab, self.config = vocab, config
        widths = (3, *config.cnn_widths)
        self.cnn = nn.Sequential(*[conv_block(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.image_proj = nn.Linear(widths[-1], config.embed_size)
        self.embed = nn.Embedding(len(vocab), config.embed_size, padding_idx=PAD_ID)
        self.lstm = nn.LSTM(config.embed_size, config.hidden_size, batch_first=True)
        self.drop = nn.Dropout(config.dropout)
        self.out = nn.Linear(config.hidden_size, len(vocab))
        # Fixed normalisation of uint8 pixels, so callers pass raw renders.
        self.register_buffer("pixel_mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1), persistent=False)

    @property
    def device(self) -> torch.device:
        return self.out.weight.device

    def encode_images(self, images: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, 3) -> image embeddings (B, E)."""
        x = images.to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        size = self.config.image_size
        if x.shape[-2:] != (size, size):
            x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
        x = (x - self.pixel_mean) / self.pixel_std
        feats = self.cnn(x).mean(dim=(2, 3))  # global average pool: (B, C)
        return self.image_proj(feats)

    def forward(self, images: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits. images uint8 (B, H, W, 3); tokens (B, T) = <bos> w1..wn <eos> <pad>..

        LSTM inputs are [image, <bos>, w1, ..., w_{T-2}]; outputs after <bos>.. predict tokens[:, 1:].
        Returns logits (B, T-1, V).
        """
        img = self.encode_images(images).unsqueeze(1)                    # (B, 1, E)
        words = self.embed(tokens[:, :-1].to(self.device))                # (B, T-1, E)
        h, _ = self.lstm(self.drop(torch.cat([img, words], dim=1)))       # (B, T, H)
        return self.out(self.drop(h[:, 1:]))                              # (B, T-1, V)

    def start(self, images: torch.Tensor):
        """LSTM state after reading the image embedding: (h, c), each (1, B, H)."""
        _, state = self.lstm(self.encode_images(images).unsqueeze(1))
        return state

    def step(self, tokens: torch.Tensor, state):
        """One decoding step. tokens (B,) -> (log-probabilities (B, V), new state)."""
        return word_step(self.embed, self.lstm, self.out, tokens, state)


def num_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def check_images(images) -> torch.Tensor:
    """Images as a uint8 (N, H, W, 3) CPU tensor (no copy when already one)."""
    if torch.is_tensor(images):
        t = images.cpu()
    else:
        arr = np.asarray(images)
        # torch cannot wrap read-only (e.g. memory-mapped) or negatively strided arrays
        t = torch.from_numpy(arr if arr.flags.writeable and arr.flags.c_contiguous else arr.copy())
    if t.dtype != torch.uint8 or t.ndim != 4 or t.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (N, H, W, 3), got {tuple(t.shape)} {t.dtype}")
    return t


# ----------------------------------------------------------------------------- decoding
@torch.no_grad()
def _beam_ids(model: ShowAndTell, images: torch.Tensor, beam_size: int, max_len: int) -> torch.Tensor:
    """Best beam's word ids (B, <= max_len) by total log-probability (no length normalisation)."""
    b, k = len(images), beam_size
    h, c = model.start(images)
    state = (h.repeat_interleave(k, dim=1), c.repeat_interleave(k, dim=1))  # (1, B*K, H)
    dev = model.device
    tokens = torch.full((b * k,), BOS_ID, dtype=torch.long, device=dev)
    scores = torch.full((b, k), -float("inf"), device=dev)
    scores[:, 0] = 0.0  # start from one live beam so the K beams are distinct
    done = torch.zeros(b * k, dtype=torch.bool, device=dev)
    seqs = torch.empty((b * k, 0), dtype=torch.long, device=dev)
    for _ in range(max_len):
        logp, state = model.step(tokens, state)                    # (B*K, V)
        v = logp.shape[-1]
        # A finished beam may only continue with <pad>, at no cost, so it keeps its score.
        logp[done] = -float("inf")
        logp[done, PAD_ID] = 0.0
        total = (scores.view(-1, 1) + logp).view(b, k * v)
        scores, flat = total.topk(k, dim=1)                       # (B, K)
        src = (torch.arange(b, device=dev).view(-1, 1) * k + flat // v).view(-1)
        tokens = (flat % v).view(-1)
        seqs = torch.cat([seqs[src], tokens.view(-1, 1)], dim=1)
        state = (state[0][:, src], state[1][:, src])
        done = done[src] | (tokens == EOS_ID)
        if done.all():
            break
    best = scores.argmax(dim=1) + torch.arange(b, device=dev) * k
    return seqs[best]


def _decode_all(model: ShowAndTell, images, batch: int, fn, **kw) -> list[str]:
    images = check_images(images)
    was_training = model.training
    model.eval()
    out = []
    for s in range(0, len(images), batch):
        out.extend(model.vocab.decode(row) for row in fn(model, images[s : s + batch], **kw).tolist())
    model.train(was_training)
    return out


def greedy_decode(model: ShowAndTell, images, max_len: int | None = None, batch: int = 512) -> list[str]:
    """Greedy captions of uint8 (N, H, W, 3) images: N strings."""
    return _decode_all(model, images, batch, greedy_ids, max_len=max_len or model.config.max_len)


def beam_search(model: ShowAndTell, images, beam_size: int = 3, max_len: int | None = None,
                batch: int = 512) -> list[str]:
    """Beam-search captions of uint8 (N, H, W, 3) images: N strings. beam_size=1 equals greedy."""
    if beam_size < 1:
        raise ValueError(f"beam_size must be >= 1, got {beam_size}")
    return _decode_all(model, images, batch, _beam_ids, beam_size=beam_size,
                       max_len=max_len or model.config.max_len)


def caption_images(model: ShowAndTell, images, method: str = "greedy", batch: int = 512,
                   beam_size: int = 3, max_len: int | None = None) -> list[str]:
    """Captions of uint8 (N, H, W, 3) images by ``method`` "greedy" or "beam"."""
    if method == "greedy":
        return greedy_decode(model, images, max_len=max_len, batch=batch)
    if method == "beam":
        return beam_search(model, images, beam_size=beam_size, max_len=max_len, batch=batch)
    raise ValueError(f"method must be 'greedy' or 'beam', got {method!r}")


# ----------------------------------------------------------------------------- files
class CaptionerFileError(CheckpointError):
    """A captioner file is missing, corrupt, or not a captioner file of this kit."""


def save_captioner(path, model: ShowAndTell, report: dict | None = None, half: bool = True) -> Path:
    """Write weights (float16 when ``half``) + vocabulary, settings and ``report`` to ``path`` atomically."""
    return save_model_file(path, model, FILE_FORMAT, FILE_VERSION, report, half)


def load_captioner(path, device=None) -> tuple[ShowAndTell, dict]:
    """(model in eval mode on ``device``, metadata) of a file written by :func:`save_captioner`."""
    return load_model_file(path, ShowAndTell, CaptionerConfig, FILE_FORMAT, FILE_VERSION,
                           "python tools/train_captioner.py",
                           CaptionerFileError, device)


# ----------------------------------------------------------------------------- describer
class ShowAndTellDescriber:
    """The kit's Show-and-Tell captioner as a :class:`~esd_lib.describers.interface.Describer`.

    ``source`` is a file written by :func:`save_captioner`, or a trained
    :class:`ShowAndTell` model (its ``vocab`` is used unless ``vocab`` is given).
    """

    dense = False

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
            weights = file_fingerprint(source)
        self.model.eval()
        self.method, self.beam_size, self.batch = method, beam_size, batch
        self.max_len = max_len or self.model.config.max_len
        self.name = "show-and-tell-" + ("greedy" if method == "greedy" else f"beam{beam_size}")
        settings = {"method": method, "beam_size": beam_size if method == "beam" else None,
                    "max_len": self.max_len, "vocab": self.model.vocab.to_json()}
        self.key = describer_key(self.name, weights, settings)

    def describe(self, images) -> list[Description]:
        captions = caption_images(self.model, as_images(images), method=self.method, batch=self.batch,
                                      beam_size=self.beam_size, max_len=self.max_len)
        return [Description(c) for c in captions]

    def __repr__(self) -> str:
        return f"ShowAndTellDescriber(name={self.name!r}, key={self.key!r})"
