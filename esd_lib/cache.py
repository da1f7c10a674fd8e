"""Where generated data lives, and how it is written: atomically, keyed, checked on load.

Every cached artefact is one ``.npz`` file (no pickle) whose name carries a short hash of
everything that changes its content, and which stores that full key inside as ``_key``. A file
whose stored key differs from the expected one is stale; a file that cannot be read is corrupt.
Both raise :class:`CacheError`, and builders rebuild them.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

CACHE_ENV = "ESD_CACHE"


class CacheError(RuntimeError):
    """A cache file is missing, corrupt, or stale (built from other inputs)."""


def cache_root() -> Path:
    """The cache folder: ``$ESD_CACHE`` if set, else ``cache/`` at the repository root."""
    env = os.environ.get(CACHE_ENV)
    root = Path(env) if env else Path(__file__).resolve().parents[1] / "cache"
    root.mkdir(parents=True, exist_ok=True)
    return root


def content_key(**parts) -> str:
    """A stable JSON string of the inputs that determine a file's content."""
    return json.dumps(parts, sort_keys=True, default=str)


def key_hash(key: str, n: int = 12) -> str:
    return hashlib.sha256(key.encode()).hexdigest()[:n]


def atomic_write(path: Path, write) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, fsync it, then ``os.replace`` it.

    A run killed mid-write leaves at most a stray ``*.tmp`` file, never a half-written file
    under the real name. Every cache file and checkpoint of the kit is written through here.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_savez(path: Path, key: str, arrays: dict[str, np.ndarray], compress: bool = True) -> Path:
    """Write arrays and their key to ``path`` atomically (see :func:`atomic_write`)."""
    save = np.savez_compressed if compress else np.savez
    return atomic_write(path, lambda f: save(f, _key=np.array(key), **arrays))


def load_npz(path: Path, key: str) -> dict[str, np.ndarray]:
    """Read a file written by :func:`atomic_savez`; CacheError if missing, corrupt or stale."""
    path = Path(path)
    if not path.exists():
        raise CacheError(f"cache file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as err:
        raise CacheError(f"cache file {path} is corrupt ({err}); delete it or rebuild") from err
    stored = str(arrays.pop("_key", ""))
    if stored != key:
        raise CacheError(f"cache file {path} is stale: built from {stored[:200]!r}, expected {key[:200]!r}")
    return arrays
