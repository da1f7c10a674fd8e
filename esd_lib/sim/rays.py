"""Rays of the agent's camera (:class:`esd_lib.sim.camera.Camera`, its conventions) and the ray
caster's screen-space culling.

**Which boxes can a tile of pixels see?** Conservative screen-space culling for the ray caster
(:func:`screen_rects`, :func:`tile_candidates`, :func:`group_by_count`): testing every ray against
every box costs (pixels x boxes). Instead the image is cut into square tiles; each box is clipped
to the space in front of the camera, projected, and its bounding rectangle on screen marks the
tiles it may cover. A tile's rays are then tested only against its candidates, and tiles are
grouped by candidate count so padding stays small. Everything here is conservative: a box left
out of a tile's list cannot be hit by its rays.
"""
from __future__ import annotations

import math

import torch

from esd_lib.sim.camera import Camera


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


# ----------------------------------------------------------------------------- culling
# The 12 edges of a box as pairs of corner indices; corner i has bit 0 -> x, 1 -> y, 2 -> z
# taken from the max corner when set.
_EDGES = [(a, a | bit) for bit in (1, 2, 4) for a in range(8) if not a & bit]

#: Slack in pixels added around each projected rectangle, for rounding in the ray directions.
_MARGIN_PX = 0.01


def box_corners(lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """(K, 3) min and max corners -> (K, 8, 3) corners, corner i as described at _EDGES."""
    bits = torch.tensor([[(i >> a) & 1 for a in range(3)] for i in range(8)], device=lo.device)
    return torch.where(bits.bool()[None], hi[:, None, :], lo[:, None, :])


def screen_rects(lo, hi, eye, forward, right, up, camera: Camera, size: int) -> torch.Tensor:
    """Bounding rectangle on screen of each box's part at least ``camera.near`` in front.

    Args:
        lo, hi: (K, 3) box corners, metres. eye, forward, right, up: (V, 3) camera frames.
    Returns:
        (V, K, 4) float32 (col_min, col_max, row_min, row_max) in continuous pixel units (pixel
        i spans [i, i + 1)); boxes entirely behind the near plane get an empty rectangle
        (min > max).
    """
    num_views, num_boxes = len(eye), len(lo)
    rel = box_corners(lo, hi).reshape(1, -1, 3) - eye[:, None, :]  # (V, K * 8, 3)
    frame = torch.stack([right, up, forward], 1)  # (V, 3, 3), rows are the camera axes
    cx, cy, cz = torch.bmm(frame, rel.transpose(1, 2)).reshape(num_views, 3, num_boxes, 8).unbind(1)
    # Clip against the near plane: keep corners in front, add points where edges cross it.
    a, b = torch.tensor(_EDGES, device=lo.device).T
    xa, xb, ya, yb, za, zb = (c.index_select(-1, i) for c in (cx, cy, cz) for i in (a, b))
    crosses = (za - camera.near) * (zb - camera.near) < 0
    s = ((camera.near - za) / torch.where(crosses, zb - za, 1.0)).clamp(0, 1)
    ex = xa + s * (xb - xa)
    ey = ya + s * (yb - ya)
    px = torch.cat([cx, ex], -1)  # (V, K, 20) corners then edge crossings
    py = torch.cat([cy, ey], -1)
    pz = torch.cat([cz, torch.full_like(ex, camera.near)], -1)
    keep = torch.cat([cz >= camera.near, crosses], -1)
    # Project to pixels: offset o on the image plane maps to column (o / half + 1) * size / 2.
    scale = size / (2 * math.tan(math.radians(camera.fov_deg) / 2))
    col = px / pz.clamp_min(camera.near) * scale + size / 2
    row = -py / pz.clamp_min(camera.near) * scale + size / 2
    inf = torch.tensor(float("inf"), device=lo.device)
    rect = torch.stack(
        [
            torch.where(keep, col, inf).amin(-1) - _MARGIN_PX,
            torch.where(keep, col, -inf).amax(-1) + _MARGIN_PX,
            torch.where(keep, row, inf).amin(-1) - _MARGIN_PX,
            torch.where(keep, row, -inf).amax(-1) + _MARGIN_PX,
        ],
        -1,
    )
    return rect


def tile_candidates(rects: torch.Tensor, size: int, tile: int) -> torch.Tensor:
    """Which boxes' rectangles touch which tiles.

    Args:
        rects: (V, K, 4) from :func:`screen_rects`.
        tile: tile side in pixels; the image is covered by ceil(size / tile) tiles a side.
    Returns:
        (V * T, K) bool, T = tiles per image in row-major order (tile row, tile column).
    """
    n = -(-size // tile)
    # A tile of pixel centres [j * tile + 0.5, (j + 1) * tile - 0.5] meets [min, max] when
    # min <= its last centre and max >= its first centre.
    first = torch.arange(n, device=rects.device, dtype=torch.float32) * tile + 0.5
    last = first + (tile - 1)
    c0, c1, r0, r1 = rects.unbind(-1)
    in_col = (c0[..., None] <= last) & (c1[..., None] >= first)  # (V, K, n)
    in_row = (r0[..., None] <= last) & (r1[..., None] >= first)
    hits = in_row[:, :, :, None] & in_col[:, :, None, :]  # (V, K, n, n)
    return hits.permute(0, 2, 3, 1).reshape(len(rects) * n * n, rects.shape[1])


def group_by_count(candidates: torch.Tensor, caps=(1, 2, 4, 8, 16, 32, 64)):
    """Tiles grouped by how many candidates they have, with padded candidate lists.

    Args:
        candidates: (N, K) bool from :func:`tile_candidates`.
        caps: upper bounds of the groups' candidate counts; a last group takes the rest.
    Yields:
        (tiles (n,) int64 tile indices, boxes (n, C) int64 box indices in increasing order,
        padded with K, which callers map to a box no ray can hit). Tiles with no candidate
        are left out.
    """
    num_boxes = candidates.shape[1]
    counts = candidates.sum(1)
    bounds = [0, *[c for c in caps if c < num_boxes], num_boxes]
    for low, high in zip(bounds[:-1], bounds[1:]):
        tiles = torch.nonzero((counts > low) & (counts <= high)).squeeze(1)
        if len(tiles) == 0:
            continue
        mask = candidates[tiles]
        width = int(counts[tiles].max())
        # Each candidate's rank among its tile's candidates is its column; the rest go to a
        # spare last column that is cut off.
        column = torch.where(mask, mask.cumsum(1) - 1, width)
        boxes = torch.full((len(tiles), width + 1), num_boxes, device=mask.device)
        boxes.scatter_(1, column, torch.arange(num_boxes, device=mask.device).expand_as(column))
        yield tiles, boxes[:, :width]
