"""Training the segmenter of :mod:`esd_lib.perception.segmentation`: weighted per-pixel cross-entropy.

Each class's loss weight is its pixel frequency in the training maps to the power
``-class_weight_power`` (inverse square root by default), normalised to a pixel-weighted mean of
one and clipped, so that a soap bottle of 20 pixels counts for mIoU and walls do not drown it.
Adam with a one-cycle learning rate (warm-up, cosine decay), random left-right flips. Seeded by
``SegmenterConfig.seed`` with torch's deterministic algorithms, so the same seed gives the same
model on CPU::

    model, history = train_segmenter(views.rgb, views.class_ids, SegmenterConfig(epochs=4))
"""
from __future__ import annotations

import math
import time

import numpy as np
import torch
import torch.nn.functional as F

from esd_lib.core.fitting import TrainingRun, fit_epochs, optimizer_step
from esd_lib.core.runtime import default_device, seed_everything
from esd_lib.perception.segmentation import (
    NUM_SEG_CLASSES,
    Segmenter,
    SegmenterConfig,
    as_uint8_images,
    num_parameters,
    predict_classes,
    segmentation_metrics,
)


def class_weights(class_ids, config: SegmenterConfig) -> np.ndarray:
    """float32 (51,) loss weight per class from the training maps; 0 for classes never seen."""
    counts = np.bincount(np.asarray(class_ids).reshape(-1), minlength=NUM_SEG_CLASSES)[:NUM_SEG_CLASSES]
    freq = counts / max(counts.sum(), 1)
    weights = np.zeros(NUM_SEG_CLASSES, dtype=np.float64)
    seen = counts > 0
    weights[seen] = freq[seen] ** -config.class_weight_power
    weights /= (weights * freq).sum()  # pixel-weighted mean 1: the loss keeps its scale
    return np.minimum(weights, config.max_class_weight).astype(np.float32)


def learning_rate(step: int, total: int, config: SegmenterConfig) -> float:
    """One-cycle schedule: linear warm-up to ``config.lr``, then cosine decay to 1% of it."""
    warm = max(1, int(round(config.warmup * total)))
    if step < warm:
        return config.lr * (step + 1) / warm
    t = (step - warm) / max(1, total - warm)
    return config.lr * (0.01 + 0.99 * 0.5 * (1 + math.cos(math.pi * min(t, 1.0))))


def train_segmenter(images, class_ids, config: SegmenterConfig | None = None, val=None, device=None,
                    progress: bool = True) -> tuple[Segmenter, dict]:
    """Train a segmenter on uint8 RGB ``images`` (N, S, S, 3) and their uint8 class maps (N, S, S).

    ``val`` = (images, class_ids) adds the validation mIoU and pixel accuracy after each epoch.
    Returns the model (eval mode) and a JSON-able history: per epoch ``train_loss``, ``val_mIoU``,
    ``val_pixel_accuracy``, ``epoch_s``; ``num_parameters``, ``class_weights``, ``num_images``.
    """
    config = config or SegmenterConfig()
    images = as_uint8_images(images)
    labels = torch.as_tensor(np.asarray(class_ids))
    if labels.shape != images.shape[:3]:
        raise ValueError(f"class maps of shape {tuple(labels.shape)} do not match images {tuple(images.shape)}")
    if len(images) == 0:
        raise ValueError("no training images")
    seed_everything(config.seed)
    rng = np.random.default_rng(config.seed)
    device = default_device(device)
    model = Segmenter(config).to(device)
    weights = class_weights(labels.numpy(), config)
    weight_t = torch.from_numpy(weights).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    history = {"train_loss": [], "val_mIoU": [], "val_pixel_accuracy": [], "epoch_s": [],
               "num_parameters": num_parameters(model), "num_images": len(images),
               "class_weights": [round(float(w), 4) for w in weights]}
    steps = -(-len(images) // config.batch_size)
    total = config.epochs * steps
    run = TrainingRun(None, {}, model, opt)  # the shipped file is written by tools/, not resumed

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0 = time.perf_counter()
        order = rng.permutation(len(images))
        flips = rng.random(len(images)) < 0.5 if config.flip else np.zeros(len(images), dtype=bool)
        loss_sum = 0.0
        for k, s in enumerate(range(0, len(images), config.batch_size)):
            b = torch.from_numpy(order[s:s + config.batch_size])
            x, y = images[b], labels[b].long()
            flip = torch.from_numpy(flips[b.numpy()])
            if flip.any():  # mirror the chosen images and their maps along the width axis
                x = torch.where(flip.view(-1, 1, 1, 1), x.flip(2), x)
                y = torch.where(flip.view(-1, 1, 1), y.flip(2), y)
            for group in opt.param_groups:
                group["lr"] = learning_rate(epoch * steps + k, total, config)
            with torch.autocast(device.type, dtype=torch.bfloat16, enabled=config.bf16):
                logits = model(x)
            loss = F.cross_entropy(logits.float(), y.to(device), weight=weight_t)
            loss_sum += optimizer_step(model, opt, loss) * len(b)
            tick()
        history["train_loss"].append(loss_sum / len(images))
        history["epoch_s"].append(time.perf_counter() - t0)

    def held_out() -> dict:
        scores = segmentation_metrics(predict_classes(model, val[0]), val[1])
        return {"val_mIoU": scores["mIoU"], "val_pixel_accuracy": scores["pixel_accuracy"]}

    fit_epochs(run, config, history, one_epoch, held_out if val is not None else None, "segmenter", steps, progress)
    return model.eval(), history
