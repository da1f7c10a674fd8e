"""The describer models' one settings/files helper: settings as JSON, model files, describer keys.

Each describer model (Show and Tell, the dense captioner, the paragraph model) keeps its
hyperparameters in a dataclass extending :class:`TrainingSettings` and is saved with
:func:`save_model_file`: a kit checkpoint (:mod:`esd_lib.core.checkpoints`) with the weights
(float16 by default) under ``"model"`` and JSON metadata (format, version, vocabulary, settings,
training report). It loads with ``torch.load(weights_only=True)``; :func:`load_model_file` raises
the model's own error (a :class:`~esd_lib.core.checkpoints.CheckpointError`) for a missing,
corrupt or foreign file. The file's SHA-256 (:func:`esd_lib.core.cache.file_sha256`) keys
everything derived from it, through the describer's :func:`describer_key`::

    save_captioner("captioner.pt", model, report={"history": history})   # esd_lib.describers.show_and_tell
    model, meta = load_captioner("captioner.pt")
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from esd_lib.core import checkpoints
from esd_lib.core.cache import content_key, file_sha256, key_hash
from esd_lib.core.checkpoints import CheckpointError, JsonSettings
from esd_lib.core.runtime import default_device
from esd_lib.describers.decoder import Vocabulary


@dataclass
class TrainingSettings(JsonSettings):
    """The optimisation settings every describer model shares, read by its training loop
    (:func:`esd_lib.core.fitting.fit_epochs`, seeding, Adam, batches, clipping). A model's
    settings extend it with its architecture and may change these defaults."""

    lr: float = 2e-3
    """Adam learning rate."""
    weight_decay: float = 0.0
    """Adam L2 weight decay."""
    grad_clip: float = 5.0
    """Clip the gradient norm to this (LSTMs occasionally spike); 0 disables."""
    batch_size: int = 64
    """Images per optimisation step."""
    epochs: int = 6
    """Passes over the training images."""
    seed: int = 0
    """Seeds model initialisation, dropout, shuffling and target sampling."""
    deterministic: bool = True
    """Use torch's deterministic algorithms while training (cheap on CPU)."""


def save_model_file(path, model, file_format: str, version: int, report: dict | None = None,
                    half: bool = True) -> Path:
    """Write a describer model's weights (float16 when ``half``) + its ``vocab`` and ``config`` (both
    with ``to_json``) and ``report`` as a kit checkpoint of ``file_format`` v``version``, atomically."""
    meta = {"format": file_format, "version": version, "vocab": model.vocab.to_json(),
            "config": model.config.to_json(), "report": report or {}}
    return checkpoints.save_model_file(path, model, meta, half)


def load_model_file(path, model_class, config_class, file_format: str, version: int, retrain: str,
                    error=CheckpointError, device=None):
    """(model in eval mode on ``device``, metadata) of a file of :func:`save_model_file`: the model is
    ``model_class(Vocabulary, config_class.from_json(...))``. ``error`` (a CheckpointError) names the
    file for a missing, corrupt or foreign one, with the ``retrain`` command."""
    path = Path(path)
    state, meta = checkpoints.load_model_file(path, file_format, version, error, f"retrain it with `{retrain}`")
    try:
        model = model_class(Vocabulary.from_json(meta["vocab"]), config_class.from_json(meta["config"]))
        weights = state["model"]
        expected = model.state_dict()
        missing, unknown = sorted(set(expected) - set(weights)), sorted(set(weights) - set(expected))
        if missing or unknown:
            raise ValueError(f"missing weights {missing[:5]}, unknown weights {unknown[:5]}")
        for name, t in expected.items():
            if tuple(weights[name].shape) != tuple(t.shape):
                raise ValueError(f"{name} has shape {tuple(weights[name].shape)}, the model needs {tuple(t.shape)}")
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in weights.items()})
    except Exception as err:
        detail = " ".join(str(err).split())  # one line
        raise error(f"{file_format} file {path} does not match its metadata: {detail}") from err
    return model.to(default_device(device)).eval(), meta


def describer_key(name: str, weights: str, settings: dict) -> str:
    """A describer's ``key``: ``name:weights:hash of settings``. ``weights`` fingerprints the model
    (:func:`file_fingerprint` of its file, or a hash of its state); ``settings`` are the decoding
    settings that change the output."""
    return f"{name}:{weights}:{key_hash(content_key(**settings), 16)}"


def file_fingerprint(path) -> str:
    """``file-`` and the first 16 hex digits of the SHA-256 of the model file at ``path``."""
    return "file-" + file_sha256(path)[:16]
