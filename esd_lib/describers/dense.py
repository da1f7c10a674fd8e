"""Dense captioning (DenseCap, Johnson et al. 2016, made small): boxes, a phrase and a confidence each.

The paper's second description task: U(I) is a set of regions (box, phrase, confidence C(w)) and
the score weighs each pair by k(o, w) = IoU(BB(o), BB(w)) * C(w). The kit's dense captioner:

* a CNN (3 stride-2 :func:`esd_lib.describers.show_and_tell.conv_block` and one stride-1 context block) maps
  a 64 px view to an 8 x 8 grid of features (one cell = 8 x 8 pixels);
* a **box head** (1 x 1 conv) gives, per cell and anchor size (:attr:`DenseConfig.anchors`
  pixels), an objectness logit and a box (centre offsets in the cell through a sigmoid,
  log width and height relative to the anchor), YOLO-style: a true region belongs to the
  cell of its centre and the anchor nearest its size;
* a **recognition network**: bilinear RoI sampling (3 x 3 points of the feature grid and
  4 x 4 of the pixels, for colour) of each box, with the global feature and the box geometry,
  gives a region vector, the first input of a :class:`~esd_lib.describers.decoder.WordDecoder`
  that writes the phrase.

Training (:func:`train_dense`): objectness binary cross-entropy (positives weighted
``pos_weight``), L1 on the box parameters of the positives, and the phrase cross-entropy on the
true boxes jittered by ``jitter`` of their size (so the decoder copes with predicted boxes).
Decoding (:func:`dense_regions`): confidence = sigmoid(objectness), boxes above
``min_confidence``, greedy non-maximum suppression at IoU 0.5, at most ``max_regions``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.annotations.regions import TrueRegion
from esd_lib.core.cache import REPO
from esd_lib.core.fitting import TrainingRun, fit_epochs, optimizer_step
from esd_lib.core.runtime import default_device
from esd_lib.describers.decoder import Vocabulary, WordDecoder, decode_texts, token_table, words_loss
from esd_lib.describers.files import TrainingSettings, describer_key, file_fingerprint, load_model_file, save_model_file
from esd_lib.describers.interface import Description, Region
from esd_lib.describers.show_and_tell import check_images, conv_block, num_parameters
from esd_lib.describers.show_and_tell_training import start_training

#: The shipped weights (see data/README.md and the REPORT.md beside it).
DEFAULT_DENSE = REPO / "data" / "dense_captioner" / "dense_captioner.pt"
FILE_FORMAT = "esd-dense-captioner"
FILE_VERSION = 1
STRIDE = 8  # pixels per grid cell


@dataclass
class DenseConfig(TrainingSettings):
    """Hyperparameters of the dense captioner and its training (the optimisation settings are
    those of :class:`~esd_lib.describers.files.TrainingSettings`)."""

    image_size: int = 64
    """side of the square uint8 RGB images (others are resized; boxes are in these pixels)"""
    cnn_widths: tuple[int, int, int] = (32, 64, 96)
    """channels of the three stride-2 blocks (grid = image_size / 8)"""
    feature_size: int = 128
    """channels of the context block (the grid features)"""
    anchors: tuple[float, ...] = (10.0, 24.0, 48.0)
    """anchor box sides in pixels"""
    embed_size: int = 128
    hidden_size: int = 192
    dropout: float = 0.2
    max_words: int = 5
    min_word_count: int = 2
    pos_weight: float = 4.0
    box_weight: float = 1.0
    jitter: float = 0.08



def _sample(maps: torch.Tensor, boxes: torch.Tensor, size: int, points: int) -> torch.Tensor:
    """Bilinear samples of maps (R, C, h, w) on a points x points grid inside boxes (R, 4) pixels -> (R, C*p*p)."""
    frac = (torch.arange(points, device=boxes.device, dtype=boxes.dtype) + 0.5) / points
    xs = boxes[:, 0:1] + frac[None] * (boxes[:, 2:3] - boxes[:, 0:1])   # (R, p)
    ys = boxes[:, 1:2] + frac[None] * (boxes[:, 3:4] - boxes[:, 1:2])
    gx = (xs / size * 2 - 1)[:, None, :].expand(-1, points, -1)
    gy = (ys / size * 2 - 1)[:, :, None].expand(-1, -1, points)
    grid = torch.stack([gx, gy], dim=-1)                                  # (R, p, p, 2)
    return F.grid_sample(maps, grid, mode="bilinear", align_corners=False).flatten(1)


class DenseCaptioner(nn.Module):
    """Backbone + box head + recognition network + phrase decoder; ``vocab``/``config`` attached."""

    def __init__(self, vocab: Vocabulary, config: DenseConfig):
        super().__init__()
        self.vocab, self.config = vocab, config
        w = (3, *config.cnn_widths)
        f = config.feature_size
        self.backbone = nn.Sequential(*[conv_block(a, b) for a, b in zip(w[:-1], w[1:])],
                                      nn.Conv2d(w[-1], f, 3, padding=1, bias=False), nn.BatchNorm2d(f), nn.ReLU())
        self.box_head = nn.Conv2d(f, 5 * len(config.anchors), 1)
        self.region = nn.Linear(f * 9 + 3 * 16 + f + 4, config.embed_size)
        self.words = WordDecoder(len(vocab), config.embed_size, config.hidden_size, config.dropout)
        self.register_buffer("anchor_px", torch.tensor(config.anchors, dtype=torch.float32), persistent=False)

    @property
    def device(self) -> torch.device:
        return self.region.weight.device

    def features(self, images: torch.Tensor):
        """uint8 (B, H, W, 3) -> (normalised pixels (B, 3, S, S), grid features (B, F, g, g), head (B, g, g, A, 5)),
        g = S / 8."""
        x = images.to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        s = self.config.image_size
        if x.shape[-2:] != (s, s):
            x = F.interpolate(x, size=(s, s), mode="bilinear", antialias=True, align_corners=False)
        x = (x - 0.5) / 0.25
        feats = self.backbone(x)
        b, _, g, _ = feats.shape
        head = self.box_head(feats).view(b, len(self.config.anchors), 5, g, g).permute(0, 3, 4, 1, 2)
        return x, feats, head

    def boxes_of(self, head: torch.Tensor) -> torch.Tensor:
        """Pixel boxes (B, g, g, A, 4) (x0, y0, x1, y1) of the head's box parameters."""
        g = head.shape[1]
        idx = torch.arange(g, device=head.device, dtype=head.dtype)
        cx = (idx[None, None, :, None] + torch.sigmoid(head[..., 1])) * STRIDE
        cy = (idx[None, :, None, None] + torch.sigmoid(head[..., 2])) * STRIDE
        w = self.anchor_px * torch.exp(head[..., 3].clamp(-4, 4))
        h = self.anchor_px * torch.exp(head[..., 4].clamp(-4, 4))
        s = float(self.config.image_size)
        return torch.stack([(cx - w / 2).clamp(0, s), (cy - h / 2).clamp(0, s),
                            (cx + w / 2).clamp(0, s), (cy + h / 2).clamp(0, s)], dim=-1)

    def region_vectors(self, pixels, feats, image_idx: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """Region vectors (R, E) of pixel boxes (R, 4) in images ``image_idx`` (R,)."""
        s = self.config.image_size
        roi = _sample(feats[image_idx], boxes, s, 3)
        colour = _sample(pixels[image_idx], boxes, s, 4)
        glob = feats.mean(dim=(2, 3))[image_idx]
        return torch.relu(self.region(torch.cat([roi, colour, glob, boxes / s], dim=1)))


def assign_targets(regions: list[list[TrueRegion]], config: DenseConfig) -> tuple[np.ndarray, np.ndarray, list]:
    """Grid targets of a batch: objectness (B, g, g, A) float32, box parameters (B, g, g, A, 4)
    float32 (centre offsets in [0, 1), log size / anchor) and the kept (b, row, col, anchor, region)."""
    g = config.image_size // STRIDE
    a = np.asarray(config.anchors, dtype=np.float64)
    obj = np.zeros((len(regions), g, g, len(a)), dtype=np.float32)
    par = np.zeros((len(regions), g, g, len(a), 4), dtype=np.float32)
    kept = []
    for b, regs in enumerate(regions):
        for r in regs:  # biggest first: a smaller region never takes a bigger one's slot
            x0, y0, x1, y1 = r.box
            w, h = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
            cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
            col, row = min(int(cx // STRIDE), g - 1), min(int(cy // STRIDE), g - 1)
            k = int(np.argmin(np.abs(np.log(np.sqrt(w * h) / a))))
            if obj[b, row, col, k]:
                continue
            obj[b, row, col, k] = 1.0
            par[b, row, col, k] = (cx / STRIDE - col, cy / STRIDE - row, np.log(w / a[k]), np.log(h / a[k]))
            kept.append((b, row, col, k, r))
    return obj, par, kept


def dense_loss(model: DenseCaptioner, images: torch.Tensor, regions: list[list[TrueRegion]],
               rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(objectness BCE, box L1, phrase CE) of one batch; phrases on jittered true boxes."""
    cfg = model.config
    pixels, feats, head = model.features(images)
    obj_t, par_t, kept = assign_targets(regions, cfg)
    obj_t, par_t = torch.from_numpy(obj_t).to(model.device), torch.from_numpy(par_t).to(model.device)
    pos_w = torch.tensor(cfg.pos_weight, device=model.device)
    obj = F.binary_cross_entropy_with_logits(head[..., 0], obj_t, pos_weight=pos_w)
    pos = obj_t > 0
    zero = head.sum() * 0.0
    if not kept:
        return obj, zero, zero
    pred = torch.cat([torch.sigmoid(head[..., 1:3]), head[..., 3:5]], dim=-1)[pos]
    box = F.l1_loss(pred, par_t[pos])
    all_regions = [(b, r) for b, regs in enumerate(regions) for r in regs]
    boxes = np.array([r.box for _, r in all_regions], dtype=np.float32)
    wh = np.tile(boxes[:, 2:] - boxes[:, :2], 2)  # (w, h, w, h) of each box
    boxes = np.clip(boxes + rng.normal(0, cfg.jitter, boxes.shape).astype(np.float32) * wh, 0, cfg.image_size)
    boxes[:, 2:] = np.maximum(boxes[:, 2:], boxes[:, :2] + 1)
    phrases = [r.phrases[int(rng.integers(len(r.phrases)))] for _, r in all_regions]
    idx = torch.tensor([b for b, _ in all_regions], device=model.device)
    vecs = model.region_vectors(pixels, feats, idx, torch.from_numpy(boxes).to(model.device))
    return obj, box, words_loss(model.words, vecs, token_table(phrases, model.vocab, cfg.max_words))


def train_dense(images, regions: list[list[TrueRegion]], config: DenseConfig | None = None, val=None,
                device=None, progress: bool = True) -> tuple[DenseCaptioner, dict]:
    """Train on uint8 (N, S, S, 3) images and their true regions (:func:`esd_lib.annotations.regions.target_corpus`).

    ``val`` = (images, regions) adds per-epoch validation losses. Seeded by ``config.seed``.
    History: per epoch ``train_loss`` (sum of the three), ``objectness``, ``box``, ``phrase``,
    ``val_loss``, ``epoch_s``; ``num_parameters``, ``vocab_size``.
    """
    config = config or DenseConfig()
    images, rng = start_training(images, regions, "region lists", config.seed)
    vocab = Vocabulary.build((p for regs in regions for r in regs for p in r.phrases), config.min_word_count)
    model = DenseCaptioner(vocab, config).to(default_device(device))
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    keys = ("objectness", "box", "phrase")
    history = {"train_loss": [], "val_loss": [], "epoch_s": [], **{k: [] for k in keys},
               "num_parameters": num_parameters(model), "vocab_size": len(vocab)}
    n = len(images)
    run = TrainingRun(None, {}, model, opt)  # the shipped file is written by tools/, not resumed

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0, sums = time.perf_counter(), np.zeros(3)
        order = rng.permutation(n)
        for s in range(0, n, config.batch_size):
            b = order[s : s + config.batch_size]
            parts = dense_loss(model, images[torch.from_numpy(b)], [regions[i] for i in b], rng)
            loss = parts[0] + config.box_weight * parts[1] + parts[2]
            optimizer_step(model, opt, loss, config.grad_clip)
            sums += np.array([p.item() for p in parts]) * len(b)
            tick()
        for k, v in zip(keys, sums / n):
            history[k].append(float(v))
        history["train_loss"].append(float(sums.sum() / n))
        history["epoch_s"].append(time.perf_counter() - t0)

    held_out = (lambda: {"val_loss": evaluate_dense_loss(model, *val)}) if val is not None else None
    fit_epochs(run, config, history, one_epoch, held_out, "dense captioner", -(-n // config.batch_size), progress)
    return model.eval(), history


@torch.no_grad()
def evaluate_dense_loss(model: DenseCaptioner, images, regions, batch: int = 128) -> float:
    """Sum of the three losses over ``images`` (fixed jitter seed 0)."""
    images = check_images(images)
    was = model.training
    model.eval()
    rng, total = np.random.default_rng(0), 0.0
    for s in range(0, len(images), batch):
        parts = dense_loss(model, images[s : s + batch], regions[s : s + batch], rng)
        total += (parts[0].item() + model.config.box_weight * parts[1].item() + parts[2].item()) \
            * len(images[s : s + batch])
    model.train(was)
    return total / max(len(images), 1)


def _area(b: np.ndarray) -> np.ndarray:
    return np.prod(np.clip(b[..., 2:] - b[..., :2], 0, None), axis=-1)


def nms(boxes: np.ndarray, scores: np.ndarray, iou: float = 0.5, limit: int = 8) -> list[int]:
    """Greedy non-maximum suppression: indices of kept boxes (n, 4), best score first, at most ``limit``."""
    order = list(np.argsort(-scores, kind="stable"))
    keep: list[int] = []
    while order and len(keep) < limit:
        i = order.pop(0)
        keep.append(int(i))
        if order:
            rest = np.array(order)
            lo = np.maximum(boxes[i, :2], boxes[rest, :2])
            hi = np.minimum(boxes[i, 2:], boxes[rest, 2:])
            inter = np.prod(np.clip(hi - lo, 0, None), axis=1)
            ious = inter / np.maximum(_area(boxes[i]) + _area(boxes[rest]) - inter, 1e-9)
            order = [j for j, o in zip(order, ious) if o <= iou]
    return keep


@torch.no_grad()
def dense_regions(model: DenseCaptioner, images, min_confidence: float = 0.3, max_regions: int = 8,
                  nms_iou: float = 0.5, batch: int = 256) -> list[list[tuple[tuple[float, ...], str, float]]]:
    """Regions of uint8 (N, H, W, 3) images: per image a list of (box (x0, y0, x1, y1) in pixels of
    the input size, phrase, confidence in [0, 1]), most confident first."""
    images = check_images(images)
    was = model.training
    model.eval()
    scale = images.shape[2] / model.config.image_size  # boxes back in the input's pixels
    out = []
    for s in range(0, len(images), batch):
        pixels, feats, head = model.features(images[s : s + batch])
        conf = torch.sigmoid(head[..., 0]).flatten(1).cpu().numpy()           # (B, g*g*A)
        boxes = model.boxes_of(head).flatten(1, 3)                           # (B, g*g*A, 4)
        picked = []
        for b in range(len(conf)):
            cand = np.flatnonzero(conf[b] >= min_confidence)
            bx = boxes[b, torch.from_numpy(cand)].cpu().numpy() if len(cand) else np.zeros((0, 4))
            keep = [cand[i] for i in nms(bx, conf[b, cand], nms_iou, max_regions)] if len(cand) else []
            picked.extend((b, int(k)) for k in keep)
        if picked:
            idx = torch.tensor([b for b, _ in picked], device=model.device)
            sel = boxes[idx, torch.tensor([k for _, k in picked], device=model.device)]
            texts = decode_texts(model.words, model.vocab, model.region_vectors(pixels, feats, idx, sel),
                                 model.config.max_words)
            sel = sel.cpu().numpy()
        per = [[] for _ in range(len(conf))]
        for j, (b, k) in enumerate(picked):
            box = tuple(float(round(x * scale, 2)) for x in sel[j])
            per[b].append((box, texts[j], float(conf[b, k])))
        out.extend(per)
    model.train(was)
    return out


# ----------------------------------------------------------------------------- files
def save_dense(path, model: DenseCaptioner, report: dict | None = None) -> None:
    """float16 weights + vocabulary + settings + ``report``, loadable with ``torch.load(weights_only=True)``."""
    save_model_file(path, model, FILE_FORMAT, FILE_VERSION, report)


def load_dense(path, device=None) -> tuple[DenseCaptioner, dict]:
    """(model in eval mode, metadata) of a file of :func:`save_dense`; CheckpointError otherwise."""
    return load_model_file(path, DenseCaptioner, DenseConfig, FILE_FORMAT, FILE_VERSION,
                           "python tools/train_dense_captioner.py", device=device)


# ----------------------------------------------------------------------------- describer
class DenseDescriber:
    """Dense captions of a file written by :func:`save_dense`.

    ``min_confidence``: regions below it are dropped (C(w) still weighs the rest);
    ``max_regions``: at most this many per view after non-maximum suppression.
    """

    dense = True

    def __init__(self, path=DEFAULT_DENSE, min_confidence: float = 0.4, max_regions: int = 6,
                 batch: int = 256, device=None):
        if not 0.0 <= min_confidence <= 1.0:
            raise ValueError(f"min_confidence must lie in [0, 1], got {min_confidence!r}")
        self.model, _ = load_dense(path, device=device)
        self.min_confidence, self.max_regions, self.batch = min_confidence, max_regions, batch
        self.name = "dense-captioner"
        settings = {"min_confidence": min_confidence, "max_regions": max_regions}
        self.key = describer_key(self.name, file_fingerprint(path), settings)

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
