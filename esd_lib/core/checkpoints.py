"""Model files: atomic saves, safe loads, plain-dict metadata, resumable runs.

A checkpoint is a ``torch.save`` of a dict of state dicts (``"model"``, ``"optimizer"``, ...)
plus ``"meta"``: a JSON document stored as a uint8 tensor. So every file loads with
``torch.load(weights_only=True)`` (no pickle of arbitrary objects) and its metadata is a plain
dict. The captioner's files, IL and RL checkpoints all use this format.

Resumable runs (IL, RL) keep ``run_dir/last.pt`` and compare its ``meta["run_key"]`` with the
run's: a checkpoint of another run (other settings or inputs) is stale and is removed with a
warning, so a run never silently continues on different data.
"""
from __future__ import annotations

import hashlib
import json
import math
import pickle
import warnings
from dataclasses import asdict, fields
from pathlib import Path

import torch

from esd_lib.core.cache import atomic_write

WEIGHTS_SHA = "weights_sha256"  # metadata key: SHA-256 of the saved "model" state dict
ZIP_MAGIC = b"PK\x03\x04"  # how every file torch.save writes begins (a zip archive)


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, or not the kind of file asked for."""


def save_checkpoint(path: Path | str, state: dict, meta: dict) -> Path:
    """Write ``state`` (name -> state dict or tensor) and JSON ``meta`` to ``path`` atomically.

    The metadata also records the SHA-256 of ``state["model"]`` (when it is a state dict), so a file
    whose weights were replaced under its metadata is refused on load."""
    if isinstance(state.get("model"), dict):
        meta = {**meta, WEIGHTS_SHA: tensors_sha256(state["model"])}
    blob = json.dumps(meta, sort_keys=True, default=_json_default).encode()
    obj = {**state, "meta": torch.frombuffer(bytearray(blob), dtype=torch.uint8)}
    return atomic_write(Path(path), lambda f: torch.save(obj, f))


def _json_default(obj):
    """JSON for metadata values json cannot write: numpy scalars/arrays, tensors, paths."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metadata value of type {type(obj).__name__} is not JSON-serialisable")


def load_checkpoint(path: Path | str, device=None) -> tuple[dict, dict]:
    """(state, meta) of a file written by :func:`save_checkpoint`, read with ``weights_only=True``.

    CheckpointError names the file when it is missing, truncated or foreign.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} not found")
    with open(path, "rb") as f:
        if f.read(4) != ZIP_MAGIC:  # torch would read it as a legacy pickle and call it "pickled objects"
            raise CheckpointError(f"checkpoint {path} is not a torch checkpoint (not a zip file): damaged, "
                                  "truncated at the start, or another kind of file")
    try:
        obj = torch.load(path, map_location=device or "cpu", weights_only=True)
    except pickle.UnpicklingError:  # torch's own message advises weights_only=False: never do that here
        raise CheckpointError(f"checkpoint {path} is refused: it holds pickled Python objects, which could run "
                              "code on load (kit checkpoints hold only tensors and JSON metadata)") from None
    except Exception as err:  # truncated zip, not a torch file
        raise CheckpointError(f"checkpoint {path} cannot be read ({type(err).__name__}: {err})") from err
    try:
        meta = json.loads(bytes(obj.pop("meta").tolist()).decode())
    except Exception as err:  # not a dict, missing metadata, bad JSON
        raise CheckpointError(f"checkpoint {path} cannot be read ({type(err).__name__}: {err})") from err
    if not isinstance(meta, dict):
        raise CheckpointError(f"checkpoint {path} has no metadata dict")
    bad = next((name for name, t in _tensors(obj) if t.is_floating_point() and not torch.isfinite(t).all()), None)
    if bad is not None:
        raise CheckpointError(f"checkpoint {path} is damaged: {bad} holds NaN or infinite values")
    if WEIGHTS_SHA in meta and tensors_sha256(obj.get("model", {})) != meta[WEIGHTS_SHA]:
        raise CheckpointError(f"checkpoint {path} is damaged: its weights are not the ones saved with its metadata")
    return obj, meta


class JsonSettings:
    """``to_json``/``from_json`` of a model's settings dataclass (a describer's, the segmenter's),
    stored in its model file: tuples are written as lists and read back as tuples; keys of fields
    dropped in later versions are ignored."""

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_json(cls, d: dict):
        names = {f.name for f in fields(cls)}
        return cls(**{k: tuple(v) if isinstance(getattr(cls, k, None), tuple) else v
                      for k, v in d.items() if k in names})


def save_model_file(path: Path | str, model: torch.nn.Module, meta: dict, half: bool = True) -> Path:
    """Write a shipped model's weights (float16 when ``half``) under ``"model"`` with ``meta`` (its
    ``format`` and ``version`` among them) as a kit checkpoint, atomically."""
    weights = {}
    for name, t in model.state_dict().items():
        t = t.detach().cpu()
        weights[name] = t.half() if half and t.is_floating_point() else t.clone()
    return save_checkpoint(path, {"model": weights}, meta)


def load_model_file(path: Path | str, file_format: str, version: int, error: type[CheckpointError],
                    hint: str) -> tuple[dict, dict]:
    """(state, meta) of a file of :func:`save_model_file` that must be ``file_format`` v``version``;
    ``error`` (a CheckpointError) names the file and ends with ``hint`` (how to remake it) when it
    is missing, corrupt or of another format."""
    try:
        state, meta = load_checkpoint(path)
    except CheckpointError as err:
        raise error(f"{err}; {hint}") from err
    if meta.get("format") != file_format or meta.get("version") != version:
        found = {k: meta.get(k) for k in ("format", "version")}
        raise error(f"{path} is not a {file_format} v{version} file (found {found}); {hint}")
    return state, meta

def _tensors(obj, prefix: str = ""):
    """(dotted name, tensor) of every tensor in nested dicts and lists."""
    if isinstance(obj, torch.Tensor):
        yield prefix.rstrip("."), obj
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _tensors(v, f"{prefix}{k}.")
    elif isinstance(obj, (list, tuple)):
        for k, v in enumerate(obj):
            yield from _tensors(v, f"{prefix}{k}.")


def tensors_sha256(state: dict) -> str:
    """SHA-256 over a state dict's tensors (names, dtypes, shapes, bytes), in name order."""
    h = hashlib.sha256()
    for name in sorted(state):
        t = state[name]
        if isinstance(t, torch.Tensor):
            h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
            h.update(t.detach().cpu().contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def resume(run_dir: Path | str, run_key: dict, device=None, files=("last.pt", "best.pt", "history.json")):
    """(state, meta) of ``run_dir/last.pt`` when it belongs to the run ``run_key``, else None.

    A checkpoint that cannot be read, that was made by another run, or whose run validated but
    lost its best.pt, is reported with a warning and removed together with the run's other
    ``files``; the run then starts over.
    """
    run_dir = Path(run_dir)
    last = run_dir / "last.pt"
    if not last.exists():
        return None
    try:
        state, meta = load_checkpoint(last, device)
        if meta.get("run_key") != json.loads(json.dumps(run_key)):
            reason = "it was made by another run (settings or inputs differ: " + ", ".join(
                differences(meta.get("run_key"), json.loads(json.dumps(run_key)))) + ")"
        elif (run_dir / "best.pt").exists():
            load_checkpoint(run_dir / "best.pt")  # a damaged best.pt must not survive a resume
            return state, meta
        elif _validated(meta):
            reason = f"{run_dir / 'best.pt'} is missing though {last.name} records a best score of {meta['best']:.4g}"
        else:
            return state, meta
    except CheckpointError as err:
        reason = str(err)
    warnings.warn(f"starting {run_dir} over: its checkpoint is stale, {reason}", stacklevel=3)
    for name in files:
        (run_dir / name).unlink(missing_ok=True)
    return None


def _validated(meta: dict) -> bool:
    """Whether a run's metadata records a best validation score (so it wrote a best.pt)."""
    best = meta.get("best")
    return isinstance(best, (int, float)) and math.isfinite(best)


def differences(old, new, prefix: str = "") -> list[str]:
    """Dotted names of the entries that differ between two nested dicts (run keys, configurations)."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return [prefix.rstrip(".") or "run key"] if old != new else []
    out = []
    for k in sorted(set(old) | set(new)):
        out += differences(old.get(k), new.get(k), f"{prefix}{k}.")
    return out


def resume_training(run_dir: Path | str, run_key: dict, model: torch.nn.Module, optimizer, device=None):
    """Continue a run: ``run_dir/last.pt`` of the run ``run_key`` loaded into ``model`` and
    ``optimizer``; returns its metadata, or None when the run starts fresh (see :func:`resume`)."""
    resumed = resume(run_dir, run_key, device)
    if resumed is None:
        return None
    state, meta = resumed
    model.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    return meta


def save_training(path: Path | str, model: torch.nn.Module, meta: dict, optimizer=None) -> Path:
    """:func:`save_checkpoint` of a model (and its optimizer, to resume from)."""
    state = {"model": model.state_dict()}
    if optimizer is not None:
        state["optimizer"] = optimizer.state_dict()
    return save_checkpoint(path, state, meta)


def state_dict_sha256(model: torch.nn.Module) -> str:
    """SHA-256 over a model's state dict (names, dtypes, shapes, bytes): a key for in-memory models."""
    h = hashlib.sha256()
    for name, t in model.state_dict().items():
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        flat = t.detach().cpu().contiguous().reshape(-1)  # 0-d tensors cannot be viewed as bytes
        h.update(flat.view(torch.uint8).numpy().tobytes())
    return h.hexdigest()
