"""Large arrays written once to the cache and memory-mapped by every process that reads them.

An observation bank (every viewpoint's policy images, 0.8 GB on the paper preset) is read by each
training job; written once as an uncompressed ``.npy`` and opened with ``mmap_mode="c"``, its pages
sit once in the page cache, shared by all worker processes, instead of once per process. Beside
the array, ``<name>.json`` holds its key, shape and CRC-32; an array whose key, shape, size or
CRC does not match is stale or corrupt (:class:`~esd_lib.core.cache.CacheError`) and is rebuilt.
"""
from __future__ import annotations

import json
import warnings
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from esd_lib.core.cache import CacheError, atomic_write, atomic_write_text

CHUNK = 1 << 26  # 64 MiB per CRC step


def _crc32(array: np.ndarray) -> int:
    flat = array.reshape(-1).view(np.uint8)
    crc = 0
    for lo in range(0, len(flat), CHUNK):
        crc = zlib.crc32(flat[lo:lo + CHUNK], crc)
    return crc


def write_mapped(path: Path, key: str, shape: tuple[int, ...], parts: Iterable[np.ndarray]) -> Path:
    """Write the uint8 array of ``shape`` made of ``parts`` (concatenated along axis 0, streamed:
    never all in memory) to ``path`` (.npy) and its sidecar ``.json``, each atomically."""
    path = Path(path)
    crc, rows = 0, 0

    def write(f):
        nonlocal crc, rows
        np.lib.format.write_array_header_1_0(f, {"descr": "|u1", "fortran_order": False, "shape": tuple(shape)})
        for part in parts:
            part = np.ascontiguousarray(part, dtype=np.uint8)
            if part.shape[1:] != tuple(shape[1:]):
                raise ValueError(f"a part of shape {part.shape} does not fit an array of shape {shape}")
            crc = zlib.crc32(part.reshape(-1).view(np.uint8), crc)
            rows += len(part)
            f.write(part.tobytes())
        if rows != shape[0]:
            raise ValueError(f"the parts hold {rows} rows, the array {shape[0]}")

    atomic_write(path, write)
    meta = {"key": key, "shape": list(shape), "crc32": crc}
    atomic_write_text(path.with_suffix(".json"), json.dumps(meta))
    return path


def open_mapped(path: Path, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """The array at ``path`` memory-mapped copy-on-write (reads share the page cache); CacheError
    naming the file when it is missing, stale (another key or shape) or corrupt (size or CRC)."""
    path = Path(path)
    try:
        meta = json.loads(path.with_suffix(".json").read_text())
        array = np.load(path, mmap_mode="c", allow_pickle=False)
    except (OSError, ValueError) as err:
        raise CacheError(f"{path} cannot be read ({err})") from None
    if not isinstance(meta, dict):  # valid JSON of another shape ("[]"): damaged, so rebuilt, not a raw error
        raise CacheError(f"{path.with_suffix('.json')} is damaged: not the array's key, shape and CRC")
    if meta.get("key") != key or list(array.shape) != list(shape) or array.dtype != np.uint8:
        raise CacheError(f"{path} is stale: made for other inputs (shape {array.shape}, expected {tuple(shape)})")
    if _crc32(np.asarray(array)) != meta.get("crc32"):
        raise CacheError(f"{path} is corrupt: its CRC-32 does not match")
    return array


def get_or_build_mapped(path: Path, key: str, shape: tuple[int, ...],
                        parts: Callable[[], Iterable[np.ndarray]], what: str = "the array") -> np.ndarray:
    """:func:`open_mapped`, building the file from ``parts()`` first when it is missing, stale or
    corrupt (a warning names a stale or corrupt one)."""
    path = Path(path)
    if path.exists():
        try:
            return open_mapped(path, key, shape)
        except CacheError as err:
            warnings.warn(f"rebuilding {what}: {err}", stacklevel=2)
    write_mapped(path, key, shape, parts())
    return open_mapped(path, key, shape)
