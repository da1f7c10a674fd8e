"""A batched torch ray caster for rooms of axis-aligned boxes.

render(room, viewpoints) -> rgb, class ids, instance ids and depth for every viewpoint.

How a frame is made, per chunk of views:

1. :func:`~esd_lib.sim.rays.camera_rays` gives one ray per pixel.
2. The room shell (floor, ceiling, four walls) is one box seen from inside, so each ray's exit
   from it is found in O(1) (:func:`_shell_hits`).
3. The other boxes (furniture, things on walls) are culled per tile of 8x8 pixels by their
   projection (:func:`esd_lib.sim.rays.screen_rects`); each tile's rays are slab-tested against its
   candidates only (:func:`_box_hits`). A box wins over the shell on ties (a painting flush
   with the wall shows), and a lower box index over a higher one.
4. The face hit, the hit point and the box give a Lambert-shaded, procedurally textured colour
   (:func:`_shade`); depth is the hit's distance along the camera's forward axis, as in
   AI2-THOR's depth frames.

Per-pixel tensors are laid out component first, (3, V, P) for V views of P pixels, so that
reductions over x, y, z are elementwise operations on three slices.
A face is numbered ``2 * axis + s``: the ray hits it travelling towards +axis when s = 1 (the
face's normal is -axis) and towards -axis when s = 0.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from esd_lib.sim.camera import Camera
from esd_lib.sim.classes import CLASS_ID, FABRIC, GLASS, METAL, PLASTER, TILES, WOOD
from esd_lib.sim.rays import (
    camera_axes,
    camera_rays,
    group_by_count,
    ray_cosines,
    screen_rects,
    tile_candidates,
)
from esd_lib.sim.room import Room, check_viewpoints

RENDERER_VERSION = 1  # bump whenever the pixels change: the frame cache keys on it

TILE = 8  # pixels per tile side for culling
MAX_SIZE = 1024  # largest image side render() accepts: a 1024 px view is ~0.3 GB of per-pixel tensors
_FAR_BOX = 1.0e6  # corner of a stand-in box far outside any room, used to pad candidate lists
_HUGE = 1e30  # bound on 1 / direction, so that a zero component gives no inf (nor 0 * inf)

# Lighting: a key light from above, a weak fill from below and behind, and ambient.
_KEY = torch.nn.functional.normalize(torch.tensor([0.3, 0.9, 0.5]), dim=0)
_FILL = torch.nn.functional.normalize(torch.tensor([-0.5, -0.3, -0.7]), dim=0)
_AMBIENT, _KEY_GAIN, _FILL_GAIN = 0.42, 0.58, 0.22
_ATTENUATION = 0.03  # per metre: brightness / (1 + a * distance)
_SKY = torch.tensor([0.80, 0.90, 1.00])
# The normal of each face (+axis when s = 0, -axis when s = 1) and its Lambert brightness.
_NORMALS = torch.tensor([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
_FACE_LIGHT = (_AMBIENT + _KEY_GAIN * (_NORMALS @ _KEY).clamp_min(0)
               + _FILL_GAIN * (_NORMALS @ _FILL).clamp_min(0))
# World axes (u, v) spanning each face, as (2, 6) rows u and v; v is y on vertical faces.
_FACE_UV = torch.tensor([[2, 2, 0, 0, 0, 0], [1, 1, 2, 2, 1, 1]])


def render(
    room: Room,
    viewpoints,
    size: int = 64,
    camera: Camera | None = None,
    device=None,
    chunk: int | None = None,
) -> dict:
    """Render views of a room.

    Args:
        room: the room.
        viewpoints: (V, 3) (x, z, heading); validated with :func:`check_viewpoints`.
        size: image side in pixels, an integer in 1..MAX_SIZE.
        camera: defaults to ``Camera()`` (90 degree field of view, 1.5 m, 15 degrees down).
        device: torch device; None picks CUDA when available, else CPU.
        chunk: views rendered together, which bounds memory (about 1 MB per 64x64 view).
            None: 32 on CPU, where small chunks keep the work in cache (fastest on a 2-core
            machine), 512 on CUDA; fewer when views are larger than 64 px, in proportion to
            their pixels. An integer >= 1.
    Returns:
        dict of numpy arrays: ``rgb`` uint8 (V, size, size, 3); ``class_ids`` and
        ``instance_ids`` int16 (V, size, size); ``depth`` float32 (V, size, size), metres
        along the camera's forward axis.
    """
    check_size(size)
    if chunk is not None and (not _is_int(chunk) or chunk < 1):
        raise ValueError(f"chunk must be None or an integer >= 1 (views rendered together), got {chunk!r}")
    vp = check_viewpoints(room, viewpoints)
    camera = camera or Camera()
    if not 0 < camera.eye_height < room.height:
        raise ValueError(f"eye height {camera.eye_height} m is not inside the room (0 to {room.height} m)")
    device = torch.device(device or ("cuda" if torch.cuda.is_available() else "cpu"))
    if chunk is None:  # 32 (CPU) or 512 (CUDA) views of 64 px, fewer of bigger views: the same memory
        chunk = max(1, (512 if device.type == "cuda" else 32) * 64 * 64 // max(size * size, 64 * 64))
    scene = _scene(room, str(device))
    shape = (len(vp), size, size)
    out = {
        "rgb": np.empty((*shape, 3), dtype=np.uint8),
        "class_ids": np.empty(shape, dtype=np.int16),
        "instance_ids": np.empty(shape, dtype=np.int16),
        "depth": np.empty(shape, dtype=np.float32),
    }
    for start in range(0, len(vp), chunk):
        views = torch.from_numpy(vp[start : start + chunk]).to(device)
        for key, value in _render_chunk(scene, views, size, camera).items():
            target = out[key][start : start + chunk]
            torch.from_numpy(target).copy_(value.reshape(target.shape))
    return out


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def check_size(size) -> None:
    """TypeError unless ``size`` is an integer (not a float, string or bool); ValueError unless it is in
    1..MAX_SIZE (a bigger frame, several GB per chunk of views, is a mistake)."""
    if not _is_int(size):
        raise TypeError(f"size must be an integer number of pixels, got {size!r} of type {type(size).__name__}")
    if not 1 <= size <= MAX_SIZE:
        raise ValueError(f"size must be in 1..{MAX_SIZE} pixels, got {size}")


@dataclass(frozen=True)
class _Scene:
    """A room's boxes as tensors on one device, split into the shell and the rest."""

    inner_lo: torch.Tensor  # (3,) min corner of the inside of the shell
    inner_hi: torch.Tensor  # (3,) max corner
    face_box: torch.Tensor  # (6,) int64 box index of each side of the shell, in face order
    lo: torch.Tensor  # (B + 1, 3) min corners of the other boxes, then of a far stand-in box
    hi: torch.Tensor  # (B + 1, 3) max corners
    ids: torch.Tensor  # (B + 1,) int64 their indices among the room's boxes
    lo_all: torch.Tensor  # (3, K) min corners of all the room's boxes, component first
    hi_all: torch.Tensor  # (3, K)
    color: torch.Tensor  # (K, 3) albedo
    texture: torch.Tensor  # (K,) int64 texture id
    cls: torch.Tensor  # (K,) int16 class id
    instance: torch.Tensor  # (K,) int16 instance id


@functools.lru_cache(maxsize=4)  # a render pass is over one room at a time: keep a few, on any device
def _scene(room: Room, device: str) -> _Scene:
    """The room's tensors on ``device`` (cached for the last few rooms).

    The shell is the largest Floor, Ceiling and Wall box on each of the six sides of the room;
    any other box, extra wall pieces included, is tested as an ordinary box.
    """
    return _build_scene(room, device)


def _build_scene(room: Room, device) -> _Scene:
    lo, hi = room.boxes[:, 0], room.boxes[:, 1]
    extent = (room.width, room.height, room.depth)
    face_box = []
    for axis in range(3):
        u, v = _FACE_UV[:, 2 * axis].tolist()
        area = (hi - lo)[:, u] * (hi - lo)[:, v]
        for side in (0, 1):
            if axis == 1:
                on_side = room.box_class == CLASS_ID[("Floor", "Ceiling")[side]]
            else:
                outside = hi[:, axis] <= 1e-3 if side == 0 else lo[:, axis] >= extent[axis] - 1e-3
                on_side = (room.box_class == CLASS_ID["Wall"]) & outside
            if not on_side.any():
                raise ValueError(f"{room.room_id}: the room has no shell box on face {2 * axis + side}")
            face_box.append(int((area * on_side).argmax()))
    others = [k for k in range(len(room.boxes)) if k not in face_box]
    f32 = functools.partial(torch.as_tensor, dtype=torch.float32, device=device)
    i64 = functools.partial(torch.as_tensor, dtype=torch.int64, device=device)
    far = torch.full((1, 3), _FAR_BOX, device=device)
    return _Scene(
        inner_lo=f32([hi[face_box[2 * a], a] for a in range(3)]),
        inner_hi=f32([lo[face_box[2 * a + 1], a] for a in range(3)]),
        face_box=i64(face_box),
        lo=torch.cat([f32(lo[others]).reshape(-1, 3), far]),
        hi=torch.cat([f32(hi[others]).reshape(-1, 3), far + 1]),
        ids=i64(others + face_box[:1]),  # the stand-in never wins, any valid index will do
        lo_all=f32(lo.T),
        hi_all=f32(hi.T),
        color=f32(room.box_color),
        texture=i64(room.box_texture),
        cls=i64(room.box_class).to(torch.int16),
        instance=i64(room.box_instance).to(torch.int16),
    )


def _render_chunk(scene: _Scene, vp: torch.Tensor, size: int, camera: Camera) -> dict:
    """Render (V, 3) viewpoints already on the scene's device; returns flat torch tensors:
    rgb (V * P, 3), class_ids, instance_ids and depth (V * P,)."""
    num, pixels = len(vp), size * size
    origins, directions = camera_rays(camera, vp, size)
    eye = origins[:, 0, 0, :]  # (V, 3): all rays of a view start at its eye
    eye3 = eye.T[:, :, None]  # (3, V, 1)
    d = directions.reshape(num, pixels, 3).permute(2, 0, 1).contiguous()  # (3, V, P)
    inv = torch.reciprocal(d).clamp_(-_HUGE, _HUGE)
    cos = ray_cosines(camera, size, d.device).reshape(pixels)  # (P,) the same in every view
    t_near = camera.near / cos  # nearer hits are in front of the near plane and do not count

    t_shell, face_shell = _shell_hits(scene, eye3, inv)
    _, forward, right, up = camera_axes(camera, vp)
    rects = screen_rects(scene.lo[:-1], scene.hi[:-1], eye, forward, right, up, camera, size)
    candidates = tile_candidates(rects, size, TILE)
    hits = _box_hits(scene, eye, _to_tiles(inv, size), _to_tiles(t_near[None], size), candidates)
    t_box, k_box, face_box = (_from_tiles(x, num, size) for x in hits)

    use_box = t_box <= t_shell  # things flush with a wall win the tie
    t = torch.minimum(t_box, t_shell)
    k = _select(use_box, k_box, _take(scene.face_box, face_shell.long()))
    face = _select(use_box, face_box, face_shell)
    rgb = _shade(scene, k.reshape(-1), face.reshape(-1), t.reshape(-1),
                 torch.addcmul(eye3, t, d).reshape(3, -1), d.reshape(3, -1))
    return {
        "rgb": rgb,
        "class_ids": _take(scene.cls, k),
        "instance_ids": _take(scene.instance, k),
        "depth": t * cos,
    }


def _take(table: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """``table[index]`` for a (K, ...) table and an int64 index of any shape (index_select is
    several times faster than advanced indexing on CPU)."""
    return table.index_select(0, index.reshape(-1)).reshape(*index.shape, *table.shape[1:])


def _select(cond: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``torch.where(cond, a, b)`` for integer tensors, as arithmetic: torch.where is several
    times slower on CPU. Exact for integers (uint8 wraps around, harmlessly)."""
    return b + cond * (a - b)


def _first_min3(t: torch.Tensor, payload: torch.Tensor):
    """The smallest of t[0], t[1], t[2] (the first of ties) and the payload of that one.

    Args:
        t: (3, ...) float; payload: (3, ...) integer.
    Returns:
        (...) the minimum, (...) its payload.
    """
    best, pay = t[0], payload[0]
    for i in (1, 2):
        pay = _select(t[i] < best, payload[i], pay)
        best = torch.minimum(best, t[i])
    return best, pay


def _faces(inv: torch.Tensor) -> torch.Tensor:
    """(3, ...) inverse ray directions -> (3, ...) uint8 index 2 * axis + s of the face that
    the ray would hit across each axis (s = 1 when it travels towards +axis)."""
    base = torch.tensor([0, 2, 4], dtype=torch.uint8, device=inv.device)
    return base.reshape(3, *[1] * (inv.dim() - 1)) + (inv > 0)


def _shell_hits(scene: _Scene, eye3, inv):
    """Where each ray leaves the inside of the shell, a box around the eye.

    Args:
        eye3: (3, V, 1) eye points. inv: (3, V, P) inverse ray directions.
    Returns:
        t (V, P) distance along the ray, face (V, P) uint8 face index of the side hit.
    """
    # the eye is inside, so along each axis the plane ahead is the farther of the two
    lo, hi = scene.inner_lo[:, None, None], scene.inner_hi[:, None, None]
    t_axis = torch.maximum((lo - eye3) * inv, (hi - eye3) * inv)
    return _first_min3(t_axis, _faces(inv))


def _to_tiles(x: torch.Tensor, size: int) -> torch.Tensor:
    """Per-pixel values (..., V, size * size) -> (..., N, TILE * TILE), N = V * tiles.

    Tiles are in row-major order per view. The image is padded by repeating its last row and
    column up to a multiple of TILE; padded pixels are dropped again by :func:`_from_tiles`.
    """
    n, lead = -(-size // TILE), x.shape[:-1]
    x = x.reshape(-1, size, size)
    pad = n * TILE - size
    if pad:
        x = torch.nn.functional.pad(x[:, None], (0, pad, 0, pad), mode="replicate")[:, 0]
    x = x.reshape(-1, n, TILE, n, TILE).transpose(2, 3)
    return x.reshape(*lead[:-1], lead[-1] * n * n, TILE * TILE)


def _from_tiles(x: torch.Tensor, num_views: int, size: int) -> torch.Tensor:
    """Inverse of :func:`_to_tiles` for one value per pixel: (N, TILE * TILE) -> (V, P)."""
    n = -(-size // TILE)
    x = x.reshape(num_views, n, n, TILE, TILE).transpose(2, 3)
    return x.reshape(num_views, n * TILE, n * TILE)[:, :size, :size].reshape(num_views, -1)


def _box_hits(scene: _Scene, eye, inv, t_near, candidates):
    """Nearest non-shell box along each ray, by groups of tiles.

    Args:
        eye: (V, 3). inv: (3, N, Q) inverse ray directions of the Q pixels of each of the
            N = V * T tiles. t_near: (T, Q) smallest distance that counts, the same in every
            view. candidates: (N, B) bool from :func:`~esd_lib.sim.rays.tile_candidates`.
    Returns:
        t (N, Q) entry distance, at least 1e6 where no box is hit; k (N, Q) int64 index among
        the room's boxes of the box hit; face (N, Q) uint8 face index by which the ray enters.
    """
    t_best = torch.full(inv.shape[1:], float("inf"), device=inv.device)
    k_best = torch.zeros(inv.shape[1:], dtype=torch.int64, device=inv.device)
    face_best = torch.zeros(inv.shape[1:], dtype=torch.uint8, device=inv.device)
    tiles_per_view = len(t_near)
    for tiles, boxes in group_by_count(candidates):
        n, q = len(tiles), inv.shape[2]
        e = _take(eye, tiles // tiles_per_view)[:, None, :]  # (n, 1, 3)
        lo = (_take(scene.lo, boxes) - e).permute(2, 0, 1)[..., None]  # (3, n, C, 1) from the eye
        hi = (_take(scene.hi, boxes) - e).permute(2, 0, 1)[..., None]
        ray = inv.index_select(1, tiles)[:, :, None, :]  # (3, n, 1, Q)
        ta, tb = lo * ray, hi * ray  # (3, n, C, Q) distances to the two planes of each slab
        near, far = torch.minimum(ta, tb), torch.maximum(ta, tb)
        entry = torch.maximum(torch.maximum(near[0], near[1]), near[2])
        entry = torch.maximum(entry, t_near.index_select(0, tiles % tiles_per_view)[:, None, :])
        leave = torch.minimum(torch.minimum(far[0], far[1]), far[2])
        # A miss (entry after leave) is pushed 1e30 m per metre of gap, past every wall:
        # arithmetic instead of torch.where, which is slow on CPU.
        t = torch.add(entry, (entry - leave).clamp_min_(0), alpha=1e30)
        t, column = t.min(1)  # the first of ties: the lower box index
        # the slab entered last is the face hit: look it up for the winners only
        near = near.gather(2, column[None, :, None, :].expand(3, n, 1, q))[:, :, 0]  # (3, n, Q)
        _, face = _first_min3(-near, _faces(ray[:, :, 0]))
        t_best.index_copy_(0, tiles, t)
        k_best.index_copy_(0, tiles, _take(scene.ids, boxes.gather(1, column)))
        face_best.index_copy_(0, tiles, face)
    return t_best, k_best, face_best


def _shade(scene: _Scene, k, face, t, p, d) -> torch.Tensor:
    """Colour of each hit: albedo x texture x Lambert light, dimmed a little with distance.

    Args:
        k (M,) int64 box index, face (M,) uint8 face index, t (M,) ray distance in metres,
        p (3, M) hit points and d (3, M) unit ray directions.
    Returns:
        (M, 3) uint8.
    """
    device = t.device
    face = face.long()
    uv_axes = _FACE_UV.to(device).index_select(1, face)  # (2, M) world axes spanning each face
    uv = p.gather(0, uv_axes)  # (2, M) in-face coordinates, metres
    texture = _take(scene.texture, k)

    factor = torch.ones_like(t)  # the texture's brightness
    for texture_id, pattern in ((WOOD, _wood), (TILES, _tiles), (FABRIC, _fabric), (PLASTER, _plaster)):
        sel = torch.nonzero(texture == texture_id).squeeze(1)
        factor.index_copy_(0, sel, pattern(uv.index_select(1, sel)))
    light = _take(_FACE_LIGHT.to(device), face) / (1 + _ATTENUATION * t)
    rgb = _take(scene.color, k) * (factor * light)[:, None]

    for texture_id, paint in ((GLASS, _glass), (METAL, _metal)):
        sel = torch.nonzero(texture == texture_id).squeeze(1)
        if len(sel):
            k_sel, axes = k.index_select(0, sel), uv_axes.index_select(1, sel)
            lo, hi = scene.lo_all[axes, k_sel], scene.hi_all[axes, k_sel]
            rel = (uv.index_select(1, sel) - lo) / (hi - lo).clamp_min(1e-6)  # (2, m) 0..1 across the face
            painted = paint(rgb.index_select(0, sel), _take(scene.color, k_sel), rel,
                            light.index_select(0, sel), d.index_select(1, sel), face.index_select(0, sel))
            rgb.index_copy_(0, sel, painted)
    return rgb.clamp_(0, 1).mul_(255).add_(0.5).to(torch.uint8)  # + 0.5: round, not truncate


def _hash01(cells: torch.Tensor) -> torch.Tensor:
    """A fixed pseudo-random value in [0, 1] per integer cell: (n, m) int64 -> (m,) float32."""
    primes = torch.tensor([73856093, 19349663, 83492791][: len(cells)], device=cells.device)
    h = ((cells * primes[:, None]).sum(0) & 0xFFFFF) * 2654435761  # Knuth's multiplicative hash
    return ((h >> 16) & 1023).float() / 1023


def _wood(uv):
    """Planks 20 cm wide across v, each of its own tone, with a slow grain along u."""
    tone = _hash01((uv[1:] / 0.2).floor().long())
    return (0.88 + 0.12 * tone) * (0.95 + 0.05 * torch.sin(7.0 * uv[0] + 40.0 * tone))


def _tiles(uv):
    """30 cm tiles with dark grout lines, each tile a little lighter or darker."""
    cell = uv / 0.3
    grout = ((cell - cell.floor()) < 0.05).any(0)
    return torch.where(grout, 0.72, 0.96 + 0.08 * _hash01(cell.floor().long()))


def _fabric(uv):
    """A fine weave: a 3 cm checker."""
    return 0.93 + 0.07 * ((uv / 0.03).floor().long().sum(0) % 2)


def _plaster(uv):
    """Very faint, smooth blotches (products of wavy sines, about 0.5 m across)."""
    u, v = uv
    wave_u = torch.sin(9.1 * u + 2.3 * torch.sin(6.7 * v))
    wave_v = torch.sin(7.7 * v + 1.9 * torch.sin(5.3 * u))
    return 0.985 + 0.015 * wave_u * wave_v


def _glass(rgb, albedo, rel, light, d, face):
    """Bright sky through the pane (unlit), with a frame and a mullion cross (lit)."""
    frame = ((rel < 0.05) | (rel > 0.95) | ((rel - 0.5).abs() < 0.025)).any(0)
    sky = 0.5 * (albedo + _SKY.to(rel.device)) * (0.9 + 0.1 * rel[1:2].T)
    return torch.where(frame[:, None], 0.9 * light[:, None], sky)


def _metal(rgb, albedo, rel, light, d, face):
    """Brushed look: brighter towards the top, plus a highlight of the key light."""
    key = _KEY.to(d.device)
    # mirror the ray about the face: flip its component along the face's axis
    axis = face // 2
    reflected_dot_key = (d * key[:, None]).sum(0) - 2 * d.gather(0, axis[None])[0] * key[axis]
    highlight = reflected_dot_key.clamp_min(0) ** 16
    return rgb * (0.85 + 0.2 * rel[1:2].T) + 0.35 * highlight[:, None]
