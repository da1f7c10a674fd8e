"""A small Show-and-Tell captioner (Vinyals et al. 2015): CNN image embedding -> LSTM -> words.

The paper's description operator U(I) is "a pre-trained caption model". This module is the kit's
own, small enough to train on a CPU in minutes on 64x64 renders:

* a 5-block CNN (stride-2 conv 3x3, batch norm, ReLU; about 190k parameters) pools an image
  to one vector, projected to the word-embedding size;
* that image embedding is the LSTM's **first input only** (as in Show and Tell), then
  ``<bos>`` and the caption words follow; the LSTM outputs project to vocabulary logits.

This module holds the vocabulary, the settings, the network and decoding (greedy or beam
search, batched over images); training is in :mod:`esd_lib.captions.training` and the files in
:mod:`esd_lib.captions.files`::

    caption_images(model, images[:4], method="beam")   # ['a bedroom with a bed', ...]
"""
from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass, fields
from typing import Iterable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.captions.words import tokenize

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(4)


# ----------------------------------------------------------------------------- vocabulary
class Vocabulary:
    """Word <-> id table; ids 0..3 are ``<pad>``, ``<bos>``, ``<eos>``, ``<unk>``."""

    def __init__(self, words: Sequence[str]):
        words = list(words)
        if tuple(words[:4]) != SPECIALS:
            raise ValueError(f"a vocabulary must start with {SPECIALS}, got {words[:4]}")
        if len(set(words)) != len(words):
            raise ValueError("duplicate words in vocabulary")
        self.words = words
        self.index = {w: i for i, w in enumerate(words)}

    @classmethod
    def build(cls, captions: Iterable[str], min_count: int = 1) -> "Vocabulary":
        """Words seen at least ``min_count`` times, most frequent first (ties alphabetical)."""
        counts = Counter(w for c in captions for w in tokenize(c))
        kept = sorted((w for w, n in counts.items() if n >= min_count), key=lambda w: (-counts[w], w))
        return cls([*SPECIALS, *kept])

    def __len__(self) -> int:
        return len(self.words)

    def __eq__(self, other) -> bool:
        return isinstance(other, Vocabulary) and self.words == other.words

    def encode(self, caption: str) -> list[int]:
        """Word ids of ``caption`` (no ``<bos>``/``<eos>``); unknown words -> ``<unk>``."""
        return [self.index.get(w, UNK_ID) for w in tokenize(caption)]

    def decode(self, ids: Iterable[int]) -> str:
        """The words of ``ids`` up to the first ``<eos>``, ``<pad>``/``<bos>`` skipped."""
        out = []
        for i in ids:
            i = int(i)
            if i == EOS_ID:
                break
            if i not in (PAD_ID, BOS_ID):
                out.append(self.words[i])
        return " ".join(out)

    def to_json(self) -> list[str]:
        return list(self.words)

    @classmethod
    def from_json(cls, words: list[str]) -> "Vocabulary":
        return cls(words)


# ----------------------------------------------------------------------------- config
class JsonSettings:
    """``to_json``/``from_json`` of a describer's settings dataclass, stored in its model file:
    tuples are written as lists and read back as tuples; keys of fields dropped in later versions
    are ignored."""

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_json(cls, d: dict):
        names = {f.name for f in fields(cls)}
        return cls(**{k: tuple(v) if isinstance(getattr(cls, k, None), tuple) else v
                      for k, v in d.items() if k in names})


@dataclass
class CaptionerConfig(JsonSettings):
    """Hyperparameters of the captioner and its training (one place, cleanrl style)."""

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
    lr: float = 2e-3
    """Adam learning rate"""
    weight_decay: float = 0.0
    """Adam L2 weight decay"""
    grad_clip: float = 5.0
    """clip the gradient norm to this (LSTMs occasionally spike); 0 disables"""
    batch_size: int = 128
    """images per optimisation step"""
    epochs: int = 20
    """passes over the training images (one random reference per image per pass)"""
    seed: int = 0
    """seeds model initialisation, dropout, shuffling and reference sampling"""
    deterministic: bool = True
    """use torch's deterministic algorithms while training (cheap on CPU)"""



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


def word_step(embed: nn.Embedding, lstm: nn.LSTM, out: nn.Linear, tokens: torch.Tensor, state):
    """One step of an embedding + LSTM + output word decoder (the captioner's and
    :class:`esd_lib.captions.decoder.WordDecoder`'s): tokens (B,) -> (log-probabilities (B, V), state)."""
    h, state = lstm(embed(tokens).unsqueeze(1), state)
    logp = F.log_softmax(out(h[:, 0]), dim=-1)
    # Never emit <pad> or <bos>: they are not words.
    logp[:, PAD_ID] = -float("inf")
    logp[:, BOS_ID] = -float("inf")
    return logp, state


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
def greedy_ids(model, images: torch.Tensor, max_len: int) -> torch.Tensor:
    """Greedy word ids (B, <= max_len); after <eos> a row holds <pad>.

    ``model`` is any decoder with ``start(inputs) -> state``, ``step(tokens, state)`` and
    ``device`` (the captioner, or the word decoder of :mod:`esd_lib.captions.decoder`).
    """
    state = model.start(images)
    b = len(images)
    tokens = torch.full((b,), BOS_ID, dtype=torch.long, device=model.device)
    done = torch.zeros(b, dtype=torch.bool, device=model.device)
    out = []
    for _ in range(max_len):
        logp, state = model.step(tokens, state)
        tokens = logp.argmax(dim=-1).masked_fill(done, PAD_ID)
        out.append(tokens)
        done |= tokens == EOS_ID
        if done.all():
            break
    return torch.stack(out, dim=1)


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
