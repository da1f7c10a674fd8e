"""The kit's PSPNet stand-in: a small network that predicts the class map of a render.

The paper feeds its navigation policy a class segmentation predicted by a trained PSPNet (Zhao
et al. 2017) rather than the simulator's exact labels. :class:`Segmenter` is a small
fully-convolutional network in that spirit, small enough to train on a CPU:

* an encoder of four stages (full, 1/2, 1/4 and 1/8 resolution; two 3x3 conv + batch norm +
  ReLU each, stride 2 on entering a stage), then residual blocks at 1/8 resolution;
* a **pyramid pooling module** on the 1/8 features: average pools to 1x1, 2x2 and 4x4 bins,
  each reduced by a 1x1 conv, upsampled and concatenated with the features (global and regional
  context: a white box low in a bathroom is a bathtub, high up a ceiling);
* a decoder that upsamples back to full resolution with a skip connection from each encoder
  stage (small objects, a few pixels at 64 px, need the full-resolution detail), then a 1x1
  conv to the 51 class logits.

The shipped weights (about 1M parameters, 2 MiB in float16) reach mIoU 0.72 and pixel accuracy
0.97 on every viewpoint of the paper preset's val/test rooms; tiny objects (toilet paper, light
switches: a few pixels at 64 px) are the weakest classes.

This module holds the settings, the network, prediction, the metrics (exact, through a
confusion matrix), the weights files and the per-room cache of predicted class maps; training
is in :mod:`esd_lib.perception.segmentation_training`, the shipped weights are made by
``python tools/train_segmenter.py`` (``data/segmenter/REPORT.md``)::

    views = views_file("FloorPlan26", load_config("paper").render)  # esd_lib.renders.views
    classes = load_predicted_classes(views)                          # uint8 (V, S, S)
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.core.cache import REPO, content_key, file_sha256, get_or_build, key_hash
from esd_lib.core.checkpoints import CheckpointError, JsonSettings, load_model_file, save_model_file
from esd_lib.core.runtime import default_device
from esd_lib.renders.views import ViewsFile
from esd_lib.sim import CLASS_NAMES

NUM_SEG_CLASSES = len(CLASS_NAMES)
DEFAULT_SEGMENTER = REPO / "data" / "segmenter" / "segmenter.pt"
FILE_FORMAT = "esd-segmenter"
FILE_VERSION = 1
PREDICTIONS_FORMAT = 1  # bump when the layout of the prediction cache files changes
RETRAIN = "retrain it with `python tools/train_segmenter.py` (data/segmenter/REPORT.md)"


class SegmenterFileError(CheckpointError):
    """A segmenter file is missing, corrupt, foreign, or made for another class table."""


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class SegmenterConfig(JsonSettings):
    """Architecture and training settings of the segmenter (one place, cleanrl style)."""

    widths: tuple[int, ...] = (16, 32, 64, 128)
    """Channels of the encoder stages at full, 1/2, 1/4, 1/8 resolution. Default (16, 32, 64, 128); 4 ints >= 1."""
    context_blocks: int = 1
    """Residual 3x3 conv blocks at 1/8 resolution before the pyramid pooling (cheap context). Default 1; >= 0."""
    ppm_bins: tuple[int, ...] = (1, 2, 4)
    """Bins per side of the pyramid pooling module's average pools. Default (1, 2, 4); one or more integers >= 1."""
    ppm_channels: int = 32
    """Channels of each pyramid level after its 1x1 conv. Default 32; >= 1."""
    decoder_widths: tuple[int, ...] = (64, 32, 16)
    """Channels of the decoder at 1/4, 1/2 and full resolution. Default (64, 32, 16); 3 integers >= 1."""
    dropout: float = 0.1
    """Dropout on the fused pyramid features (training only). Default 0.1; in [0, 1)."""
    epochs: int = 6
    """Passes over the training images. Default 6; >= 1."""
    batch_size: int = 16
    """Images per optimisation step. Default 16; >= 1."""
    lr: float = 5e-3
    """Peak Adam learning rate (one-cycle: linear warm-up, then cosine decay to 1% of it). Default 5e-3; > 0."""
    warmup: float = 0.05
    """Fraction of all steps spent warming the learning rate up. Default 0.05; in [0, 1)."""
    weight_decay: float = 0.0
    """Adam L2 weight decay. Default 0; >= 0."""
    class_weight_power: float = 0.5
    """Cross-entropy weight of a class = frequency ** -power (0: unweighted). Default 0.5 (inverse sqrt); >= 0."""
    max_class_weight: float = 50.0
    """Class weights are normalised to a pixel-weighted mean of 1, then clipped to this. Default 50; >= 1."""
    bf16: bool = False
    """Train under bfloat16 autocast (CPU or CUDA); about 1.6x faster on CPUs with AMX/AVX512-BF16, slower
    on others. Weights and inference stay float32 either way. Default False."""
    flip: bool = True
    """Mirror each training image left-right with probability 1/2 (the class map with it). Default True."""
    view_stride: int = 11
    """The training tool uses every n-th viewpoint of each train room (odd: all 8 headings). Default 11; >= 1."""
    seed: int = 0
    """Seeds initialisation, dropout, shuffling and flips. Default 0; >= 0."""
    deterministic: bool = True
    """Use torch's deterministic algorithms while training (same seed, same model on CPU). Default True."""

    def __post_init__(self):
        def positive_ints(name, value, n=None):
            ok = all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value)
            if not ok or (n is not None and len(value) != n) or not value:
                raise ValueError(f"segmenter {name} must be {n or 'some'} positive integers, got {value!r}")
            object.__setattr__(self, name, tuple(value))

        positive_ints("widths", self.widths, 4)
        positive_ints("ppm_bins", self.ppm_bins)
        positive_ints("decoder_widths", self.decoder_widths, 3)
        for name in ("ppm_channels", "epochs", "batch_size", "view_stride", "context_blocks"):
            low = 0 if name == "context_blocks" else 1
            if not isinstance(getattr(self, name), int) or getattr(self, name) < low:
                raise ValueError(f"segmenter {name} must be an integer >= {low}, got {getattr(self, name)!r}")
        checks = {"dropout": 0 <= self.dropout < 1, "lr": self.lr > 0, "warmup": 0 <= self.warmup < 1,
                  "weight_decay": self.weight_decay >= 0, "class_weight_power": self.class_weight_power >= 0,
                  "max_class_weight": self.max_class_weight >= 1, "seed": self.seed >= 0}
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"segmenter {name} is out of range: {getattr(self, name)!r} (see SegmenterConfig)")


# ----------------------------------------------------------------------------- model
def conv_bn(c_in: int, c_out: int, stride: int = 1, k: int = 3) -> nn.Sequential:
    """Conv (bias-free: batch norm follows) + batch norm + ReLU."""
    return nn.Sequential(nn.Conv2d(c_in, c_out, k, stride=stride, padding=k // 2, bias=False),
                         nn.BatchNorm2d(c_out), nn.ReLU(inplace=True))


class Residual(nn.Module):
    """ReLU(x + BN(conv(ReLU(BN(conv(x)))))): a ResNet basic block, width unchanged."""

    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(conv_bn(c, c), nn.Conv2d(c, c, 3, padding=1, bias=False), nn.BatchNorm2d(c))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.body(x))


class PyramidPooling(nn.Module):
    """PSPNet's pyramid pooling: pooled context at several scales, concatenated with the input."""

    def __init__(self, c_in: int, bins: tuple[int, ...], c_level: int, c_out: int, dropout: float):
        super().__init__()
        self.bins = bins
        self.levels = nn.ModuleList(conv_bn(c_in, c_level, k=1) for _ in bins)
        self.fuse = nn.Sequential(conv_bn(c_in + c_level * len(bins), c_out), nn.Dropout2d(dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        size = x.shape[-2:]
        pooled = [F.interpolate(level(F.adaptive_avg_pool2d(x, b)), size=size, mode="bilinear", align_corners=False)
                  for b, level in zip(self.bins, self.levels, strict=True)]
        return self.fuse(torch.cat([x, *pooled], dim=1))


class Segmenter(nn.Module):
    """uint8 RGB (N, S, S, 3) -> class logits (N, 51, S, S), for any S (best a multiple of 8)."""

    def __init__(self, config: SegmenterConfig | None = None):
        super().__init__()
        self.config = config = config or SegmenterConfig()
        w, d = config.widths, config.decoder_widths
        self.stages = nn.ModuleList([
            nn.Sequential(conv_bn(3, w[0]), conv_bn(w[0], w[0])),
            *[nn.Sequential(conv_bn(a, b, stride=2), conv_bn(b, b)) for a, b in zip(w[:-1], w[1:], strict=True)],
        ])
        self.context = nn.Sequential(*[Residual(w[3]) for _ in range(config.context_blocks)])
        self.ppm = PyramidPooling(w[3], config.ppm_bins, config.ppm_channels, w[3], config.dropout)
        self.up = nn.ModuleList([conv_bn(w[3] + w[2], d[0]), conv_bn(d[0] + w[1], d[1]), conv_bn(d[1] + w[0], d[2])])
        self.head = nn.Conv2d(d[2], NUM_SEG_CLASSES, 1)
        # Fixed normalisation of uint8 pixels, so callers pass raw renders.
        self.register_buffer("pixel_mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("pixel_std", torch.tensor([0.25, 0.25, 0.25]).view(1, 3, 1, 1), persistent=False)

    @property
    def device(self) -> torch.device:
        return self.head.weight.device

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        if rgb.ndim != 4 or rgb.shape[-1] != 3:
            raise ValueError(f"expected uint8 RGB of shape (N, S, S, 3), got {tuple(rgb.shape)}")
        x = rgb.to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        x = (x - self.pixel_mean) / self.pixel_std
        skips = []
        for stage in self.stages:
            x = stage(x)
            skips.append(x)
        x = self.ppm(self.context(x))
        for up, skip in zip(self.up, reversed(skips[:-1]), strict=True):
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = up(torch.cat([x, skip], dim=1))
        return self.head(x)


def num_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def as_uint8_images(rgb) -> torch.Tensor:
    """uint8 (N, S, S, 3) numpy array or tensor -> a uint8 tensor; ValueError otherwise."""
    t = torch.as_tensor(np.asarray(rgb) if not isinstance(rgb, torch.Tensor) else rgb)
    if t.dtype != torch.uint8 or t.ndim != 4 or t.shape[-1] != 3:
        raise ValueError(f"expected uint8 RGB images (N, S, S, 3), got {t.dtype} {tuple(t.shape)}")
    return t


@torch.no_grad()
def predict_classes(model: Segmenter, rgb, batch: int = 256) -> np.ndarray:
    """Predicted class ids, uint8 (N, S, S), of uint8 RGB renders (N, S, S, 3); model in eval mode."""
    images = as_uint8_images(rgb)
    was_training = model.training
    model.eval()
    # channels_last runs the convolutions about 1.8x faster on CPU (benchmarks/README.md); it only
    # reorders the weights' memory, and contiguous() gives the caller's model its layout back.
    model.to(memory_format=torch.channels_last)
    try:
        out = [model(images[i:i + batch]).argmax(dim=1).to(torch.uint8).cpu() for i in range(0, len(images), batch)]
    finally:
        model.to(memory_format=torch.contiguous_format)
        model.train(was_training)
    size = tuple(images.shape[1:3])
    return torch.cat(out).numpy() if out else np.zeros((0, *size), dtype=np.uint8)


# ----------------------------------------------------------------------------- metrics
def confusion_matrix(pred, true, num_classes: int = NUM_SEG_CLASSES) -> np.ndarray:
    """int64 (K, K) counts, rows = true class, columns = predicted class, over all pixels."""
    pred, true = np.asarray(pred), np.asarray(true)
    if pred.shape != true.shape:
        raise ValueError(f"pred and true differ in shape: {pred.shape} vs {true.shape}")
    pred, true = pred.reshape(-1).astype(np.int64), true.reshape(-1).astype(np.int64)
    if pred.size and (min(pred.min(), true.min()) < 0 or max(pred.max(), true.max()) >= num_classes):
        raise ValueError(f"class ids must lie in 0..{num_classes - 1}")
    return np.bincount(true * num_classes + pred, minlength=num_classes ** 2).reshape(num_classes, num_classes)


def metrics_from_confusion(conf: np.ndarray, ignore=(0,), names=CLASS_NAMES) -> dict:
    """mIoU, pixel accuracy and per-class IoU of a confusion matrix (see :func:`segmentation_metrics`)."""
    conf = np.array(conf, dtype=np.int64)
    k = len(conf)
    keep = np.ones(k, dtype=bool)
    keep[list(ignore)] = False
    conf[~keep, :] = 0  # pixels whose true class is ignored do not count at all
    tp = np.diag(conf)
    gt, predicted = conf.sum(axis=1), conf.sum(axis=0)
    present = np.flatnonzero((gt > 0) & keep)
    iou = {names[c] if c < len(names) else str(c): float(tp[c] / (gt[c] + predicted[c] - tp[c])) for c in present}
    total = int(gt.sum())
    return {"mIoU": float(np.mean(list(iou.values()))) if iou else float("nan"),
            "pixel_accuracy": float(tp.sum() / total) if total else float("nan"),
            "per_class_IoU": iou, "num_pixels": total, "num_classes": len(iou)}


def segmentation_metrics(pred, true, num_classes: int = NUM_SEG_CLASSES, ignore=(0,)) -> dict:
    """Exact segmentation scores of predicted vs true class maps (any matching shapes).

    ``mIoU`` is the mean IoU = TP / (TP + FP + FN) over the classes present in ``true`` (those in
    ``ignore`` excepted); pixels whose true class is ignored count nowhere. ``pixel_accuracy`` is
    the fraction of counted pixels predicted right; ``per_class_IoU`` maps class name -> IoU.
    """
    return metrics_from_confusion(confusion_matrix(pred, true, num_classes), ignore)


# ----------------------------------------------------------------------------- files
def save_segmenter(path, model: Segmenter, report: dict | None = None, half: bool = True) -> Path:
    """Write weights (float16 when ``half``), settings, class table and ``report`` to ``path`` atomically."""
    meta = {"format": FILE_FORMAT, "version": FILE_VERSION, "config": model.config.to_json(),
            "classes": list(CLASS_NAMES), "report": report or {}}
    return save_model_file(path, model, meta, half)


def load_segmenter(path=DEFAULT_SEGMENTER, device=None) -> tuple[Segmenter, dict]:
    """(model in eval mode on ``device``, metadata) of a file written by :func:`save_segmenter`."""
    path = Path(path)
    state, meta = load_model_file(path, FILE_FORMAT, FILE_VERSION, SegmenterFileError, RETRAIN)
    if meta.get("classes") != list(CLASS_NAMES):
        raise SegmenterFileError(f"segmenter file {path} was trained for another class table than the kit's "
                                 f"{len(CLASS_NAMES)} classes (esd_lib.sim.CLASS_NAMES); {RETRAIN}")
    try:
        model = Segmenter(SegmenterConfig.from_json(meta["config"]))
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state["model"].items()})
    except Exception as err:
        raise SegmenterFileError(f"segmenter file {path} does not match its metadata ({err}); {RETRAIN}") from err
    return model.to(default_device(device)).eval(), meta


@functools.lru_cache(maxsize=4)
def cached_segmenter(path: str, sha256: str) -> Segmenter:
    """The model of the file at ``path`` whose bytes hash to ``sha256``, loaded once per process."""
    return load_segmenter(path)[0]


# ----------------------------------------------------------------------------- prediction cache
def segmenter_sha256(path=DEFAULT_SEGMENTER) -> str:
    """SHA-256 of a segmenter file; SegmenterFileError (with how to retrain) if it is missing."""
    path = Path(path)
    if not path.is_file():
        raise SegmenterFileError(f"segmenter file {path} not found; {RETRAIN}")
    return file_sha256(path)


def predictions_key(views: ViewsFile, sha256: str) -> str:
    """The content key of a room's predicted classes: its renders' key and the segmenter file's hash."""
    return content_key(kind="segmentation", format=PREDICTIONS_FORMAT, views=views.key, segmenter=sha256)


def predictions_path(views: ViewsFile, sha256: str) -> Path:
    key = predictions_key(views, sha256)
    return views.root / "segmentation" / f"{views.room_id}-{views.spec.size}px-{key_hash(key)}.npz"


def load_predicted_classes(views: ViewsFile, segmenter_path=DEFAULT_SEGMENTER) -> np.ndarray:
    """Predicted class ids, uint8 (V, S, S), of every viewpoint of a room (``views``:
    :func:`esd_lib.renders.views.views_file`; the order of its renders).

    Cached under ``segmentation/`` beside the renders' ``views/``, keyed by the renders' key and the
    segmenter file's SHA-256: retraining or re-rendering rebuilds, and so does a damaged file.
    """
    sha = segmenter_sha256(segmenter_path)

    def build() -> dict[str, np.ndarray]:
        model = cached_segmenter(str(Path(segmenter_path).resolve()), sha)
        return {"class_ids": predict_classes(model, views.load().rgb)}

    arrays = get_or_build(predictions_path(views, sha), predictions_key(views, sha), build,
                          what=f"the predicted classes of {views.room_id}")
    return arrays["class_ids"]


def ensure_predicted_classes(views: ViewsFile, segmenter_path=DEFAULT_SEGMENTER) -> None:
    """Predict and cache a room's classes unless its cache file exists, keeping nothing in memory.

    Running the segmenter holds about 1 GB for a moment (256 images a batch); calling this for
    every room before filling a big buffer keeps that moment away from the full buffer. An existing
    but damaged file is left for :func:`load_predicted_classes` to name and rebuild.
    """
    if not predictions_path(views, segmenter_sha256(segmenter_path)).exists():
        load_predicted_classes(views, segmenter_path)
