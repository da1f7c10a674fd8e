"""Training the Show-and-Tell captioner: teacher forcing with cross-entropy over the words.

Each epoch pairs every image with one of its reference captions at random; Adam; the loss is
averaged over the non-pad target words. Seeded by ``CaptionerConfig.seed``, so the same seed
gives the same model on CPU::

    model, history = train_captioner(images, references, CaptionerConfig(epochs=20))
    assert_loss_fell(history)
"""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from esd_lib.core.fitting import TrainingRun, fit_epochs, optimizer_step
from esd_lib.core.runtime import default_device, seed_everything
from esd_lib.describers.decoder import BOS_ID, EOS_ID, PAD_ID, Vocabulary
from esd_lib.describers.show_and_tell import CaptionerConfig, ShowAndTell, check_images, num_parameters


def start_training(images, targets, what: str, seed: int) -> tuple[torch.Tensor, np.random.Generator]:
    """The start of a describer model's training: ``images`` as a uint8 tensor (:func:`check_images`),
    one entry of ``targets`` (``what``: "reference lists", ...) per image or a ValueError, torch and
    numpy seeded with ``seed`` (:func:`esd_lib.core.runtime.seed_everything`), and the training's own
    generator (shuffling, picking references)."""
    images = check_images(images)
    if len(targets) != len(images):
        raise ValueError(f"{len(images)} images but {len(targets)} {what}")
    seed_everything(seed)
    return images, np.random.default_rng(seed)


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
    images = check_images(images)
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


def _train_epoch(model: ShowAndTell, opt, images: torch.Tensor, table: np.ndarray, counts: np.ndarray,
                 rng: np.random.Generator, config: CaptionerConfig, tick) -> float:
    """One pass in random order, one random reference per image; returns the mean batch loss."""
    n = len(images)
    order = rng.permutation(n)
    pick = (rng.random(n) * counts).astype(np.int64)  # reference index per image, < its count
    total = 0.0
    for s in range(0, n, config.batch_size):
        b = order[s : s + config.batch_size]
        loss = _batch_loss(model, images[torch.from_numpy(b)], table[b, pick[b]])
        total += optimizer_step(model, opt, loss, config.grad_clip) * len(b)
        tick()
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
    images, rng = start_training(images, references, "reference lists", config.seed)
    vocab = Vocabulary.build((c for refs in references for c in refs), config.min_word_count)
    table, counts = encode_references(references, vocab, config.max_len)
    model = ShowAndTell(vocab, config).to(default_device(device))
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = {"train_loss": [], "val_loss": [], "images_per_s": [], "epoch_s": [],
               "num_parameters": num_parameters(model), "vocab_size": len(vocab)}
    run = TrainingRun(None, {}, model, opt)  # the shipped file is written by tools/, not resumed

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0 = time.perf_counter()
        loss = _train_epoch(model, opt, images, table, counts, rng, config, tick)
        dt = time.perf_counter() - t0
        history["train_loss"].append(loss)
        history["epoch_s"].append(dt)
        history["images_per_s"].append(len(images) / dt)

    held_out = (lambda: {"val_loss": evaluate_loss(model, *val)}) if val is not None else None
    fit_epochs(run, config, history, one_epoch, held_out, "captioner", -(-len(images) // config.batch_size),
               progress)
    return model.eval(), history


def assert_loss_fell(history: dict, key: str = "train_loss", min_drop: float = 0.1) -> None:
    """Raise AssertionError unless ``history[key]`` fell by at least ``min_drop`` (relative) overall."""
    losses = history.get(key) or []
    if len(losses) < 2:
        raise AssertionError(f"need at least 2 epochs of {key!r} to check it fell, got {len(losses)}")
    first, last = losses[0], losses[-1]
    if not np.isfinite(last) or last > first * (1.0 - min_drop):
        raise AssertionError(f"{key} did not fall by {min_drop:.0%}: {first:.4f} -> {last:.4f}")
