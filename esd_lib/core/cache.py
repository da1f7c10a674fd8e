"""Where generated data lives, and how it is written: atomically, keyed, checked on load.

Every cached artefact is one ``.npz`` file (no pickle) whose name carries a short hash of
everything that changes its content, and which stores that full key inside as ``_key``. A file
whose stored key differs from the expected one is stale; a file that cannot be read is corrupt.
Both raise :class:`CacheError`; :func:`get_or_build` rebuilds them.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_ENV = "ESD_CACHE"
REPO = Path(__file__).resolve().parents[2]


class CacheError(RuntimeError):
    """A cache file is missing, corrupt, or stale (built from other inputs)."""


def cache_root() -> Path:
    """The cache folder: ``$ESD_CACHE`` if set, else ``cache/`` at the repository root."""
    env = os.environ.get(CACHE_ENV)
    root = Path(env) if env else REPO / "cache"
    root.mkdir(parents=True, exist_ok=True)
    return root


# ----------------------------------------------------------------------------- keys and hashes
def content_key(**parts) -> str:
    """A stable JSON string of the inputs that determine a file's content."""
    return json.dumps(parts, sort_keys=True, default=str)


def key_hash(key: str, n: int = 12) -> str:
    """First ``n`` hex digits of the SHA-256 of ``key`` (the short hash in cache file names)."""
    return hashlib.sha256(key.encode()).hexdigest()[:n]


def file_sha256(path: Path | str) -> str:
    """SHA-256 hex digest of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def folder_sha256(folder: Path | str) -> str:
    """SHA-256 over every file's relative name and bytes in ``folder`` (sorted)."""
    folder = Path(folder)
    h = hashlib.sha256()
    for p in sorted(q for q in folder.rglob("*") if q.is_file()):
        h.update(p.relative_to(folder).as_posix().encode() + b"\0")
        h.update(file_sha256(p).encode())
    return h.hexdigest()


def arrays_sha256(*arrays) -> str:
    """SHA-256 over the bytes of numpy arrays (their dtypes and shapes included)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# ----------------------------------------------------------------------------- writing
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


# ----------------------------------------------------------------------------- reading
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


def check_npz(path: Path, key: str, required=()) -> None:
    """Cheap validity check without loading the arrays: the file opens, its key matches and it
    holds the ``required`` members; CacheError otherwise."""
    path = Path(path)
    if not path.exists():
        raise CacheError(f"{path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = str(data["_key"])
            names = set(data.files)
    except (zipfile.BadZipFile, OSError, ValueError, KeyError, EOFError) as err:
        raise CacheError(f"{path} is corrupt: {err}") from err
    if stored != key:
        raise CacheError(f"{path} is stale")
    if not set(required) <= names:
        raise CacheError(f"{path} lacks {sorted(set(required) - names)}")


def get_or_build(path: Path, key: str, build: Callable[[], dict[str, np.ndarray]],
                 what: str = "") -> dict[str, np.ndarray]:
    """The arrays cached at ``path`` under ``key``; built with ``build()`` and written first when
    the file is missing, corrupt or stale (a damaged file is named in a warning)."""
    try:
        return load_npz(path, key)
    except CacheError as err:
        if Path(path).exists():
            warnings.warn(f"rebuilding {what or Path(path).name}: {err}", stacklevel=2)
    arrays = build()
    atomic_savez(path, key, arrays)
    return load_npz(path, key)
