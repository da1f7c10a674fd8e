"""The embedded simulator: procedural AI2-THOR-style rooms and a batched torch ray caster.

room -> viewpoints -> renders:

>>> room = load_room("FloorPlan201")
>>> views = room.all_viewpoints()          # (P * 8, 3) x, z, heading
>>> frames = render(room, views[:16])      # rgb, class_ids, instance_ids, depth

Other simulators plug in as *backends* (:mod:`esd_lib.sim.backends`): ``get_backend("ai2thor")``
renders the real AI2-THOR scenes (optional extra ``esd-kit[ai2thor]``). ``load_room`` and
``render`` here are the procedural backend's.
"""
from esd_lib.sim.backends import BACKENDS, DEFAULT_BACKEND, Backend, ProceduralBackend, get_backend, register_backend
from esd_lib.sim.camera import Camera, camera_rays
from esd_lib.sim.classes import CLASS_ID, CLASS_NAMES, NUM_CLASSES, STRUCTURAL, segmentation_palette
from esd_lib.sim.generate import GENERATOR_VERSION, load_room
from esd_lib.sim.render import RENDERER_VERSION, render
from esd_lib.sim.room import (
    AGENT_RADIUS,
    CATEGORY_RANGES,
    ROOM_IDS,
    Room,
    check_viewpoints,
    room_category,
    room_split,
    rooms_of,
)

__all__ = [
    "AGENT_RADIUS", "BACKENDS", "CATEGORY_RANGES", "CLASS_ID", "CLASS_NAMES", "DEFAULT_BACKEND", "GENERATOR_VERSION",
    "NUM_CLASSES", "RENDERER_VERSION", "ROOM_IDS", "STRUCTURAL", "Backend", "Camera", "ProceduralBackend", "Room",
    "camera_rays", "check_viewpoints", "get_backend", "load_room", "register_backend", "render", "room_category",
    "room_split", "rooms_of", "segmentation_palette",
]
