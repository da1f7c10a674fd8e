"""The camera and the ray caster: conventions, geometry, determinism, and agreement of the
culled fast path with a brute-force caster (every ray against every box)."""
import math

import numpy as np
import pytest
import torch

from esd_lib.sim import CLASS_ID, Camera, Room, camera_rays, load_room, render
from esd_lib.sim.classes import CLASS_COLORS, CLASS_TEXTURES


def make_room(furniture, width=4.0, depth=4.0, height=2.6):
    """A room with the generator's shell and the given (lo, hi, class name) boxes, one
    instance each. Shell instances are 0 floor, 1 ceiling, 2-5 walls; furniture from 6."""
    t = 0.1
    boxes = [([0, -t, 0], [width, 0, depth], "Floor"), ([0, height, 0], [width, height + t, depth], "Ceiling"),
             ([-t, 0, -t], [width + t, height, 0], "Wall"), ([-t, 0, depth], [width + t, height, depth + t], "Wall"),
             ([-t, 0, 0], [0, height, depth], "Wall"), ([width, 0, 0], [width + t, height, depth], "Wall")]
    boxes += [(lo, hi, name) for lo, hi, name in furniture]
    cls = np.array([CLASS_ID[name] for _, _, name in boxes])
    return Room(
        room_id="FloorPlan1", category="kitchen", width=width, depth=depth, height=height,
        boxes=np.array([[lo, hi] for lo, hi, _ in boxes], dtype=np.float32), box_class=cls,
        box_instance=np.arange(len(boxes)), box_color=CLASS_COLORS[cls], box_texture=CLASS_TEXTURES[cls],
        instance_class=cls,
    )


def clutter_room(seed, count=60):
    """A 5 x 4 m room of random boxes, to stress the culling: small ones on the floor, big
    ones hanging above head height (they do not block the agent), flat ones on the walls, all
    free to overlap and touch."""
    rng = np.random.default_rng(seed)
    names = ["Cabinet", "Sofa", "Fridge", "Book", "Painting", "Shelf", "Vase"]
    furniture = []
    for i in range(count):
        kind = i % 3
        size = rng.uniform(0.05, [0.4, 1.5, 0.4] if kind == 0 else 1.5, 3)
        lo = rng.uniform(0, [5 - size[0], 2.6 - size[1], 4 - size[2]])
        if kind == 0:
            lo[1] = 0.0  # standing on the floor
        elif kind == 1:
            lo[1], size[1] = 1.85, min(size[1], 0.75)  # above head height
        elif i % 2:
            lo[0], size[0] = 0.0, 0.02  # flat on the west wall
        else:
            lo[2], size[2] = 4.0 - 0.02, 0.02  # flat on the north wall
        furniture.append((lo, lo + size, names[i % len(names)]))
    return make_room(furniture, width=5.0, depth=4.0)


def brute_force(room, viewpoints, size, camera=Camera()):
    """Reference caster: every ray against every box, nearest entry point at least the near
    plane away; ties go to non-shell boxes, then to the lower index, as in render()."""
    origins, d = camera_rays(camera, viewpoints, size)
    shell = np.isin(room.box_class, [CLASS_ID["Floor"], CLASS_ID["Ceiling"], CLASS_ID["Wall"]])
    order = torch.as_tensor(np.concatenate([np.nonzero(~shell)[0], np.nonzero(shell)[0]]))
    lo, hi = torch.as_tensor(room.boxes[order, 0]), torch.as_tensor(room.boxes[order, 1])
    inv = 1.0 / torch.where(d == 0, 1e-30, d)[..., None, :]  # (V, H, W, 1, 3)
    o = origins[..., None, :]
    ta, tb = (lo - o) * inv, (hi - o) * inv  # (V, H, W, K, 3)
    entry = torch.minimum(ta, tb).amax(-1)
    leave = torch.maximum(ta, tb).amin(-1)
    h = math.radians(camera.horizon_deg)
    heading = torch.deg2rad(torch.as_tensor(viewpoints[:, 2]))
    forward = torch.stack([heading.sin() * math.cos(h), torch.full_like(heading, -math.sin(h)),
                           heading.cos() * math.cos(h)], -1).float()
    cos = (d * forward[:, None, None, :]).sum(-1)
    entry = torch.maximum(entry, (camera.near / cos)[..., None])
    t, j = torch.where(entry <= leave, entry, torch.inf).min(-1)
    k = order[j].numpy()
    return room.box_class[k], room.box_instance[k], (t * cos).numpy()


def test_outputs_have_documented_shapes_and_types():
    room = load_room("FloorPlan401")
    out = render(room, room.all_viewpoints()[:5], size=20)  # 20 is not a multiple of the tile
    assert set(out) == {"rgb", "class_ids", "instance_ids", "depth"}
    assert out["rgb"].shape == (5, 20, 20, 3) and out["rgb"].dtype == np.uint8
    assert out["class_ids"].shape == out["instance_ids"].shape == out["depth"].shape == (5, 20, 20)
    assert out["class_ids"].dtype == out["instance_ids"].dtype == np.int16
    assert out["depth"].dtype == np.float32 and np.all(out["depth"] > 0)
    assert np.all(room.instance_class[out["instance_ids"]] == out["class_ids"])


def test_rendering_is_deterministic_and_independent_of_chunking():
    room = load_room("FloorPlan201")
    views = room.all_viewpoints()[::37]
    a, b = render(room, views, chunk=64), render(room, views, chunk=5)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    one = render(room, views[3:4])
    for key in a:
        np.testing.assert_array_equal(a[key][3:4], one[key])


def test_camera_rays_are_unit_and_start_at_the_eye():
    origins, d = camera_rays(Camera(eye_height=1.4), np.array([[1.0, 2.0, 90.0]]), 8)
    assert origins.shape == d.shape == (1, 8, 8, 3) and d.dtype == torch.float32
    torch.testing.assert_close(torch.linalg.vector_norm(d, dim=-1), torch.ones(1, 8, 8))
    torch.testing.assert_close(origins, torch.tensor([1.0, 1.4, 2.0]).expand(1, 8, 8, 3))
    # facing +x (heading 90) the middle of the image looks along +x, down by the horizon
    mid = d[0, 3:5, 3:5].mean((0, 1))
    assert mid[0] > 0.9 and abs(mid[2]) < 1e-6 and mid[1] < 0


def test_box_straight_ahead_fills_the_centre_at_its_distance():
    box = ([1.6, 0.0, 3.0], [2.4, 2.5, 3.4], "Fridge")
    room = make_room([box])
    out = render(room, [[2.0, 1.0, 0.0]], size=33)  # odd size: the centre ray is the forward axis
    assert out["class_ids"][0, 16, 16] == CLASS_ID["Fridge"]
    assert out["instance_ids"][0, 16, 16] == 6
    # the centre ray travels 2 m in z along a forward axis pitched 15 degrees down
    assert out["depth"][0, 16, 16] == pytest.approx(2.0 / math.cos(math.radians(15)), abs=1e-4)


def test_nearer_box_hides_farther_one():
    far = ([1.0, 0.0, 3.5], [3.0, 2.5, 3.8], "Cabinet")
    near = ([1.8, 0.0, 2.0], [2.2, 2.0, 2.2], "Fridge")
    out = render(make_room([far, near]), [[2.0, 1.0, 0.0]], size=33)
    assert out["instance_ids"][0, 16, 16] == 7
    assert CLASS_ID["Cabinet"] in out["class_ids"][0]  # still visible around the near one
    out = render(make_room([far]), [[2.0, 1.0, 0.0]], size=33)
    assert out["instance_ids"][0, 16, 16] == 6


def test_floor_depth_at_the_centre_follows_eye_height_and_horizon():
    camera = Camera(horizon_deg=30.0, eye_height=1.5)
    out = render(make_room([]), [[2.0, 0.5, 0.0]], size=33, camera=camera)
    assert out["class_ids"][0, 16, 16] == CLASS_ID["Floor"]
    # along the forward axis the floor is eye_height / sin(horizon) away
    assert out["depth"][0, 16, 16] == pytest.approx(1.5 / math.sin(math.radians(30)), abs=1e-4)
    assert np.all(out["class_ids"][0, -3:] == CLASS_ID["Floor"])  # floor at the bottom
    assert np.all(out["class_ids"][0, :2] != CLASS_ID["Floor"])  # not at the top


@pytest.mark.parametrize("heading, lo, hi", [
    (0.0, [3.2, 0.0, 2.5], [3.8, 2.0, 3.0]),   # facing +z, +x is on the right
    (90.0, [2.5, 0.0, 0.2], [3.0, 2.0, 0.8]),  # facing +x, -z is on the right
])
def test_the_agents_right_is_the_images_right(heading, lo, hi):
    out = render(make_room([(lo, hi, "Fridge")]), [[2.0, 2.0, heading]], size=32)
    cols = np.nonzero((out["class_ids"][0] == CLASS_ID["Fridge"]).any(0))[0]
    assert len(cols) and cols.min() >= 16


def test_depth_puts_each_pixel_on_a_box_of_its_instance():
    room = load_room("FloorPlan301")
    views = room.all_viewpoints()[::11]
    camera = Camera()
    out = render(room, views, size=24, camera=camera)
    origins, d = camera_rays(camera, views, 24)
    h = math.radians(camera.horizon_deg)
    heading = np.radians(views[:, 2])
    forward = np.stack([np.sin(heading) * math.cos(h), -np.full_like(heading, math.sin(h)),
                        np.cos(heading) * math.cos(h)], -1)
    d = d.numpy()
    t = out["depth"] / np.einsum("vhwc,vc->vhw", d, forward)
    points = origins.numpy() + t[..., None] * d
    for inst in np.unique(out["instance_ids"]):
        mask = out["instance_ids"] == inst
        boxes = room.boxes[room.box_instance == inst]
        p = points[mask][:, None, :]
        inside = ((p >= boxes[None, :, 0] - 1e-3) & (p <= boxes[None, :, 1] + 1e-3)).all(-1).any(-1)
        assert inside.all(), f"instance {inst}: {np.mean(~inside):.1%} of its pixels are off its boxes"


@pytest.mark.parametrize("room", [load_room("FloorPlan2"), clutter_room(0), clutter_room(1)],
                         ids=["kitchen", "clutter0", "clutter1"])
def test_culled_fast_path_matches_brute_force(room):
    views = room.all_viewpoints()
    views = views[np.random.default_rng(0).choice(len(views), 24, replace=False)]
    out = render(room, views, size=40)
    cls, inst, depth = brute_force(room, views, 40)
    assert np.mean(out["instance_ids"] == inst) > 0.998
    assert np.mean(out["class_ids"] == cls) > 0.998
    same = out["instance_ids"] == inst
    np.testing.assert_allclose(out["depth"][same], depth[same], rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("bad", [[[1.1, 1.0, 0.0]], [[1.0, 1.0, 30.0]], [[-1.0, 1.0, 0.0]], [[1.0, 2.0, 0.0]]],
                         ids=["off-grid", "heading", "outside", "inside-furniture"])
def test_bad_viewpoints_raise(bad):
    room = make_room([([0.7, 0.0, 1.7], [1.3, 0.9, 2.3], "Cabinet")])
    with pytest.raises(ValueError):
        render(room, bad)


def test_camera_must_be_inside_the_room():
    room = make_room([])
    with pytest.raises(ValueError, match="eye height"):
        render(room, [[1.0, 1.0, 0.0]], camera=Camera(eye_height=3.0))


@pytest.mark.parametrize("kwargs", [{"fov_deg": float("nan")}, {"fov_deg": 0}, {"fov_deg": 180}, {"fov_deg": -30},
                                    {"near": -0.1}, {"near": float("inf")}, {"eye_height": 0},
                                    {"horizon_deg": 90}, {"fov_deg": "90"}])
def test_bad_camera_settings_are_named(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=f"Camera.{name} must be a finite number"):
        Camera(**kwargs)


@pytest.mark.parametrize("kwargs, error, message", [
    ({"chunk": -1}, ValueError, "chunk must be None or an integer >= 1"),
    ({"chunk": 0}, ValueError, "chunk must be None or an integer >= 1"),
    ({"chunk": 2.5}, ValueError, "chunk must be None or an integer >= 1"),
    ({"size": 1.5}, TypeError, "size must be an integer number of pixels, got 1.5 of type float"),
    ({"size": "16"}, TypeError, "size must be an integer number of pixels, got '16' of type str"),
    ({"size": True}, TypeError, "size must be an integer number of pixels"),
    ({"size": 0}, ValueError, "size must be in 1..1024 pixels, got 0"),
    ({"size": 100000}, ValueError, "size must be in 1..1024 pixels, got 100000"),
])
def test_bad_size_or_chunk_is_named_before_any_rendering(kwargs, error, message):
    room = load_room("FloorPlan401")
    with pytest.raises(error, match=message):
        render(room, room.all_viewpoints()[:3], **{"size": 8, **kwargs})


def test_a_chunk_of_one_gives_the_same_pixels_as_the_default():
    room = load_room("FloorPlan401")
    vp = room.all_viewpoints()[:5]
    one, default = render(room, vp, size=8, chunk=1), render(room, vp, size=np.int64(8))
    for key in one:
        np.testing.assert_array_equal(one[key], default[key])
