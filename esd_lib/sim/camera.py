"""The agent's pinhole camera and its rays.

Conventions follow AI2-THOR (a left-handed Unity frame): y is up, heading 0 faces +z and 90
faces +x, and facing +z the agent's right is +x. So for heading h the camera's axes are

    forward = (sin h cos p, -sin p, cos h cos p)    p = horizon (pitch), positive looks down
    right   = (cos h,        0,     -sin h)
    up      = (sin h sin p,  cos p,  cos h sin p)

and the image's right-hand side is the agent's right. Pixel (row 0, col 0) is the top-left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch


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


def camera_axes(camera: Camera, viewpoints) -> tuple[torch.Tensor, ...]:
    """Eye points and camera axes of each viewpoint.

    Args:
        viewpoints: (V, 3) (x, z, heading in degrees), a tensor (its device is kept) or
            array-like.
    Returns:
        eye, forward, right, up: each (V, 3) float32 on the viewpoints' device; the three axes
        are orthonormal.
    """
    viewpoints = torch.as_tensor(viewpoints, dtype=torch.float32)
    h = torch.deg2rad(viewpoints[:, 2])
    p = torch.full_like(h, math.radians(camera.horizon_deg))
    sin_h, cos_h, sin_p, cos_p = h.sin(), h.cos(), p.sin(), p.cos()
    zero = torch.zeros_like(h)
    height = torch.full_like(h, camera.eye_height)
    eye = torch.stack([viewpoints[:, 0], height, viewpoints[:, 1]], 1)
    forward = torch.stack([sin_h * cos_p, -sin_p, cos_h * cos_p], 1)
    right = torch.stack([cos_h, zero, -sin_h], 1)
    up = torch.stack([sin_h * sin_p, cos_p, cos_h * sin_p], 1)
    return eye, forward, right, up


def pixel_offsets(camera: Camera, size: int, device=None) -> torch.Tensor:
    """Image-plane coordinates of the pixel centres at unit distance in front of the eye.

    Returns (size,) float32: entry i is the offset along ``right`` of column i, and equally the
    offset along ``-up`` of row i (rows run top to bottom, so the sign flips).
    """
    half = math.tan(math.radians(camera.fov_deg) / 2)
    centres = (torch.arange(size, dtype=torch.float32, device=device) + 0.5) / size
    return (2 * centres - 1) * half


def ray_cosines(camera: Camera, size: int, device=None) -> torch.Tensor:
    """(size, size) float32 cosine of the angle between each pixel's ray and the forward axis.

    The same for every viewpoint. A hit at distance t along a pixel's unit ray lies
    ``t * cosine`` metres in front of the camera (its depth).
    """
    s = pixel_offsets(camera, size, device)
    return torch.rsqrt(1 + s[:, None] ** 2 + s[None, :] ** 2)


def camera_rays(camera: Camera, viewpoints, size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """One ray per pixel through the pixel centre.

    Args:
        viewpoints: (V, 3) (x, z, heading) as a tensor (its device is kept) or array-like.
        size: image side in pixels.
    Returns:
        origins (V, size, size, 3) float32, the eye point repeated per pixel, and
        directions (V, size, size, 3) float32 unit vectors; index [v, row, col].
    """
    vp = torch.as_tensor(viewpoints, dtype=torch.float32)
    eye, forward, right, up = camera_axes(camera, vp)
    s = pixel_offsets(camera, size, vp.device)
    d = (
        forward[:, None, None, :]
        + s[None, None, :, None] * right[:, None, None, :]
        - s[None, :, None, None] * up[:, None, None, :]
    )
    # the axes are orthonormal, so |d| = 1 / cosine
    directions = d * ray_cosines(camera, size, vp.device)[None, :, :, None]
    origins = eye[:, None, None, :].expand_as(directions).contiguous()
    return origins, directions
