"""The agent's pinhole camera and its rays.

Conventions follow AI2-THOR (a left-handed Unity frame): y is up, heading 0 faces +z and 90
faces +x, and facing +z the agent's right is +x. So for heading h the camera's axes are

    forward = (sin h cos p, -sin p, cos h cos p)    p = horizon (pitch), positive looks down
    right   = (cos h,        0,     -sin h)
    up      = (sin h sin p,  cos p,  cos h sin p)

and the image's right-hand side is the agent's right. Pixel (row 0, col 0) is the top-left.

The rays of each pixel and the ray caster's screen-space culling are in :mod:`esd_lib.sim.rays`;
this module holds only the camera's settings, so the run configuration loads without torch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Camera:
    """Intrinsics and mounting of the agent's camera (square images only)."""

    #: Field of view in degrees, horizontal and vertical alike; AI2-THOR's default is 90.
    fov_deg: float = 90.0
    #: Height of the camera above the floor in metres (AI2-THOR's agent is about 1.5 m).
    eye_height: float = 1.5
    #: Pitch in degrees, positive looks down, as AI2-THOR's ``horizon``.
    horizon_deg: float = 15.0
    #: Near clipping distance in metres along the forward axis; closer surfaces are not drawn.
    near: float = 0.05

    def __post_init__(self):
        checks = (("fov_deg", 0.0, 180.0, "in (0, 180) degrees"), ("eye_height", 0.0, math.inf, "> 0 metres"),
                  ("horizon_deg", -90.0, 90.0, "in (-90, 90) degrees"), ("near", 0.0, math.inf, "> 0 metres"))
        for name, low, high, allowed in checks:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or not low < value < high:
                raise ValueError(f"Camera.{name} must be a finite number {allowed}, got {value!r}")
