"""The viewpoint cache: every viewpoint of a room rendered once, one file per room.

room -> viewpoints (reachable positions x 8 headings) -> renders. :func:`views_file` locates a
room's file once (a :class:`ViewsFile`: its key, path and layout), and the stages below take it
from there: the scores and the segmenter's predictions are keyed by its ``key``. ``build_views``
renders the rooms that are not cached yet, in parallel through any ``concurrent.futures.Executor``
(a process pool by default), with a progress bar; ``load_views`` reads one room back. Files are
keyed by the room id, the backend (procedural by default, see :mod:`esd_lib.sim`) and
its versions, the render size and the camera, so changing any of them rebuilds instead of
silently reusing old pixels. A killed build resumes: finished rooms are complete files,
unfinished ones do not exist.
"""
from __future__ import annotations

import ctypes
import dataclasses
import functools
import os
import re
import signal
import warnings
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from esd_lib.config import RenderSpec
from esd_lib.core.cache import (
    CacheError,
    atomic_savez,
    cache_root,
    check_layout,
    check_npz,
    content_key,
    get_or_build,
    key_hash,
    load_npz,
    load_npz_member,
    writable_subfolder,
)
from esd_lib.sim import DEFAULT_BACKEND, get_backend

VIEWS_FORMAT = 1  # bump when the file layout changes
VIEW_ARRAYS = ("viewpoints", "rgb", "class_ids", "instance_ids", "depth")


@dataclass
class RoomViews:
    """All rendered viewpoints of one room; viewpoint index ``v = p * 8 + h``.

    Attributes:
        room_id: the room.
        viewpoints: float32 (V, 3), (x, z, heading) of each viewpoint.
        rgb: uint8 (V, S, S, 3).
        class_ids: uint8 (V, S, S), ids into ``esd_lib.sim.CLASS_NAMES``.
        instance_ids: uint16 (V, S, S), ids into ``room.instance_class``.
        depth: float16 (V, S, S), metres along the camera's forward axis.
        backend: name of the backend that rendered them (its ``load_room`` gives the room).
    """

    room_id: str
    viewpoints: np.ndarray
    rgb: np.ndarray
    class_ids: np.ndarray
    instance_ids: np.ndarray
    depth: np.ndarray
    backend: str = DEFAULT_BACKEND

    def __len__(self) -> int:
        return len(self.viewpoints)


def views_key(room_id: str, spec: RenderSpec) -> str:
    fields = get_backend(spec.backend).cache_fields()
    if spec.backend != DEFAULT_BACKEND:  # procedural keys stay as they were before backends
        fields = {"backend": spec.backend, **fields}
    return content_key(
        kind="views", format=VIEWS_FORMAT, room_id=room_id, size=spec.size,
        camera=dataclasses.asdict(spec.camera), **fields,
    )


@dataclass(frozen=True)
class ViewsFile:
    """One room's render cache file, located once and passed down the data flow: every cache made
    from the renders (scores, the segmenter's predictions, observation banks) is keyed by ``key``,
    so re-rendering rebuilds them, and every reader checks the file against it.

    Attributes:
        room_id: the room.
        spec: how its viewpoints are rendered (backend, size, camera).
        key: the renders' content key (:func:`views_key`).
        path: the file, ``<cache>/views/<room>[-<backend>]-<size>px-<hash of key>.npz``.
    """

    room_id: str
    spec: RenderSpec
    key: str
    path: Path

    @property
    def root(self) -> Path:
        """The cache folder the file lies in (``views/`` below it)."""
        return self.path.parents[1]

    @functools.cached_property
    def layout(self) -> dict:
        """name -> (shape, dtype) of each array: the room's viewpoints and the spec's size."""
        v, s = len(load_spec_room(self.room_id, self.spec).all_viewpoints()), self.spec.size
        return {"viewpoints": ((v, 3), np.float32), "rgb": ((v, s, s, 3), np.uint8),
                "class_ids": ((v, s, s), np.uint8), "instance_ids": ((v, s, s), np.uint16),
                "depth": ((v, s, s), np.float16)}

    def check(self) -> None:
        """CacheError naming the file unless it is readable, of this key and of this layout."""
        check_npz(self.path, self.key, VIEW_ARRAYS, self.layout)

    def is_cached(self) -> bool:
        """True when a readable, up-to-date file exists."""
        try:
            self.check()
            return True
        except CacheError:
            return False

    def read(self, name: str) -> np.ndarray:
        """One array of the file (``"rgb"``, ``"class_ids"``, ...), the others left on disk."""
        return load_npz_member(self.path, self.key, name)

    def write(self) -> None:
        """Render every viewpoint and write the file atomically."""
        atomic_savez(self.path, self.key, render_room(self.room_id, self.spec))

    def load(self, build: bool = True) -> RoomViews:
        """All arrays of the file; rendered first when missing or stale and ``build``."""
        if build:
            def render() -> dict[str, np.ndarray]:
                writable_subfolder(self.root, "views")  # before rendering, not at the write
                return render_room(self.room_id, self.spec)

            arrays = get_or_build(self.path, self.key, render, what=f"the renders of {self.room_id}",
                                  layout=self.layout)
        else:
            arrays = load_npz(self.path, self.key)
            check_layout(self.path, {n: (a.shape, a.dtype) for n, a in arrays.items()}, self.layout)
        return RoomViews(room_id=self.room_id, backend=self.spec.backend, **arrays)


def views_file(room_id: str, spec: RenderSpec = RenderSpec(), root: Path | None = None) -> ViewsFile:
    """The :class:`ViewsFile` of a room rendered with ``spec`` under ``root`` (default :func:`cache_root`)."""
    root = cache_root() if root is None else Path(root)
    key = views_key(room_id, spec)
    tag = "" if spec.backend == DEFAULT_BACKEND else "-" + re.sub(r"[^A-Za-z0-9_.-]", "_", spec.backend)
    return ViewsFile(room_id, spec, key, root / "views" / f"{room_id}{tag}-{spec.size}px-{key_hash(key)}.npz")


def load_spec_room(room_id: str, spec: RenderSpec = RenderSpec()):
    """The room of ``room_id`` in the spec's backend (a :class:`esd_lib.sim.Room` or Room-like)."""
    return get_backend(spec.backend).load_room(room_id)


def render_room(room_id: str, spec: RenderSpec, batch: int = 512) -> dict[str, np.ndarray]:
    """Render every viewpoint of a room in batches; arrays as stored in the cache."""
    backend = get_backend(spec.backend)
    room = backend.load_room(room_id)
    viewpoints = room.all_viewpoints()
    chunks = [backend.render(room, viewpoints[i:i + batch], size=spec.size, camera=spec.camera)
              for i in range(0, len(viewpoints), batch)]
    return {
        "viewpoints": viewpoints,
        "rgb": np.concatenate([c["rgb"] for c in chunks]),
        "class_ids": np.concatenate([c["class_ids"] for c in chunks]).astype(np.uint8),
        "instance_ids": np.concatenate([c["instance_ids"] for c in chunks]).astype(np.uint16),
        "depth": np.concatenate([c["depth"] for c in chunks]).astype(np.float16),
    }


def _end_with_parent() -> None:
    """Pool-worker initialiser: on Linux, ask the kernel to send SIGKILL to this worker when its
    parent dies (even by SIGKILL), so no worker outlives a killed build."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG: atomic writes make a hard stop safe
    except OSError:  # not Linux: the parent's SIGTERM handler still shuts the pool down
        pass


def _terminate_workers(pool: ProcessPoolExecutor) -> None:
    """SIGTERM every worker process of ``pool`` (a half-written room is a temporary file named after its
    writer, removed by the next run: atomic writes make a hard stop safe)."""
    for process in list((getattr(pool, "_processes", None) or {}).values()):
        if process.is_alive():
            process.terminate()


def _build_one(views: ViewsFile, threads: int | None) -> str:
    """Worker: render one room and write its cache file (runs in a pool process)."""
    if threads:
        torch.set_num_threads(threads)
    views.write()
    return views.room_id


def check_written(views: ViewsFile) -> None:
    """RuntimeError unless the cache file a worker of an outside executor wrote is visible here."""
    if not views.path.exists():
        raise RuntimeError(f"a worker rendered {views.room_id} but {views.path} is not visible here: the "
                           "executor's workers must see the cache folder under the same path (ESD_CACHE on a "
                           "shared filesystem) and run the same version of the kit")


def build_views(
    room_ids, spec: RenderSpec = RenderSpec(), executor: Executor | None = None,
    root: Path | None = None, progress: bool = True,
) -> dict[str, ViewsFile]:
    """Render and cache every room of ``room_ids`` that is not cached yet; returns their files.

    Rooms already cached (readable, same key) are skipped, so a killed build resumes. A corrupt
    or stale file is reported and rebuilt. ``executor`` may be any ``concurrent.futures``
    Executor (e.g. a dask.distributed Client's executor, :mod:`esd_lib.core.cluster`);
    by default a process pool with one worker per CPU core, each torch-single-threaded. Workers
    of an outside executor write the files themselves, under ``root`` as this process sees it, so
    they must share that folder (a file they wrote that is not visible here is a RuntimeError).
    Backends that hold a simulator process (``parallel = False``, e.g. AI2-THOR) always render in
    this process, one room after another.
    """
    if isinstance(room_ids, str):  # list("FloorPlan1") would be ten unknown one-letter rooms
        raise TypeError(f"room_ids must be a list of room ids, got the string {room_ids!r} (use [{room_ids!r}])")
    room_ids = list(dict.fromkeys(room_ids))
    backend = get_backend(spec.backend)
    for rid in room_ids:
        backend.check_room_id(rid)  # fail fast on bad ids, before any work starts
    root = cache_root() if root is None else Path(root)
    files = {rid: views_file(rid, spec, root) for rid in room_ids}
    todo = []
    for views in files.values():
        try:
            views.check()
        except CacheError as err:
            if views.path.exists():
                warnings.warn(f"rebuilding {views.room_id}: {err}", stacklevel=2)
            todo.append(views)
    if todo:
        writable_subfolder(root, "views")  # a read-only views/ fails here, not after the first room's rendering
        if executor is not None and not backend.parallel:
            warnings.warn(f"backend {spec.backend!r} holds one simulator process: rendering in this "
                          "process, the executor is not used", stacklevel=2)
            executor = None
        own = executor is None
        workers = min(len(todo), os.cpu_count() or 1)
        if own and workers > 1 and backend.parallel:
            executor = ProcessPoolExecutor(max_workers=workers, initializer=_end_with_parent)
        try:
            bar = tqdm(total=len(todo), desc=f"rendering {len(todo)} rooms", disable=not progress)
            if executor is None:  # one room or one core: no pool needed
                for views in todo:
                    _build_one(views, None)
                    bar.update()
            else:
                futures = [executor.submit(_build_one, views, 1 if own else None) for views in todo]
                for views, fut in zip(todo, futures):
                    fut.result()
                    if not own:
                        check_written(views)
                    bar.update()
            bar.close()
        except BaseException:  # Ctrl-C or SIGTERM: end our workers now, not after their current room
            if own and isinstance(executor, ProcessPoolExecutor):
                _terminate_workers(executor)
            raise
        finally:
            if own and executor is not None:
                executor.shutdown(cancel_futures=True)
    return files


def load_views(room_id: str, spec: RenderSpec = RenderSpec(), root: Path | None = None,
               build: bool = True) -> RoomViews:
    """The cached renders of one room; renders it first when missing or stale and ``build``."""
    return views_file(room_id, spec, root).load(build)
