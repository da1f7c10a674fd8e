"""The embedded simulator: procedural AI2-THOR-style rooms and a batched torch ray caster.

room -> viewpoints -> renders:

>>> room = load_room("FloorPlan201")
>>> views = room.all_viewpoints()          # (P * 8, 3) x, z, heading
>>> frames = render(room, views[:16])      # rgb, class_ids, instance_ids, depth

Other simulators plug in as *backends* (below): ``get_backend("ai2thor")`` renders the real
AI2-THOR scenes (optional extra ``esd-kit[ai2thor]``). ``load_room`` and ``render`` here are the
procedural backend's.

**Simulator backends: where rooms and their pixels come from.** Everything downstream of the
viewpoint cache (scores, worlds, demonstrations, training, evaluation) only needs a *room* and
the renders of its viewpoints. A backend provides both:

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
import importlib
import sys
import types
from typing import Protocol, runtime_checkable

from esd_lib.sim.camera import Camera
from esd_lib.sim.generate import GENERATOR_VERSION, load_room
from esd_lib.sim.room import room_category

#: Where each public name lives. They are imported on first use (PEP 562), so that reading a room or
#: the run configuration does not import torch and the ray caster: the command line checks its
#: arguments in a fraction of a second.
_EXPORTS = {
    "camera": ("Camera",),
    "rays": ("camera_rays",),
    "classes": ("CLASS_ID", "CLASS_NAMES", "NUM_CLASSES", "STRUCTURAL", "segmentation_palette"),
    "generate": ("GENERATOR_VERSION", "load_room"),
    "render": ("RENDERER_VERSION", "render"),
    "room": ("AGENT_RADIUS", "CATEGORY_RANGES", "ROOM_IDS", "Room", "check_viewpoints", "room_category",
             "room_split", "rooms_of"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module 'esd_lib.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"esd_lib.sim.{_MODULE_OF[name]}"), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_MODULE_OF))


class _Package(types.ModuleType):
    """Importing the submodule ``esd_lib.sim.render`` sets the package's attribute ``render`` to that
    module; the package's ``render`` is the function, so submodules never replace an exported name."""

    def __setattr__(self, name, value):
        if name in _MODULE_OF and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


# ----------------------------------------------------------------------------- backends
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

    # the ray caster (torch) is imported when first used, so the run configuration, which names a
    # backend, loads without torch: a bad command-line setting is reported in a fraction of a second
    def render(self, room, viewpoints, size: int = 64, camera: Camera | None = None) -> dict:
        from esd_lib.sim.render import render
        return render(room, viewpoints, size=size, camera=camera)

    def cache_fields(self) -> dict:
        from esd_lib.sim.render import RENDERER_VERSION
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
        from esd_lib.sim.ai2thor_backend import AI2ThorBackend

        BACKENDS[name] = AI2ThorBackend()
    try:
        return BACKENDS[name]
    except KeyError:
        raise ValueError(f"unknown backend {name!r}; registered: {sorted(BACKENDS)} "
                         "(add one with esd_lib.sim.register_backend)") from None


__all__ = [
    "AGENT_RADIUS", "BACKENDS", "CATEGORY_RANGES", "CLASS_ID", "CLASS_NAMES", "DEFAULT_BACKEND", "GENERATOR_VERSION",
    "NUM_CLASSES", "RENDERER_VERSION", "ROOM_IDS", "STRUCTURAL", "Backend", "Camera", "ProceduralBackend", "Room",
    "camera_rays", "check_viewpoints", "get_backend", "load_room", "register_backend", "render", "room_category",
    "room_split", "rooms_of", "segmentation_palette",
]
