"""The viewpoint cache: every viewpoint of a room rendered once, one file per room.

room -> viewpoints (reachable positions x 8 headings) -> renders. ``build_views`` renders the
rooms that are not cached yet, in parallel through any ``concurrent.futures.Executor`` (a
process pool by default), with a progress bar; ``load_views`` reads one room back. Files are
keyed by the room id, the backend (procedural by default, see :mod:`esd_lib.sim.backends`) and
its versions, the render size and the camera, so changing any of them rebuilds instead of
silently reusing old pixels. A killed build resumes: finished rooms are complete files,
unfinished ones do not exist.
"""
from __future__ import annotations

import ctypes
import dataclasses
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


def views_path(room_id: str, spec: RenderSpec, root: Path | None = None) -> Path:
    root = cache_root() if root is None else Path(root)
    tag = "" if spec.backend == DEFAULT_BACKEND else "-" + re.sub(r"[^A-Za-z0-9_.-]", "_", spec.backend)
    return root / "views" / f"{room_id}{tag}-{spec.size}px-{key_hash(views_key(room_id, spec))}.npz"


def views_layout(room_id: str, spec: RenderSpec) -> dict:
    """name -> (shape, dtype) of each array of a room's cache file: its viewpoints and the spec's size."""
    v, s = len(load_spec_room(room_id, spec).all_viewpoints()), spec.size
    return {"viewpoints": ((v, 3), np.float32), "rgb": ((v, s, s, 3), np.uint8), "class_ids": ((v, s, s), np.uint8),
            "instance_ids": ((v, s, s), np.uint16), "depth": ((v, s, s), np.float16)}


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


def _build_one(room_id: str, spec: RenderSpec, root: str, threads: int | None) -> str:
    """Worker: render one room and write its cache file (runs in a pool process)."""
    if threads:
        torch.set_num_threads(threads)
    path = views_path(room_id, spec, Path(root))
    atomic_savez(path, views_key(room_id, spec), render_room(room_id, spec))
    return room_id


def is_cached(room_id: str, spec: RenderSpec, root: Path | None = None) -> bool:
    """True when a readable, up-to-date cache file exists for the room."""
    try:
        check_npz(views_path(room_id, spec, root), views_key(room_id, spec), VIEW_ARRAYS, views_layout(room_id, spec))
        return True
    except CacheError:
        return False


def check_written(room_id: str, spec: RenderSpec, root: Path) -> None:
    """RuntimeError unless the cache file a worker of an outside executor wrote is visible here."""
    path = views_path(room_id, spec, root)
    if not path.exists():
        raise RuntimeError(f"a worker rendered {room_id} but {path} is not visible here: the executor's workers "
                           "must see the cache folder under the same path (ESD_CACHE on a shared filesystem) "
                           "and run the same version of the kit")


def build_views(
    room_ids, spec: RenderSpec = RenderSpec(), executor: Executor | None = None,
    root: Path | None = None, progress: bool = True,
) -> dict[str, Path]:
    """Render and cache every room of ``room_ids`` that is not cached yet; returns their paths.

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
    todo = []
    for rid in room_ids:
        path = views_path(rid, spec, root)
        try:
            check_npz(path, views_key(rid, spec), VIEW_ARRAYS, views_layout(rid, spec))
        except CacheError as err:
            if path.exists():
                warnings.warn(f"rebuilding {rid}: {err}", stacklevel=2)
            todo.append(rid)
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
                for rid in todo:
                    _build_one(rid, spec, str(root), None)
                    bar.update()
            else:
                futures = [executor.submit(_build_one, rid, spec, str(root), 1 if own else None) for rid in todo]
                for rid, fut in zip(todo, futures):
                    fut.result()
                    if not own:
                        check_written(rid, spec, root)
                    bar.update()
            bar.close()
        except BaseException:  # Ctrl-C or SIGTERM: end our workers now, not after their current room
            if own and isinstance(executor, ProcessPoolExecutor):
                _terminate_workers(executor)
            raise
        finally:
            if own and executor is not None:
                executor.shutdown(cancel_futures=True)
    return {rid: views_path(rid, spec, root) for rid in room_ids}


def load_views(room_id: str, spec: RenderSpec = RenderSpec(), root: Path | None = None,
               build: bool = True) -> RoomViews:
    """The cached renders of one room; renders it first when missing or stale and ``build``."""
    path = views_path(room_id, spec, root)
    key, layout = views_key(room_id, spec), views_layout(room_id, spec)
    if build:
        def render() -> dict[str, np.ndarray]:
            writable_subfolder(path.parents[1], "views")  # before rendering, not at the write
            return render_room(room_id, spec)

        arrays = get_or_build(path, key, render, what=f"the renders of {room_id}", layout=layout)
    else:
        arrays = load_npz(path, key)
        check_layout(path, {n: (a.shape, a.dtype) for n, a in arrays.items()}, layout)
    return RoomViews(room_id=room_id, backend=spec.backend, **arrays)
