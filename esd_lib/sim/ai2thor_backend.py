"""The AI2-THOR backend: the real iTHOR FloorPlan scenes through ``ai2thor.controller.Controller``.

Optional extra: ``pip install 'esd-kit[ai2thor]'``. Use it like the procedural backend::

    from esd_lib.sim import register_backend
    from esd_lib.sim.ai2thor_backend import AI2ThorBackend
    register_backend("ai2thor", AI2ThorBackend(platform="CloudRendering"))   # headless GPU
    spec = RenderSpec(size=64, backend="ai2thor")
    build_views(["FloorPlan201"], spec)    # then scores, worlds, demonstrations as usual

How a scene becomes a kit room (:mod:`esd_lib.sim.ai2thor_room`): ``reset(scene=room_id)``,
``GetReachablePositions`` snapped onto the kit's 0.25 m grid in a local frame (the world
coordinates are kept for teleporting), and an instance table of every object id of the scene.
A viewpoint (x, z, heading) is rendered by ``TeleportFull`` to the position's world
coordinates with ``rotation=dict(x=0, y=heading, z=0)``, ``horizon=camera.horizon_deg``,
``standing=True, forceAction=True``; AI2-THOR refuses 45-degree rotation steps with
``snapToGrid=True``, so the controller runs with ``snapToGrid=False, rotateStepDegrees=45``.
Per view: RGB from ``event.frame``, depth (metres) from ``event.depth_frame``, instance ids
from ``event.instance_segmentation_frame`` through ``event.color_to_object_id``, class ids from
the instances' objectType (pixels of an unknown colour take the class of their semantic
segmentation colour, if any). The camera's ``eye_height`` and ``near`` are not used: AI2-THOR's
standing agent has its own camera height.

AI2-THOR holds one Unity process, so rooms render one after another in this process
(``parallel = False``), one ``TeleportFull`` per viewpoint. The kit cannot run AI2-THOR on its
CI, so its speed is not measured here; expect tens of steps per second with depth and
segmentation frames, i.e. minutes per room where the procedural ray caster needs a second.
"""
from __future__ import annotations

import importlib.util
import json
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np

from esd_lib.core.cache import cache_root, content_key, key_hash
from esd_lib.paper import GRID_STEP
from esd_lib.sim.ai2thor_room import ThorRoom, name_class_id, thor_room
from esd_lib.sim.camera import Camera
from esd_lib.sim.room import EXTRA_PREFIX, check_viewpoints

AI2THOR_BACKEND_VERSION = 1  # bump when the room mapping or the pixels it stores change

INSTALL_HELP = (
    "AI2-THOR is not installed: pip install 'esd-kit[ai2thor]' (or pip install 'ai2thor>=5.0'). "
    "It starts a Unity build (downloaded on first start, about 0.5 GB, into ~/.ai2thor) that needs "
    "an X display (DISPLAY set), or AI2ThorBackend(platform='CloudRendering') on a Linux machine "
    "with a GPU and libvulkan1 (apt-get install libvulkan1); offline, pass "
    "local_executable_path= to an unpacked build."
)


def _default_controller(**kwargs):
    """``ai2thor.controller.Controller(**kwargs)``, imported only now (the extra is optional)."""
    try:
        from ai2thor.controller import Controller
    except ImportError as err:
        raise ImportError(INSTALL_HELP) from err
    try:
        return Controller(**kwargs)
    except Exception as err:  # no display, no Vulkan, no build to download: say what to do
        raise RuntimeError(f"could not start AI2-THOR ({type(err).__name__}: {err}). {INSTALL_HELP}") from err


def _builtin(value):
    """JSON fallback for numpy scalars and arrays (AI2-THOR sends plain floats; fakes may not)."""
    return value.tolist() if hasattr(value, "tolist") else str(value)


class AI2ThorBackend:
    """Rooms and renders from AI2-THOR (see the module docstring).

    Args:
        controller_factory: ``f(**kwargs) -> controller``; default ``ai2thor.controller.Controller``.
            Anything with ``reset(scene=..., **params)``, ``step(action=..., **args) -> event``
            and ``last_event`` works (the tests pass a fake).
        grid_size: AI2-THOR's gridSize; must be the kit's 0.25 m (its actions step 0.25 m).
        width, height: resolution to start with; ``render`` switches to its ``size``.
        field_of_view: degrees to start with; ``render`` switches to ``camera.fov_deg``.
        platform: e.g. ``"CloudRendering"`` (headless, needs libvulkan1); None uses a display.
        local_executable_path: an unpacked Unity build, so nothing is downloaded.
        semantic: also render semantic segmentation (class of pixels of unknown colour).
        room_root: folder for the scene descriptions (reachable positions, objects), so a room
            loads again without starting AI2-THOR; None: ``<cache>/ai2thor-rooms``; False: off.
        position_tolerance: metres a reachable position may be off the grid before it is dropped.
        **controller_kwargs: more Controller / Initialize parameters (quality, agentMode, ...).
    """

    parallel = False

    def __init__(self, controller_factory=None, grid_size: float = GRID_STEP, width: int = 64,
                 height: int = 64, field_of_view: float = 90.0, platform=None,
                 local_executable_path: str | None = None, semantic: bool = True,
                 room_root: Path | str | None | bool = None, position_tolerance: float = 0.01,
                 **controller_kwargs):
        if abs(grid_size - GRID_STEP) > 1e-9:
            raise ValueError(f"grid_size must be {GRID_STEP} m: the kit's moves step {GRID_STEP} m")
        self.controller_factory = controller_factory or _default_controller
        self.grid_size = grid_size
        self.width, self.height, self.field_of_view = int(width), int(height), float(field_of_view)
        self.platform, self.local_executable_path = platform, local_executable_path
        self.semantic, self.room_root, self.position_tolerance = semantic, room_root, position_tolerance
        self.controller_kwargs = controller_kwargs
        self.controller = None
        self._state = None  # (scene, width, height, fov) the controller is at
        self._rooms: dict[str, ThorRoom] = {}
        self._warned: set = set()

    def check_available(self) -> None:
        """ImportError (how to install it) when this backend would import ai2thor and it is not installed;
        nothing is started. Called before a run's work (``python -m esd_lib``)."""
        if self.controller_factory is _default_controller and importlib.util.find_spec("ai2thor") is None:
            raise ImportError(INSTALL_HELP)

    # ------------------------------------------------------------------ controller
    def init_params(self, width: int, height: int, fov: float) -> dict:
        """Initialize parameters sent with every reset."""
        return dict(gridSize=self.grid_size, snapToGrid=False, rotateStepDegrees=45,
                    renderDepthImage=True, renderInstanceSegmentation=True,
                    renderSemanticSegmentation=self.semantic, fieldOfView=float(fov),
                    width=int(width), height=int(height), **self.controller_kwargs)

    def _goto(self, scene: str, width=None, height=None, fov=None):
        """Put the controller on ``scene`` at a resolution and field of view (reset if needed)."""
        if self._state is not None and width is None:  # any resolution will do
            width, height, fov = self._state[1:]
        state = (scene, int(width or self.width), int(height or self.height), float(fov or self.field_of_view))
        if state == self._state:
            return
        params = self.init_params(*state[1:])
        if self.controller is None:
            extra = {k: v for k, v in (("platform", self.platform),
                                       ("local_executable_path", self.local_executable_path)) if v is not None}
            self.controller = self.controller_factory(scene=scene, **extra, **params)
        else:
            self.controller.reset(scene=scene, **params)
        self._state = state

    def _step(self, action: str, **args):
        event = self.controller.step(action=action, **args)
        if not event.metadata.get("lastActionSuccess", True):
            raise RuntimeError(f"AI2-THOR {action} failed in {self._state[0]}: "
                               f"{event.metadata.get('errorMessage', '')}")
        return event

    def close(self) -> None:
        """Stop the Unity process (a later call starts a new one)."""
        if self.controller is not None and hasattr(self.controller, "stop"):
            self.controller.stop()
        self.controller, self._state = None, None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ backend interface
    def cache_fields(self) -> dict:
        try:
            version = metadata.version("ai2thor")
        except metadata.PackageNotFoundError:
            version = "not installed"
        return {"ai2thor_backend": AI2THOR_BACKEND_VERSION, "ai2thor": version, "grid": self.grid_size,
                "semantic": self.semantic,
                "controller": json.dumps(self.controller_kwargs, sort_keys=True, default=str)}

    def check_room_id(self, room_id: str) -> None:
        # any scene name of the build is allowed (RoboTHOR too); AI2-THOR's reset checks it
        if not isinstance(room_id, str) or not room_id:
            raise ValueError(f"an AI2-THOR scene name must be a non-empty string, got {room_id!r}")
        if room_id.startswith(EXTRA_PREFIX):  # otherwise AI2-THOR fails late, with its own message
            raise ValueError(f"{room_id!r} is one of the kit's extra procedural rooms, not an AI2-THOR scene: "
                             "use the procedural backend, or extra_train_per_category=0 with AI2-THOR")

    def load_room(self, room_id: str) -> ThorRoom:
        """The scene as a :class:`ThorRoom` (cached here and, unless ``room_root=False``, on disk)."""
        self.check_room_id(room_id)
        if room_id not in self._rooms:
            path = self._room_path(room_id)
            if path is not None and path.exists():
                info = json.loads(path.read_text())
            else:
                info = self._scene_info(room_id)
                if path is not None:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    tmp = path.with_suffix(".tmp")
                    tmp.write_text(json.dumps(info, default=_builtin))
                    tmp.replace(path)  # atomic: a killed run leaves no half-written file
            self._rooms[room_id] = thor_room(room_id, info, self.position_tolerance)
        return self._rooms[room_id]

    def _room_path(self, room_id: str) -> Path | None:
        if self.room_root is False:
            return None
        root = cache_root() / "ai2thor-rooms" if self.room_root is None else Path(self.room_root)
        return root / f"{room_id}-{key_hash(content_key(room=room_id, **self.cache_fields()))}.json"

    def _scene_info(self, room_id: str) -> dict:
        """What :func:`thor_room` needs, read from the simulator (JSON-serialisable)."""
        self._goto(room_id)
        event = self._step("GetReachablePositions")
        reachable = [{k: float(p[k]) for k in "xyz"} for p in event.metadata["actionReturn"]]
        names = self._colour_names(event) or self._colour_names(self.controller.last_event)
        objects = [{"objectId": o["objectId"], "objectType": o["objectType"],
                    **({"axisAlignedBoundingBox": o["axisAlignedBoundingBox"]}
                       if o.get("axisAlignedBoundingBox") else {})}
                   for o in event.metadata["objects"]]
        return {"reachable": reachable, "objects": objects, "names": names,
                "bounds": event.metadata.get("sceneBounds")}

    @staticmethod
    def _colour_names(event) -> list[str]:
        return sorted({str(n) for n in (getattr(event, "color_to_object_id", None) or {}).values()})

    def render(self, room: ThorRoom, viewpoints, size: int = 64, camera: Camera | None = None) -> dict:
        """Render (V, 3) local viewpoints; the dict of :func:`esd_lib.sim.render` (shapes there)."""
        vp = check_viewpoints(room, viewpoints)
        camera = camera or Camera()
        if size < 1:
            raise ValueError(f"image size must be at least 1 pixel, got {size}")
        self._goto(room.room_id, size, size, camera.fov_deg)
        pos = room.world_positions[room.position_index(vp[:, 0], vp[:, 1])]
        shape = (len(vp), size, size)
        out = {"rgb": np.empty((*shape, 3), np.uint8), "class_ids": np.empty(shape, np.int16),
               "instance_ids": np.empty(shape, np.int16), "depth": np.empty(shape, np.float32)}
        for i, ((x, y, z), heading) in enumerate(zip(pos, vp[:, 2])):
            event = self._step("TeleportFull", x=float(x), y=float(y), z=float(z),
                               rotation=dict(x=0.0, y=float(heading), z=0.0),
                               horizon=float(camera.horizon_deg), standing=True, forceAction=True)
            self._check_frames(event, size)
            inst = self._instance_ids(room, event)
            out["rgb"][i] = event.frame
            out["depth"][i] = event.depth_frame
            out["instance_ids"][i] = inst
            out["class_ids"][i] = self._class_ids(room, event, inst)
        return out

    def _check_frames(self, event, size: int) -> None:
        for name in ("frame", "depth_frame", "instance_segmentation_frame"):
            frame = getattr(event, name, None)
            if frame is None:
                raise RuntimeError(f"AI2-THOR sent no {name}: start it with renderDepthImage and "
                                   "renderInstanceSegmentation (headless=True renders no images)")
            if frame.shape[:2] != (size, size):
                raise RuntimeError(f"AI2-THOR sent a {frame.shape[:2]} {name}, expected ({size}, {size})")

    def _instance_ids(self, room: ThorRoom, event) -> np.ndarray:
        """(S, S) int16 instance index of every pixel; 0 where the colour names no known id."""
        names = self._names_of_colours(event.instance_segmentation_frame, event.color_to_object_id)
        index = room.instance_index
        lut = np.array([index.get(n, 0) for n in names[0]], dtype=np.int16)
        unknown = {n for n in names[0] if n is not None and n not in index} - self._warned
        if unknown:  # e.g. an object that appeared after the room was loaded
            self._warned |= unknown
            warnings.warn(f"{room.room_id}: ids not in the room's instance table, shown as instance 0: "
                          f"{sorted(unknown)[:5]}", stacklevel=3)
        return lut[names[1]]

    def _class_ids(self, room: ThorRoom, event, inst: np.ndarray) -> np.ndarray:
        cls = room.instance_class[inst].astype(np.int16)
        seg = getattr(event, "semantic_segmentation_frame", None)
        if seg is not None and (inst == 0).any():
            names, inverse = self._names_of_colours(seg, event.color_to_object_id)
            lut = np.array([name_class_id(n) if n else 0 for n in names], dtype=np.int16)
            cls = np.where(inst == 0, lut[inverse], cls)
        return cls

    @staticmethod
    def _names_of_colours(frame: np.ndarray, colour_to_name: dict) -> tuple[list, np.ndarray]:
        """(names of the frame's distinct colours (None if unmapped), (S, S) index into them)."""
        f = np.asarray(frame, dtype=np.int32)
        key = (f[..., 0] << 16) | (f[..., 1] << 8) | f[..., 2]
        colours, inverse = np.unique(key, return_inverse=True)
        names = [colour_to_name.get(((int(c) >> 16) & 255, (int(c) >> 8) & 255, int(c) & 255)) for c in colours]
        return names, inverse.reshape(key.shape)
