"""A small Show-and-Tell captioner (Vinyals et al. 2015): CNN image embedding -> LSTM -> words.

The paper's description operator U(I) is "a pre-trained caption model". This module is the kit's
own, small enough to train on a CPU in minutes on 64x64 renders:

* a 5-block CNN (stride-2 conv 3x3, batch norm, ReLU; about 190k parameters) pools an image
  to one vector, projected to the word-embedding size;
* that image embedding is the LSTM's **first input only** (as in Show and Tell), then
  ``<bos>`` and the caption words follow; the LSTM outputs project to vocabulary logits.

Training is teacher forcing with cross-entropy over the words (pads ignored) and Adam; each epoch
picks one of an image's reference captions at random. Decoding is greedy or beam search, both
batched over images. This module holds the vocabulary, config, model, training and decoding;
saving, loading and hashing captioner files (``torch.load(weights_only=True)``-safe state dicts)
are in :mod:`esd_lib.captioner_io`, whose names (``save_captioner``, ``load_captioner``,
``weights_sha256``, ``CaptionerFileError``, ``FILE_FORMAT``, ``FILE_VERSION``) are re-exported
here.

Typical use::

    model, history = train_captioner(images, references, CaptionerConfig(epochs=20))
    assert_loss_fell(history)
    caption_images(model, images[:4], method="beam")   # ['a bedroom with a bed', ...]
    save_captioner("captioner.pt", model, model.vocab, model.config, report={"history": history})
    model, vocab, meta = load_captioner("captioner.pt")
"""
from __future__ import annotations

import contextlib
import re
import time
from collections import Counter
from dataclasses import asdict, dataclass, fields
from typing import Iterable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from tqdm.auto import tqdm

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(4)
_WORD = re.compile(r"[a-z]+")


# ----------------------------------------------------------------------------- vocabulary
def tokenize(caption: str) -> list[str]:
    """Lower-cased words of ``caption``: apostrophes dropped ("don't" -> "dont"), split on non-letters."""
    return _WORD.findall(caption.lower().replace("\u2019", "").replace("'", ""))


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
@dataclass
class CaptionerConfig:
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

    def to_json(self) -> dict:
        d = asdict(self)
        d["cnn_widths"] = list(self.cnn_widths)
        return d

    @classmethod
    def from_json(cls, d: dict) -> "CaptionerConfig":
        known = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if k in known}  # tolerate fields dropped in later versions
        if "cnn_widths" in d:
            d["cnn_widths"] = tuple(d["cnn_widths"])
        return cls(**d)


# ----------------------------------------------------------------------------- model
def _conv_block(c_in: int, c_out: int) -> nn.Sequential:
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
        self.cnn = nn.Sequential(*[_conv_block(a, b) for a, b in zip(widths[:-1], widths[1:])])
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
        h, state = self.lstm(self.embed(tokens).unsqueeze(1), state)
        logp = F.log_softmax(self.out(h[:, 0]), dim=-1)
        # Never emit <pad> or <bos>: they are not words.
        logp[:, PAD_ID] = -float("inf")
        logp[:, BOS_ID] = -float("inf")
        return logp, state


def num_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def default_device(device=None) -> torch.device:
    """``device`` if given, else CUDA when available, else CPU."""
    if device is not None:
        return torch.device(device)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


# ----------------------------------------------------------------------------- training
def _check_images(images) -> torch.Tensor:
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


def encode_references(references: Sequence[Sequence[str]], vocab: Vocabulary, max_len: int):
    """Token table of all references: (N, R, max_len + 2) int64 and per-image counts (N,).

    Row = <bos> w1..wn <eos> <pad>.., words cut to ``max_len``; R = most references of any image.
    """
    if any(len(refs) == 0 for refs in references):
        raise ValueError("every image needs at least one reference caption")
    r_max = max(len(refs) for refs in references)
    table = np.full((len(references), r_max, max_len + 2), PAD_ID, dtype=np.int64)
    for i, refs in enumerate(references):
        for j, caption in enumerate(refs):
            ids = [BOS_ID, *vocab.encode(caption)[:max_len], EOS_ID]
            table[i, j, : len(ids)] = ids
    return table, np.array([len(r) for r in references], dtype=np.int64)


def _trim(tokens: np.ndarray) -> np.ndarray:
    """Drop all-pad columns at the end of a (B, T) token batch (shorter LSTM runs)."""
    used = int((tokens != PAD_ID).sum(axis=1).max())
    return tokens[:, :used]


def _batch_loss(model: ShowAndTell, images: torch.Tensor, tokens: np.ndarray) -> torch.Tensor:
    """Mean cross-entropy over the non-pad target words of one batch."""
    tokens = torch.from_numpy(_trim(tokens)).to(model.device)
    logits = model(images, tokens)
    return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), tokens[:, 1:].reshape(-1), ignore_index=PAD_ID)


@torch.no_grad()
def evaluate_loss(model: ShowAndTell, images, references, batch: int = 512) -> float:
    """Teacher-forced cross-entropy per word over every (image, reference) pair."""
    images = _check_images(images)
    table, counts = encode_references(references, model.vocab, model.config.max_len)
    was_training = model.training
    model.eval()
    total, words = 0.0, 0
    for j in range(table.shape[1]):  # reference slot j of every image that has one
        idx = np.flatnonzero(counts > j)
        for s in range(0, len(idx), batch):
            b = idx[s : s + batch]
            tok = table[b, j]
            n = int((tok[:, 1:] != PAD_ID).sum())
            total += _batch_loss(model, images[torch.from_numpy(b)], tok).item() * n
            words += n
    model.train(was_training)
    return total / max(words, 1)


@contextlib.contextmanager
def _deterministic(enabled: bool):
    """Turn on torch's deterministic algorithms for the block, then restore the previous setting."""
    prev = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    if enabled:
        torch.use_deterministic_algorithms(True, warn_only=True)  # warn, not fail, on CUDA-only gaps
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(prev, warn_only=prev_warn)


def _train_epoch(model: ShowAndTell, opt, images: torch.Tensor, table: np.ndarray, counts: np.ndarray,
                 rng: np.random.Generator, config: CaptionerConfig, bar) -> float:
    """One pass in random order, one random reference per image; returns the mean batch loss."""
    model.train()
    n = len(images)
    order = rng.permutation(n)
    pick = (rng.random(n) * counts).astype(np.int64)  # reference index per image, < its count
    total = 0.0
    for s in range(0, n, config.batch_size):
        b = order[s : s + config.batch_size]
        loss = _batch_loss(model, images[torch.from_numpy(b)], table[b, pick[b]])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        if config.grad_clip > 0:
            nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        opt.step()
        total += loss.item() * len(b)
        bar.update(1)
    return total / n


def train_captioner(images, references: Sequence[Sequence[str]], config: CaptionerConfig | None = None,
                    val=None, device=None, progress: bool = True) -> tuple[ShowAndTell, dict]:
    """Train a captioner. images uint8 (N, S, S, 3); references: N lists of caption strings.

    The vocabulary is built from ``references``. ``val`` = (images, references) adds a validation
    loss per epoch. Seeds torch's global RNG with ``config.seed`` (so the same seed gives the same
    model on CPU). Returns the model (eval mode, ``model.vocab`` set) and a JSON-able history:
    per epoch ``train_loss``, ``val_loss``, ``images_per_s``, ``epoch_s``; ``num_parameters``,
    ``vocab_size``.
    """
    config = config or CaptionerConfig()
    images = _check_images(images)
    if len(references) != len(images):
        raise ValueError(f"{len(images)} images but {len(references)} reference lists")
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    vocab = Vocabulary.build((c for refs in references for c in refs), config.min_word_count)
    table, counts = encode_references(references, vocab, config.max_len)
    model = ShowAndTell(vocab, config).to(default_device(device))
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = {"train_loss": [], "val_loss": [], "images_per_s": [], "epoch_s": [],
               "num_parameters": num_parameters(model), "vocab_size": len(vocab)}
    steps = -(-len(images) // config.batch_size)
    bar = tqdm(total=config.epochs * steps, desc="captioner", disable=not progress)
    with _deterministic(config.deterministic):
        for epoch in range(config.epochs):
            t0 = time.perf_counter()
            loss = _train_epoch(model, opt, images, table, counts, rng, config, bar)
            dt = time.perf_counter() - t0
            history["train_loss"].append(loss)
            history["epoch_s"].append(dt)
            history["images_per_s"].append(len(images) / dt)
            postfix = {"epoch": epoch + 1, "loss": f"{loss:.3f}"}
            if val is not None:
                history["val_loss"].append(evaluate_loss(model, *val))
                postfix["val"] = f"{history['val_loss'][-1]:.3f}"
            bar.set_postfix(postfix)
    bar.close()
    return model.eval(), history


def assert_loss_fell(history: dict, key: str = "train_loss", min_drop: float = 0.1) -> None:
    """Raise AssertionError unless ``history[key]`` fell by at least ``min_drop`` (relative) overall."""
    losses = history.get(key) or []
    if len(losses) < 2:
        raise AssertionError(f"need at least 2 epochs of {key!r} to check it fell, got {len(losses)}")
    first, last = losses[0], losses[-1]
    if not np.isfinite(last) or last > first * (1.0 - min_drop):
        raise AssertionError(f"{key} did not fall by {min_drop:.0%}: {first:.4f} -> {last:.4f}")


# ----------------------------------------------------------------------------- decoding
@torch.no_grad()
def _greedy_ids(model: ShowAndTell, images: torch.Tensor, max_len: int) -> torch.Tensor:
    """Greedy word ids (B, <= max_len); after <eos> a row holds <pad>."""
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
    images = _check_images(images)
    was_training = model.training
    model.eval()
    out = []
    for s in range(0, len(images), batch):
        out.extend(model.vocab.decode(row) for row in fn(model, images[s : s + batch], **kw).tolist())
    model.train(was_training)
    return out


def greedy_decode(model: ShowAndTell, images, max_len: int | None = None, batch: int = 512) -> list[str]:
    """Greedy captions of uint8 (N, H, W, 3) images: N strings."""
    return _decode_all(model, images, batch, _greedy_ids, max_len=max_len or model.config.max_len)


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


# Re-exported from esd_lib.captioner_io (last, because that module imports the model classes above).
from .captioner_io import (  # noqa: E402, F401
    FILE_FORMAT,
    FILE_VERSION,
    CaptionerFileError,
    load_captioner,
    save_captioner,
    weights_sha256,
)
