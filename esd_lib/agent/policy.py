"""The paper's navigation model: a small ResNet and a bag-of-words embedding feeding an LSTM.

worlds -> **observations -> policy** -> episodes / imitation learning / REINFORCE.

    s_t = [ResNet(I_t, I~_t); W_L L_t]      (+ the previous action a_{t-1}, embedded)
    h_t = LSTM(s_t, h_{t-1})
    pi(a | history) = softmax(fc(h_t)) over the available actions A_t

One module, :class:`NavPolicy`, serves the three input variants of the paper's Table I:
``"rgb"`` (3 channels), ``"segm"`` (3 channels: the class segmentation colourised with
:func:`esd_lib.sim.segmentation_palette`) and ``"rgb+segm"`` (6 channels, the full model).

Weighted layers (the paper's "18 - (16 - 8) = 10"): the stem convolution (1), one BasicBlock
per stage with two 3x3 convolutions each (4 x 2 = 8) and the final fully connected layer, here
the action head (1): 10. As in ResNet-18's own count, the 1x1 projection shortcuts of stages
2-4 and the BatchNorms are not counted. Channels are halved: 32, 64, 128, 256.

Observations are uint8 (images, B x C x S x S) plus int64 bag-of-words ids; the model
normalises and resizes them itself, so callers never think about dtypes or scales.
"""
from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from esd_lib.agent.actions import NUM_ACTIONS
from esd_lib.agent.world import RoomWorld, default_bow_vocabulary
from esd_lib.config import VARIANT_CHANNELS, PolicyConfig
from esd_lib.core.cache import arrays_sha256, content_key, key_hash
from esd_lib.core.checkpoints import load_checkpoint
from esd_lib.core.mapped import get_or_build_mapped
from esd_lib.core.runtime import default_device, release_free_memory
from esd_lib.sim.classes import segmentation_palette

BANK_FORMAT = 1  # of an observation bank's cache file
START_ACTION = NUM_ACTIONS  # the "previous action" fed at t = 0 (an extra embedding row)


def built_config(config: PolicyConfig) -> PolicyConfig:
    """``config`` with its vocabulary size filled in (None: the kit's bag-of-words vocabulary), as a
    network is built and stored with its checkpoint."""
    if config.vocab_size is not None:
        return config
    return dataclasses.replace(config, vocab_size=len(default_bow_vocabulary()))


# --------------------------------------------------------------------------- observations


class Observation(NamedTuple):
    """What the policy sees at a step: ``images`` uint8 (..., C, S, S) and ``bow`` int64 (..., L)."""

    images: torch.Tensor
    bow: torch.Tensor


def world_images(world: RoomWorld, variant: str, size: int | None = None, viewpoints=None) -> np.ndarray:
    """uint8 (V, C, S, S) policy images of a world's viewpoints (all, or ``viewpoints``).

    RGB and/or the class segmentation colourised with the fixed palette, channels first,
    area-resized to ``size`` when given (renders are 64 px; the policy default is 32).
    """
    if variant not in VARIANT_CHANNELS:
        raise ValueError(f"variant must be one of {sorted(VARIANT_CHANNELS)}; got {variant!r}")
    idx = np.arange(world.num_viewpoints) if viewpoints is None else np.asarray(viewpoints, dtype=np.int64)
    parts = []
    if variant in ("rgb", "rgb+segm"):
        parts.append(world.rgb[idx])
    if variant in ("segm", "rgb+segm"):
        parts.append(segmentation_palette()[world.segmentation[idx]])
    img = np.concatenate(parts, axis=-1).transpose(0, 3, 1, 2)  # (V, C, S, S)
    if size is not None and size != img.shape[-1]:
        img = resize_uint8(torch.from_numpy(np.ascontiguousarray(img)), size).numpy()
    return np.ascontiguousarray(img)


def resize_uint8(images: torch.Tensor, size: int, chunk: int = 256) -> torch.Tensor:
    """Area-resize uint8 (N, C, S, S) images to (N, C, size, size), rounding back to uint8.

    ``chunk`` images at a time go through float32 (each image is resized alone, so the result does
    not depend on it): 256 six-channel 64 px images are 25 MB, where a whole room at once is 130 MB.
    """
    out = [F.interpolate(images[i:i + chunk].float(), size=(size, size), mode="area").round().to(torch.uint8)
           for i in range(0, len(images), chunk)]
    return torch.cat(out) if out else images.new_zeros((0, images.shape[1], size, size))


def observe(worlds, viewpoints, variant: str, size: int | None = None, world_index=None) -> Observation:
    """Observations of a batch of viewpoints, leading dim B.

    ``worlds`` is one :class:`RoomWorld` (then ``viewpoints`` index it) or a list of them (then
    ``world_index`` (B,) says which world each viewpoint is in). For repeated use over the same
    worlds, :class:`ObservationBank` precomputes everything once.
    """
    v = np.atleast_1d(np.asarray(viewpoints, dtype=np.int64))
    if isinstance(worlds, RoomWorld):
        return Observation(torch.from_numpy(world_images(worlds, variant, size, v)), torch.from_numpy(worlds.bow[v]))
    wi = np.broadcast_to(np.asarray(world_index, dtype=np.int64), v.shape)
    imgs, bows = [], []
    for w, vv in zip(wi, v):
        imgs.append(world_images(worlds[w], variant, size, [vv]))
        bows.append(worlds[w].bow[[vv]])
    return Observation(torch.from_numpy(np.concatenate(imgs)), torch.from_numpy(np.concatenate(bows)))


def observation(world: RoomWorld, v: int, variant: str, size: int | None = None) -> Observation:
    """One viewpoint's observation, batch dim 1."""
    return observe(world, [v], variant, size)


class ObservationBank:
    """Every viewpoint of a list of worlds, precomputed once at the policy's image size.

    Images of all worlds sit in one uint8 array (sum V, C, S, S), so a batch is a single gather. At
    32 px and 6 channels a viewpoint is 6 KiB: the paper's 100 train rooms (about 135k viewpoints)
    take about 0.8 GB. Worlds read from the cache (``views_key`` set) keep the bank there too, as an
    uncompressed ``.npy`` memory-mapped on CPU: built once, then every process (each training job,
    each dask worker) reads the same pages of the page cache instead of holding its own copy.
    """

    def __init__(self, worlds, variant: str, size: int | None, device=None):
        self.variant, self.size, self.worlds = variant, size, list(worlds)
        if not self.worlds:
            raise ValueError("ObservationBank needs at least one world")
        self.device = torch.device("cpu") if device is None else torch.device(device)
        sizes = [w.num_viewpoints for w in self.worlds]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        side = size or self.worlds[0].rgb.shape[1]
        shape = (int(self.offsets[-1]), VARIANT_CHANNELS[variant], side, side)
        key = bank_key(self.worlds, variant, size)
        self.path = None  # the memory-mapped cache file, if any
        if key is None:  # worlds built in memory: the bank lives in memory too
            images = np.empty(shape, dtype=np.uint8)
            for i, part in enumerate(self._parts()):  # filled in place: a cat would hold the bank twice
                images[self.offsets[i]:self.offsets[i + 1]] = part
        else:
            self.path = Path(self.worlds[0].cache_dir) / "banks" / f"bank-{key_hash(key)}.npy"
            images = get_or_build_mapped(self.path, key, shape, self._parts, what="an observation bank")
        self.images = torch.from_numpy(images).to(self.device)
        self.bow = torch.cat([torch.from_numpy(w.bow) for w in self.worlds]).to(self.device)

    def _parts(self):
        """Each world's images in turn, read, resized and dropped again (missing segmenter
        predictions first, while nothing is held: the segmenter's working set is ~1 GB)."""
        if self.variant != "rgb":
            for w in self.worlds:
                w.prepare_images()
        for w in self.worlds:
            was_loaded = w.images_loaded
            yield world_images(w, self.variant, self.size)
            if not was_loaded:
                w.release_images()
            # the room's reads and resizes are freed, but glibc would keep them resident, and
            # 100 rooms of such fragments cost as much as the bank itself
            release_free_memory(collect=False)

    def built_from(self, worlds) -> bool:
        """Whether ``worlds`` are the very worlds (same objects, same order) the bank holds."""
        return len(worlds) == len(self.worlds) and all(a is b for a, b in zip(worlds, self.worlds))

    @functools.cached_property
    def transitions(self) -> np.ndarray:
        """int64 (sum V, 72) the worlds' transition tables stacked, rows as the bank's keys; built
        once (on the paper preset it is 78 MB, which every training step and rollout would copy)."""
        return np.concatenate([w.transitions for w in self.worlds])

    def keys(self, world_index, viewpoints) -> np.ndarray:
        """Global row of each (world, viewpoint) pair, same shape as the inputs."""
        return self.offsets[np.asarray(world_index, dtype=np.int64)] + np.asarray(viewpoints, dtype=np.int64)

    def rows(self, keys) -> Observation:
        idx = torch.as_tensor(np.asarray(keys, dtype=np.int64).reshape(-1), device=self.device)
        return Observation(self.images[idx], self.bow[idx])

    def __call__(self, world_index, viewpoints) -> Observation:
        """Observation (B, ...) of viewpoints ``viewpoints`` (B,) in worlds ``world_index`` (B,)."""
        return self.rows(self.keys(world_index, viewpoints))


def shared_bank(bank: ObservationBank, worlds, variant: str, size: int | None, device=None) -> ObservationBank:
    """``bank`` itself when ``worlds`` are the very worlds it was built from (validating on held-out
    starts of the training rooms), else a new bank: the paper preset's 100 rooms are not held twice."""
    if bank.built_from(worlds) and (variant, size) == (bank.variant, bank.size) \
            and torch.device("cpu" if device is None else device) == bank.device:
        return bank
    return ObservationBank(worlds, variant, size, device)


def bank_key(worlds, variant: str, size: int | None) -> str | None:
    """Cache key of a bank of ``worlds``: their render caches and Segm. sources, the variant and
    size (None when a world was built in memory)."""
    if any(getattr(w, "views_key", None) is None or getattr(w, "cache_dir", None) is None for w in worlds):
        return None
    return content_key(kind="bank", format=BANK_FORMAT, variant=variant, size=size,
                       palette=arrays_sha256(segmentation_palette())[:16],
                       rooms=[[w.views_key, w.segmentation_source if variant != "rgb" else None] for w in worlds])


# --------------------------------------------------------------------------- the network


def norm_layer(kind: str, channels: int) -> nn.Module:
    """GroupNorm (groups of at least 8 channels, at most 8 groups; the same computation in training
    and in rollouts, and defined on a 1 x 1 map) or BatchNorm."""
    if kind == "group":
        return nn.GroupNorm(min(8, max(1, channels // 8)), channels)
    return nn.BatchNorm2d(channels)


class BasicBlock(nn.Module):
    """ResNet's two 3x3 convolutions with an identity (or 1x1 projection) shortcut."""

    def __init__(self, c_in: int, c_out: int, stride: int, norm: str = "group"):
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = norm_layer(norm, c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = norm_layer(norm, c_out)
        self.shortcut = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.shortcut = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), norm_layer(norm, c_out))

    def forward(self, x):
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(self.bn2(self.conv2(y)) + self.shortcut(x))


class ResNet10(nn.Module):
    """ResNet-18 with one BasicBlock per stage and halved widths: (N, C, S, S) -> (N, widths[-1])."""

    def __init__(self, in_channels: int, widths=(32, 64, 128, 256), norm: str = "group"):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(in_channels, widths[0], 7, 2, 3, bias=False), norm_layer(norm, widths[0]), nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        stages, c = [], widths[0]
        for i, w in enumerate(widths):
            stages.append(BasicBlock(c, w, 1 if i == 0 else 2, norm))
            c = w
        self.stages = nn.Sequential(*stages)
        self.out_features = c

    def forward(self, x):
        return self.stages(self.stem(x)).mean(dim=(2, 3))  # global average pooling


def masked_logits(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Set unavailable actions (``mask`` False) to the dtype's lowest value: probability exactly 0
    after softmax, yet log-probabilities and entropies stay finite (no 0 * inf = nan)."""
    return logits.masked_fill(~mask.bool(), torch.finfo(logits.dtype).min)


class ViewEncoder:
    """What the navigation policy and the look-ahead network (:mod:`esd_lib.agent.lookahead`) see
    of a view: a small ResNet on its image beside the mean embedding of its caption's words. A
    mixin of ``nn.Module`` classes: :meth:`build_encoder` makes the two layers as ``cnn`` and ``bow``
    (the names in their checkpoints), :meth:`encode` runs them."""

    def build_encoder(self, config: PolicyConfig) -> int:
        """Make ``self.cnn`` and ``self.bow`` for a built ``config``; returns the feature width."""
        self.cnn = ResNet10(config.in_channels, config.widths, config.norm)
        self.bow = nn.EmbeddingBag(config.vocab_size, config.bow_embed, mode="mean", padding_idx=0)
        return self.cnn.out_features + config.bow_embed

    def encode(self, obs: Observation) -> torch.Tensor:
        """(N, 256 + bow_embed) features of flat observations: images uint8 (N, C, S, S), bow (N, L)."""
        x = obs.images.to(self.device)
        if x.shape[-1] != self.config.image_size:
            x = F.interpolate(x.float(), size=(self.config.image_size,) * 2, mode="area")
        x = (x.float() / 255.0 - 0.5) / 0.25  # roughly zero-mean, unit-scale pixels
        bow = self.bow(obs.bow.to(self.device))
        return torch.cat([self.cnn(x), bow], dim=-1)


class NavPolicy(ViewEncoder, nn.Module):
    """The navigation model; see the module docstring. ``state`` is the LSTM's (h, c), each (1, B, hidden)."""

    def __init__(self, config: PolicyConfig = PolicyConfig()):
        super().__init__()
        self.config = config = built_config(config)
        feat = self.build_encoder(config)
        if config.use_prev_action:
            self.prev_action = nn.Embedding(NUM_ACTIONS + 1, config.action_embed)
            feat += config.action_embed
        self.lstm = nn.LSTM(feat, config.hidden, batch_first=True)
        self.head = nn.Linear(config.hidden, NUM_ACTIONS)

    @property
    def device(self) -> torch.device:
        return self.head.weight.device

    def forward_features(self, features, mask, prev_actions, state=None):
        """Logits (B, T, 72) and the new state from encoded features (B, T, F).

        ``mask`` bool (B, T, 72) is A_t; ``prev_actions`` int64 (B, T) with START_ACTION at t = 0.
        Padding at the end of shorter sequences is harmless: the LSTM is causal.
        """
        x = features
        if self.config.use_prev_action:
            x = torch.cat([x, self.prev_action(prev_actions.to(self.device))], dim=-1)
        out, state = self.lstm(x, state)
        return masked_logits(self.head(out), mask.to(self.device)), state

    def forward_sequence(self, obs_seq: Observation, mask_seq, prev_actions, lengths=None):
        """Logits (B, T, 72) over padded trajectories; obs_seq images (B, T, C, S, S), bow (B, T, L).

        With ``lengths`` (B,) only the real steps go through the CNN (padding gets zero features).
        """
        B, T = obs_seq.bow.shape[:2]
        flat = Observation(obs_seq.images.flatten(0, 1), obs_seq.bow.flatten(0, 1))
        if lengths is None:
            feats = self.encode(flat).view(B, T, -1)
        else:
            valid = (torch.arange(T)[None, :] < torch.as_tensor(lengths).cpu()[:, None]).reshape(-1)
            idx = valid.nonzero().squeeze(1)
            enc = self.encode(Observation(flat.images[idx], flat.bow[idx]))
            feats = enc.new_zeros(B * T, enc.shape[-1]).index_copy(0, idx.to(enc.device), enc).view(B, T, -1)
        return self.forward_features(feats, mask_seq, prev_actions)[0]

    def step(self, obs: Observation, mask, prev_action, state=None):
        """One rollout step: obs (B, ...), mask (B, 72), prev_action (B,) -> (logits (B, 72), state)."""
        feats = self.encode(obs)[:, None]
        logits, state = self.forward_features(feats, mask[:, None], torch.as_tensor(prev_action)[:, None], state)
        return logits[:, 0], state


def count_weighted_layers(policy: NavPolicy) -> int:
    """Convolutions and linear layers on the main path (ResNet's count: no shortcuts, no embeddings)."""
    convs = [m for name, m in policy.cnn.named_modules() if isinstance(m, nn.Conv2d) and "shortcut" not in name]
    return len(convs) + 1  # + the final fully connected layer (the action head)


def load_policy(path: Path, device=None) -> NavPolicy:
    """The NavPolicy stored in a checkpoint (last.pt or best.pt), in eval mode on ``device``."""
    state, meta = load_checkpoint(path)
    net = NavPolicy(PolicyConfig.from_dict(meta["policy_config"]))
    net.load_state_dict(state["model"])
    return net.to(default_device(device)).eval()
