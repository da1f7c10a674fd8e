"""A FAKE ``ai2thor.controller.Controller`` for the AI2-THOR backend tests.

AI2-THOR cannot start on the kit's CI (its Unity build downloads at start-up), so this class
stands in for it. It is a fake, not AI2-THOR: it answers the calls the backend makes with
events shaped like AI2-THOR 5.0's --

* ``event.metadata``: dict with "actionReturn", "lastActionSuccess", "errorMessage",
  "sceneName", "agent" (position, rotation, cameraHorizon), "sceneBounds" (center, size) and
  "objects" (dicts objectId, objectType, visible, position, distance,
  axisAlignedBoundingBox {center, size});
* ``event.frame`` (H, W, 3) uint8 RGB, ``event.depth_frame`` (H, W) float32 metres,
  ``event.instance_segmentation_frame`` and ``event.semantic_segmentation_frame`` (H, W, 3)
  uint8 colours, ``event.color_to_object_id`` {(r, g, b): object id or type name};

-- and makes up the scene "FloorPlanN" from the kit's own procedural room of that id: shifted
by :data:`OFFSET` in world coordinates (AI2-THOR's lattice does not start at 0), instances
renamed to AI2-THOR-style ids ("Sofa|+01.00|+00.45|-02.00", "Wall|+01.38|0|+00.00", door
frames "FP401:StandardDoorFrame1 |..."), walls, ceiling and doors absent from "objects" as in
AI2-THOR, instance colours drawn anew at every reset. A few deliberate oddities exercise the
backend's fallbacks: Towel is reported as AI2-THOR's "HandTowel" (an alias), SoapBottle as
"SprayBottle" (no kit class: Void), and LightSwitch colours are missing from
``color_to_object_id`` (unknown instance; class from the semantic colour). Pixels come from the
procedural ray caster (all viewpoints rendered once per setting, then looked up). Every call is
recorded in ``calls``.
"""
from __future__ import annotations

import numpy as np

from esd_lib.sim import CLASS_NAMES, Camera, load_room, render

OFFSET = np.array([-2.13, 0.62])  # world (x, z) of the procedural room's (0, 0)
AGENT_Y = 0.9009995  # AI2-THOR's standing agent's y on a floor at 0
RENAME = {"Towel": "HandTowel", "SoapBottle": "SprayBottle"}
UNMAPPED = {"LightSwitch"}  # instance colours deliberately missing from color_to_object_id


class FakeEvent:
    def __init__(self, metadata, **frames):
        self.metadata = metadata
        self.frame = frames.get("frame")
        self.depth_frame = frames.get("depth_frame")
        self.instance_segmentation_frame = frames.get("instance_segmentation_frame")
        self.semantic_segmentation_frame = frames.get("semantic_segmentation_frame")
        self.color_to_object_id = frames.get("color_to_object_id", {})


def _fmt(v: float) -> str:
    return f"{v:+06.2f}"


class FakeController:
    """Records calls in ``calls`` as (kind, args dict); ``teleports`` lists TeleportFull args."""

    def __init__(self, scene=None, **params):
        self.calls = [("init", dict(scene=scene, **params))]
        self.teleports = []
        self.params = {}
        self.resets = 0
        self._frames = {}
        self.last_event = None
        self.reset(scene, _record=False, **params)

    # ----------------------------------------------------------------- the scene
    def reset(self, scene=None, _record=True, **params):
        if _record:
            self.calls.append(("reset", dict(scene=scene, **params)))
        self.params.update(params)
        if self.params.get("snapToGrid", True) is not False and self.params.get("rotateStepDegrees", 90) % 90:
            raise ValueError("Invalid values for rotateStepDegrees with snapToGrid=True")  # as AI2-THOR
        try:
            self.room = load_room(scene)
        except ValueError:
            raise ValueError(f"Scene '{scene}' not contained in build") from None
        self.scene, self.resets = scene, self.resets + 1
        self._name_instances()
        self.pose = None
        self.last_event = self._event(None)
        return self.last_event

    def _name_instances(self):
        room = self.room
        self.ids, self.types, self.objects = [], [], {}
        for inst, cls in enumerate(room.instance_class):
            name = CLASS_NAMES[cls]
            lo = room.boxes[room.box_instance == inst][:, 0].min(0)
            hi = room.boxes[room.box_instance == inst][:, 1].max(0)
            c = ((lo + hi) / 2 + [OFFSET[0], 0, OFFSET[1]]).tolist()  # AI2-THOR sends plain floats
            lo, hi = lo.tolist(), hi.tolist()
            pos = f"{_fmt(c[0])}|{_fmt(c[1])}|{_fmt(c[2])}"
            if name == "Wall":
                oid = f"Wall|{c[0]:+.2f}|0|{c[2]:+.2f}|{inst}"
            elif name == "Door":
                oid = f"FP{self.scene[9:]}:StandardDoorFrame1 |{c[0]:+.2f}|0|{c[2]:+.2f}"
            elif name == "Ceiling":
                oid = f"FP{self.scene[9:]}:Ceiling1"
            else:
                oid = f"{RENAME.get(name, name)}|{pos}"
                while oid in self.objects:  # two of a kind at one spot: AI2-THOR ids are unique
                    oid += "0"
                self.objects[oid] = dict(
                    objectId=oid, objectType=RENAME.get(name, name), visible=False,
                    position=dict(x=c[0], y=c[1], z=c[2]),
                    axisAlignedBoundingBox=dict(center=dict(x=c[0], y=c[1], z=c[2]),
                                                size=dict(x=hi[0] - lo[0], y=hi[1] - lo[1], z=hi[2] - lo[2])))
            self.ids.append(oid)
            self.types.append(RENAME.get(name, name))
        # fresh colours at every reset: the backend must map colours through color_to_object_id
        rng = np.random.default_rng(1000 + self.resets)
        codes = rng.choice(1 << 24, size=len(self.ids) + len(CLASS_NAMES), replace=False)
        rgb = np.stack([(codes >> 16) & 255, (codes >> 8) & 255, codes & 255], 1).astype(np.uint8)
        self.instance_colours, self.class_colours = rgb[:len(self.ids)], rgb[len(self.ids):]
        self.colour_map = {tuple(map(int, rgb[i])): oid for i, oid in enumerate(self.ids)
                           if CLASS_NAMES[room.instance_class[i]] not in UNMAPPED}
        for c, name in enumerate(CLASS_NAMES):  # semantic colours carry the type name, as in AI2-THOR
            self.colour_map[tuple(map(int, self.class_colours[c]))] = RENAME.get(name, name)

    def _metadata(self, **extra):
        room = self.room
        centre = dict(x=room.width / 2 + float(OFFSET[0]), y=room.height / 2, z=room.depth / 2 + float(OFFSET[1]))
        meta = dict(sceneName=f"{self.scene}_physics", lastActionSuccess=True, errorMessage="",
                    actionReturn=None, objects=[dict(o) for o in self.objects.values()],
                    sceneBounds=dict(center=centre, size=dict(x=room.width, y=room.height, z=room.depth)))
        meta.update(extra)
        return meta

    def _event(self, view, **extra):
        size = int(self.params.get("width", 300))
        if view is None:  # after a reset: the agent's first view (not used by the tests)
            blank = np.zeros((size, size, 3), np.uint8)
            return FakeEvent(self._metadata(**extra), frame=blank, depth_frame=np.zeros((size, size), np.float32),
                             instance_segmentation_frame=blank, semantic_segmentation_frame=blank,
                             color_to_object_id=dict(self.colour_map))
        frames = self._render_all(size)
        inst = frames["instance_ids"][view].astype(np.int64)
        cls = frames["class_ids"][view].astype(np.int64)
        meta = self._metadata(**extra)
        visible = {self.ids[i] for i in np.unique(inst)}
        for o in meta["objects"]:
            o["visible"] = o["objectId"] in visible
        return FakeEvent(meta, frame=frames["rgb"][view], depth_frame=frames["depth"][view],
                         instance_segmentation_frame=self.instance_colours[inst],
                         semantic_segmentation_frame=self.class_colours[cls],
                         color_to_object_id=dict(self.colour_map))

    def _render_all(self, size):
        camera = Camera(fov_deg=float(self.params.get("fieldOfView", 90)), horizon_deg=self.pose["horizon"])
        key = (self.scene, size, camera)
        if key not in self._frames:  # one batched render per setting instead of one per teleport
            self._frames[key] = render(self.room, self.room.all_viewpoints(), size=size, camera=camera, device="cpu")
        return self._frames[key]

    # ----------------------------------------------------------------- actions
    def step(self, action=None, **args):
        self.calls.append(("step", dict(action=action, **args)))
        if action == "GetReachablePositions":
            pos = self.room.reachable_positions().astype(np.float64) + OFFSET
            order = np.random.default_rng(7).permutation(len(pos))  # AI2-THOR's order is arbitrary
            noise = np.random.default_rng(8).uniform(-1e-6, 1e-6, size=pos.shape)  # float noise
            ret = [dict(x=float(x), y=AGENT_Y, z=float(z)) for x, z in (pos + noise)[order]]
            self.last_event = self._event(None, actionReturn=ret)
        elif action == "TeleportFull":
            self.teleports.append(args)
            x, z = args["x"] - OFFSET[0], args["z"] - OFFSET[1]
            self.pose = dict(x=x, z=z, heading=args["rotation"]["y"] % 360, horizon=args["horizon"])
            p = self.room.position_index(np.array([x]), np.array([z]))[0]
            if p < 0:  # AI2-THOR would put the agent anywhere with forceAction; the fake has no pixels there
                raise AssertionError(f"fake controller: teleport to an unreachable position {args}")
            v = p * 8 + int(round(self.pose["heading"] / 45)) % 8
            self.last_event = self._event(int(v), agent=dict(
                position=dict(x=args["x"], y=args["y"], z=args["z"]), rotation=dict(args["rotation"]),
                cameraHorizon=args["horizon"]))
        else:
            self.last_event = self._event(None, lastActionSuccess=False,
                                          errorMessage=f"fake controller: no action {action}")
        return self.last_event

    def stop(self):
        self.calls.append(("stop", {}))
