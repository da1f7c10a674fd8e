"""Captioner files: save, load and hash the Show-and-Tell model of :mod:`esd_lib.captioner`.

Files are torch state dicts that load with ``torch.load(weights_only=True)`` (no pickle): the
weights (float16 by default) plus a JSON metadata string (format, version, vocabulary, config,
report) stored as a uint8 tensor under :data:`_META_KEY`. :func:`load_captioner` raises
:class:`CaptionerFileError` for a missing, corrupt or foreign file; :func:`weights_sha256` is the
cache key of everything derived from a captioner file.

Every public name here is re-exported by :mod:`esd_lib.captioner`, so
``from esd_lib.captioner import save_captioner, load_captioner`` keeps working::

    save_captioner("captioner.pt", model, model.vocab, model.config, report={"history": history})
    model, vocab, meta = load_captioner("captioner.pt")
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from .cache import CacheError, atomic_write


FILE_FORMAT = "esd-show-and-tell"
FILE_VERSION = 1
_META_KEY = "__meta_json__"  # the JSON metadata, as a uint8 tensor inside the state dict


class CaptionerFileError(CacheError):
    """A captioner file is missing, corrupt, or not a captioner file of this kit."""


def save_captioner(path, model: ShowAndTell, vocab: Vocabulary, config: CaptionerConfig,
                   report: dict | None = None, half: bool = True) -> Path:
    """Write weights (float16 when ``half``) + JSON metadata to ``path`` atomically (tmp + os.replace).

    The file is a flat dict of tensors: it loads with ``torch.load(path, weights_only=True)``.
    """
    if len(vocab) != model.out.out_features:
        raise ValueError(f"vocabulary of {len(vocab)} words, but the model predicts {model.out.out_features}")
    path = Path(path)
    meta = {"format": FILE_FORMAT, "version": FILE_VERSION, "vocab": vocab.to_json(),
            "config": config.to_json(), "report": report or {}}
    blob = json.dumps(meta, sort_keys=True, default=_json_default).encode()
    state = {}
    for name, t in model.state_dict().items():
        t = t.detach().cpu()
        state[name] = t.half() if half and t.is_floating_point() else t.clone()
    state[_META_KEY] = torch.frombuffer(bytearray(blob), dtype=torch.uint8)
    return atomic_write(path, lambda f: torch.save(state, f))


def _json_default(obj):
    """JSON for report values that json cannot write: numpy scalars/arrays, tensors, paths."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"report value of type {type(obj).__name__} is not JSON-serialisable")


def load_captioner(path, device=None) -> tuple[ShowAndTell, Vocabulary, dict]:
    """Load a file written by :func:`save_captioner`: (model in eval mode, vocab, metadata dict).

    Raises :class:`CaptionerFileError` when the file is missing, corrupt or of another format.
    """
    path = Path(path)
    if not path.is_file():
        raise CaptionerFileError(f"captioner file not found: {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
        meta = json.loads(bytes(state.pop(_META_KEY).numpy()).decode())
    except Exception as e:  # truncated zip, foreign pickle, missing metadata, bad JSON, ...
        raise CaptionerFileError(f"corrupt or foreign captioner file {path}: {type(e).__name__}: {e}") from e
    if not isinstance(meta, dict) or meta.get("format") != FILE_FORMAT or meta.get("version") != FILE_VERSION:
        found = {k: meta.get(k) for k in ("format", "version")} if isinstance(meta, dict) else type(meta).__name__
        raise CaptionerFileError(f"{path} is not a {FILE_FORMAT} v{FILE_VERSION} file (found {found})")
    try:
        vocab = Vocabulary.from_json(meta["vocab"])
        config = CaptionerConfig.from_json(meta["config"])
        model = ShowAndTell(vocab, config)
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    except Exception as e:
        raise CaptionerFileError(f"captioner file {path} does not match its metadata: {e}") from e
    return model.to(default_device(device)).eval(), vocab, meta


def weights_sha256(path) -> str:
    """SHA-256 hex digest of a file's bytes (a cache key for everything derived from the captioner)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# Imported last, not first: esd_lib.captioner re-exports this module's names from its own last
# line, so each of the two must define its names before importing the other. Then either may be
# imported first. (The functions above only look these names up when called.)
from .captioner import CaptionerConfig, ShowAndTell, Vocabulary, default_device  # noqa: E402
