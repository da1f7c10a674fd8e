"""The embedded simulator: procedural AI2-THOR-style rooms and a batched torch ray caster.

room -> viewpoints -> renders:

>>> room = load_room("FloorPlan201")
>>> views = room.all_viewpoints()          # (P * 8, 3) x, z, heading
>>> frames = render(room, views[:16])      # rgb, class_ids, instance_ids, depth

Other simulators plug in as *backends* (:mod:`esd_lib.sim.backends`): ``get_backend("ai2thor")``
renders the real AI2-THOR scenes (optional extra ``esd-kit[ai2thor]``). ``load_room`` and
``render`` here are the procedural backend's.
"""
from .classes import CLASS_ID, CLASS_NAMES, NUM_CLASSES, STRUCTURAL, segmentation_palette
from .room import (
    AGENT_RADIUS,
    CATEGORY_RANGES,
    GRID_STEP,
    HEADING_STEP,
    NUM_HEADINGS,
    ROOM_IDS,
    Room,
    check_viewpoints,
    room_category,
)

from .camera import Camera, camera_rays
from .generate import GENERATOR_VERSION, load_room
from .render import RENDERER_VERSION, render
from .backends import BACKENDS, DEFAULT_BACKEND, Backend, ProceduralBackend, get_backend, register_backend
