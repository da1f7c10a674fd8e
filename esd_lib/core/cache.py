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
import re
import socket
import tempfile
import time
import warnings
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

CACHE_ENV = "ESD_CACHE"
REPO = Path(__file__).resolve().parents[2]


class CacheError(RuntimeError):
    """A cache file is missing, corrupt, or stale (built from other inputs)."""


def cache_root() -> Path:
    """The cache folder: ``$ESD_CACHE`` if set (a relative path is taken from the repository
    root, so the command line, papermill and JupyterLab agree), else ``cache/`` at the root.

    CacheError when it exists but is not a writable folder.
    """
    env = os.environ.get(CACHE_ENV)
    if env and not env.strip():  # a blank value would silently become a folder named by spaces
        raise CacheError(f"{CACHE_ENV}={env!r} is blank: set it to a folder, or unset it for cache/")
    root = Path(env).expanduser() if env else REPO / "cache"
    root = root if root.is_absolute() else REPO / root
    named = f"{CACHE_ENV}={env!r}" if env else "the cache folder"
    if root.exists() and not root.is_dir():
        raise CacheError(f"{named}: {root} is a file, not a folder (set {CACHE_ENV} to a writable folder)")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CacheError(f"{named}: {root} cannot be created ({err.strerror}; set {CACHE_ENV} to a writable "
                         "folder)") from None
    if not os.access(root, os.W_OK):
        raise CacheError(f"{named}: {root} is not writable (set {CACHE_ENV} to a writable folder)")
    return root


def writable_folder(path: Path, what: str, advice: tuple[str, str, str] = ("", "", "")) -> Path:
    """``path`` created if missing; CacheError (a RuntimeError) naming ``what`` when it is a file,
    cannot be created or is not writable, each message followed by its ``advice``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise CacheError(f"{what} {path} is a file, not a folder{advice[0]}")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise CacheError(f"{what} {path} cannot be created ({err.strerror}{advice[1]})") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise CacheError(f"{what} {path} is not writable{advice[2]}")
    return path


def writable_subfolder(root: Path, name: str) -> Path:
    """``root / name`` of the cache, created if missing; CacheError naming it (and ESD_CACHE) when it
    is a file or cannot be written, so a build fails before its work rather than at its first write."""
    return writable_folder(Path(root) / name, "the cache folder", (
        f" (remove it, or set {CACHE_ENV} to another folder)", f"; set {CACHE_ENV} to a writable folder",
        f" (make it writable, or set {CACHE_ENV} to a writable folder)"))


#: A temporary file older than this (seconds) is removed even when its writer's process cannot be
#: checked (another host, a reused process id, a name without a writer): no write takes a day.
TEMPORARY_MAX_AGE = 24 * 3600.0
_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname()) or "host"
_WRITER = re.compile(r"\.~(?P<host>[A-Za-z0-9-]+)~(?P<pid>\d+)~[^.]*\.tmp$")


def _writer_prefix(path: Path) -> str:
    """Prefix of a temporary file beside ``path``: the name, this host and this process id, so that
    :func:`remove_stale_temporaries` can tell a live writer's file from a killed one's."""
    return f"{path.name}.~{_HOST}~{os.getpid()}~"


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def is_stale_temporary(tmp: Path, max_age: float = TEMPORARY_MAX_AGE) -> bool:
    """Whether the ``*.tmp`` file ``tmp`` is left over by a killed write: its writer (named in the
    file name) is a process of this host that no longer runs, or the file is older than ``max_age``."""
    try:
        age = time.time() - tmp.stat().st_mtime
    except FileNotFoundError:
        return False
    if age > max_age:
        return True
    writer = _WRITER.search(tmp.name)
    if writer is None or writer["host"] != _HOST:
        return False  # a writer we cannot check: only the age removes it
    pid = int(writer["pid"])
    return pid != os.getpid() and not _process_alive(pid)


def remove_stale_temporaries(*folders, max_age: float = TEMPORARY_MAX_AGE) -> int:
    """Delete the ``*.tmp`` files a killed write left under ``folders``; returns how many.

    Only temporaries whose writing process has ended (or older than ``max_age`` seconds) go, so a
    run may start while another run writes to the same cache (:func:`is_stale_temporary`).
    """
    removed = 0
    for folder in folders:
        if Path(folder).is_dir():
            for tmp in Path(folder).rglob("*.tmp"):
                if is_stale_temporary(tmp, max_age):
                    tmp.unlink(missing_ok=True)
                    removed += 1
    return removed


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
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, fsync it, then ``os.replace`` it.

    A run killed mid-write leaves at most a stray ``*.tmp`` file named after its process
    (:func:`remove_stale_temporaries`),
    never a half-written file under the real name. The file gets the permissions the umask allows
    (a temporary file is created private). Every cache file and checkpoint is written through here.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_writer_prefix(path), suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as err:
        Path(tmp).unlink(missing_ok=True)
        if err.filename is None:  # a write error (a full disk) names no file: name the one being written
            raise OSError(err.errno, f"{err.strerror or err} writing {path} (folder {path.parent})") from err
        raise
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`): results, histories, records."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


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
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, EOFError, KeyError) as err:
        raise CacheError(f"cache file {path} is damaged ({type(err).__name__}: {err})") from err
    stored = str(arrays.pop("_key", ""))
    if stored != key:
        raise CacheError(f"cache file {path} is stale: built from {stored[:200]!r}, expected {key[:200]!r}")
    return arrays


def load_npz_member(path: Path, key: str, name: str) -> np.ndarray:
    """One array of a file written by :func:`atomic_savez` (the others stay on disk); CacheError
    if the file is missing, damaged, stale or lacks ``name``."""
    path = Path(path)
    if not path.exists():
        raise CacheError(f"cache file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            stored = str(data["_key"])
            if stored != key:
                raise CacheError(f"cache file {path} is stale: built from {stored[:200]!r}, expected {key[:200]!r}")
            return data[name]
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, KeyError, EOFError) as err:
        raise CacheError(f"cache file {path} is damaged or lacks {name} ({type(err).__name__}: {err})") from err


class LazyArray:
    """An array read on first use by ``load()`` and dropped again by :meth:`release`, so a list of
    rooms can be kept at the cost of their small tables and read one room at a time.

    Indexing, ``len``, ``shape``, ``dtype`` and ``np.asarray`` work as on the array itself.
    ``prepare`` (optional) builds whatever ``load`` reads, e.g. a cache file, without keeping the
    array: :meth:`prepare` runs it unless the array is already in memory.
    """

    def __init__(self, load: Callable[[], np.ndarray], shape: tuple, dtype,
                 prepare: Callable[[], None] | None = None):
        self._load, self.shape, self.dtype, self._array = load, tuple(shape), np.dtype(dtype), None
        self._prepare = prepare

    @property
    def loaded(self) -> bool:
        return self._array is not None

    def prepare(self) -> None:
        """Build the source ``load`` reads, keeping nothing in memory (no-op without a ``prepare``)."""
        if self._array is None and self._prepare is not None:
            self._prepare()

    def get(self) -> np.ndarray:
        if self._array is None:
            array = self._load()
            if tuple(array.shape) != self.shape or array.dtype != self.dtype:
                raise CacheError(f"expected an array of shape {self.shape} and dtype {self.dtype}, read "
                                 f"{tuple(array.shape)} {array.dtype}")
            self._array = array
        return self._array

    def release(self) -> None:
        self._array = None

    def __getitem__(self, index):
        return self.get()[index]

    def __len__(self) -> int:
        return self.shape[0]

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.get(), dtype=dtype)

    @property
    def nbytes(self) -> int:
        return int(np.prod(self.shape)) * self.dtype.itemsize


def member_layouts(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """(shape, dtype) of every array of an ``.npz`` file, read from the members' headers only."""
    layouts = {}
    with zipfile.ZipFile(path) as archive:
        for info in archive.infolist():
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                if version not in ((1, 0), (2, 0)):
                    raise ValueError(f"member {info.filename} has .npy format {version}, not 1.0 or 2.0")
                read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
                shape, _, dtype = read(member)
            layouts[info.filename.removesuffix(".npy")] = (tuple(shape), np.dtype(dtype))
    return layouts


def check_layout(path: Path, layouts: dict, expected: dict) -> None:
    """CacheError naming ``path`` and the member unless each ``expected`` name -> (shape, dtype) matches
    ``layouts`` (a None in an expected shape matches any length)."""
    for name, (shape, dtype) in expected.items():
        if name not in layouts:
            raise CacheError(f"cache file {path} lacks {name}")
        found_shape, found_dtype = layouts[name]
        fits = len(found_shape) == len(shape) and all(e is None or e == f for e, f in zip(shape, found_shape))
        if not fits or found_dtype != np.dtype(dtype):
            want = tuple("*" if e is None else e for e in shape)
            raise CacheError(f"cache file {path} has {name} of shape {found_shape} and dtype {found_dtype}, "
                             f"expected {want} {np.dtype(dtype)}")


def check_npz(path: Path, key: str, required=(), layout: dict | None = None) -> None:
    """Validity check without keeping the arrays: every member's CRC (a damaged member or deflate
    stream fails here, not at a later load), the stored key, the ``required`` members and, with
    ``layout`` (name -> (shape, dtype), see :func:`check_layout`), their shapes and dtypes;
    CacheError naming the file otherwise."""
    path = Path(path)
    if not path.exists():
        raise CacheError(f"{path} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            bad = archive.testzip()
        if bad is not None:
            raise zipfile.BadZipFile(f"member {bad} fails its CRC check")
        with np.load(path, allow_pickle=False) as data:
            stored = str(data["_key"])
            names = set(data.files)
        layouts = member_layouts(path) if layout else {}
    except (zipfile.BadZipFile, zlib.error, OSError, ValueError, KeyError, EOFError) as err:
        raise CacheError(f"cache file {path} is damaged ({type(err).__name__}: {err})") from err
    if stored != key:
        raise CacheError(f"{path} is stale")
    if not set(required) <= names:
        raise CacheError(f"{path} lacks {sorted(set(required) - names)}")
    if layout:
        check_layout(path, layouts, layout)


def get_or_build(path: Path, key: str, build: Callable[[], dict[str, np.ndarray]],
                 what: str = "", layout: dict | None = None) -> dict[str, np.ndarray]:
    """The arrays cached at ``path`` under ``key``; built with ``build()`` and written first when
    the file is missing, damaged, stale or, with ``layout`` (name -> (shape, dtype), see
    :func:`check_layout`), has members of other shapes or dtypes (such a file is named in a warning)."""
    try:
        arrays = load_npz(path, key)
        if layout:
            check_layout(path, {n: (a.shape, a.dtype) for n, a in arrays.items()}, layout)
        return arrays
    except CacheError as err:
        if Path(path).exists():
            warnings.warn(f"rebuilding {what or Path(path).name}: {err}", stacklevel=2)
    arrays = build()
    atomic_savez(path, key, arrays)
    arrays = load_npz(path, key)
    if layout:  # what build() made must fit too: a wrong layout is a bug, not a cache fault
        check_layout(path, {n: (a.shape, a.dtype) for n, a in arrays.items()}, layout)
    return arrays
