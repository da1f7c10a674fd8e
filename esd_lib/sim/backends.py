"""Simulator backends: where rooms and their pixels come from.

Everything downstream of the viewpoint cache (scores, worlds, demonstrations, training,
evaluation) only needs a *room* and the renders of its viewpoints. A backend provides both:

    backend = get_backend("procedural")        # or "ai2thor", or a name you registered
    room = backend.load_room("FloorPlan201")   # Room-like: see below
    frames = backend.render(room, room.all_viewpoints()[:8], size=64, camera=Camera())

A room must offer what the pipeline reads: ``room_id``, ``category``, ``width``, ``depth``,
``height``, ``instance_class`` (I,), ``reachable_positions()`` (P, 2) on the 0.25 m grid with
non-negative coordinates, ``position_index(x, z)``, ``all_viewpoints()`` (P * 8, 3) and a
``_cache`` dict (navigation tables are cached there); :class:`esd_lib.sim.Room` and its
subclasses do. ``render`` returns the dict of :func:`esd_lib.sim.render`: ``rgb`` uint8
(V, S, S, 3), ``class_ids`` and ``instance_ids`` int16 (V, S, S), ``depth`` float32 (V, S, S).

:class:`esd_lib.config.RenderSpec` names the backend (``backend="procedural"`` by default) and
the name is part of the cache key, so caches of different backends never mix.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

from esd_lib.sim.ai2thor_backend import AI2ThorBackend
from esd_lib.sim.camera import Camera
from esd_lib.sim.generate import GENERATOR_VERSION, load_room
from esd_lib.sim.render import RENDERER_VERSION, render
from esd_lib.sim.room import room_category

DEFAULT_BACKEND = "procedural"


@runtime_checkable
class Backend(Protocol):
    """What a simulator backend provides (see the module docstring for the room interface)."""

    #: True when rooms may be rendered in worker processes (a process pool per build).
    #: False for backends holding a stateful simulator process, e.g. AI2-THOR's Unity.
    parallel: bool

    def load_room(self, room_id: str):
        """The room of ``room_id`` (Room-like); ValueError for an unknown id."""

    def check_room_id(self, room_id: str) -> None:
        """Cheap validation of an id before any work starts; ValueError when it is bad."""

    def render(self, room, viewpoints, size: int, camera: Camera) -> dict:
        """Frames of (V, 3) viewpoints (x, z, heading); ValueError for a bad viewpoint."""

    def cache_fields(self) -> dict:
        """Whatever changes the pixels (versions, settings): goes into the views cache key."""


class ProceduralBackend:
    """The kit's own procedural rooms and torch ray caster (:mod:`esd_lib.sim`)."""

    parallel = True

    def load_room(self, room_id: str):
        return load_room(room_id)

    def check_room_id(self, room_id: str) -> None:
        room_category(room_id)

    def render(self, room, viewpoints, size: int = 64, camera: Camera | None = None) -> dict:
        return render(room, viewpoints, size=size, camera=camera)

    def cache_fields(self) -> dict:
        # exactly the fields the views key had before backends existed, so old caches stay valid
        return {"generator": GENERATOR_VERSION, "renderer": RENDERER_VERSION}


BACKENDS: dict[str, Backend] = {DEFAULT_BACKEND: ProceduralBackend()}


def register_backend(name: str, backend: Backend) -> Backend:
    """Make ``backend`` available as ``RenderSpec(backend=name)``; replaces any earlier one.

    Registration is per process: a backend registered at run time is not seen by worker
    processes started with ``spawn``; backends with ``parallel = False`` render in-process.
    """
    if not isinstance(name, str) or not name:
        raise ValueError(f"a backend name must be a non-empty string, got {name!r}")
    missing = [m for m in ("load_room", "check_room_id", "render", "cache_fields")
               if not callable(getattr(backend, m, None))]
    if missing or not hasattr(backend, "parallel"):
        raise TypeError(f"{backend!r} is not a backend: missing {missing or ['parallel']}")
    BACKENDS[name] = backend
    return backend


def get_backend(name: str = DEFAULT_BACKEND) -> Backend:
    """The backend registered as ``name``.

    ``"ai2thor"`` is created on first use with :class:`~esd_lib.sim.ai2thor_backend.AI2ThorBackend`'s
    defaults (ai2thor itself is only imported when a room is loaded); register your own
    ``AI2ThorBackend(...)`` under that name to choose a platform or a local build.
    """
    if name not in BACKENDS and name == "ai2thor":
        BACKENDS[name] = AI2ThorBackend()
    try:
        return BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; registered: {sorted(BACKENDS)} "
                         "(add one with esd_lib.sim.register_backend)") from None
