"""The AI2-THOR backend, run against a FAKE controller (AI2-THOR itself cannot start here).

``fake_ai2thor.FakeController`` is not AI2-THOR: it answers the backend's calls with events
shaped like AI2-THOR 5.0's (metadata dict with actionReturn/objects/sceneBounds, frame,
depth_frame, instance/semantic segmentation colour frames, color_to_object_id) whose pixels
come from the kit's procedural renderer, and it records every call. So these tests check the
backend's side of the contract (what it sends, how it maps what comes back), and that the
whole pipeline runs on it; they do not check AI2-THOR's own behaviour.
"""
import sys

import numpy as np
import pytest

from esd_lib.agent.demonstrations import check_demonstrations, make_demonstrations
from esd_lib.agent.episodes import OraclePolicy, RandomPolicy, all_starts, run_episodes
from esd_lib.agent.navigation import transition_table
from esd_lib.agent.world import load_world
from esd_lib.config import DemoConfig, ILConfig, PolicyConfig, RenderSpec
from esd_lib.evaluation.table import Run, evaluate_runs, evaluation_starts
from esd_lib.renders.views import build_views, load_views, views_file
from esd_lib.sim import BACKENDS, CLASS_ID, CLASS_NAMES, Camera, get_backend, load_room, register_backend, render
from esd_lib.sim.ai2thor_backend import AI2ThorBackend
from esd_lib.sim.ai2thor_room import ThorRoom, name_class_id, snap_positions, thor_class_id
from esd_lib.train.il import train_il

from fake_ai2thor import AGENT_Y, OFFSET, UNMAPPED, FakeController
from worlds import MeanColourDescriber

ROOM = "FloorPlan426"  # the smallest procedural bathroom: 27 positions


def make_backend(tmp_path, **kw):
    """A backend on a FakeController; ``backend.fakes`` lists the controllers it created."""
    fakes = []

    def factory(**kwargs):
        fakes.append(FakeController(**kwargs))
        return fakes[-1]

    backend = AI2ThorBackend(controller_factory=factory, room_root=tmp_path / "rooms", **kw)
    backend.fakes = fakes
    return backend


def test_controller_parameters(tmp_path):
    backend = make_backend(tmp_path)
    room = backend.load_room(ROOM)
    (kind, init), = backend.fakes[0].calls[:1]
    assert kind == "init" and init["scene"] == ROOM
    # 45-degree headings need snapToGrid=False (AI2-THOR rejects them on its grid)
    assert init["snapToGrid"] is False and init["rotateStepDegrees"] == 45 and init["gridSize"] == 0.25
    assert init["renderDepthImage"] and init["renderInstanceSegmentation"] and init["fieldOfView"] == 90.0
    backend.render(room, room.all_viewpoints()[:2], size=16, camera=Camera(fov_deg=60.0, horizon_deg=30.0))
    resets = [args for kind, args in backend.fakes[0].calls if kind == "reset"]
    assert len(resets) == 1 and resets[0]["width"] == resets[0]["height"] == 16
    assert resets[0]["fieldOfView"] == 60.0 and resets[0]["snapToGrid"] is False
    backend.render(room, room.all_viewpoints()[2:4], size=16, camera=Camera(fov_deg=60.0, horizon_deg=30.0))
    assert len([c for c in backend.fakes[0].calls if c[0] == "reset"]) == 1, "same setting: no new reset"
    assert len(backend.fakes) == 1


def test_reachable_positions_on_the_kit_grid(tmp_path):
    room = make_backend(tmp_path).load_room(ROOM)
    proc = load_room(ROOM)
    assert isinstance(room, ThorRoom) and room.category == "bathroom"
    pos = room.reachable_positions()
    assert pos.dtype == np.float32 and pos.shape == proc.reachable_positions().shape
    np.testing.assert_allclose(pos / 0.25, np.rint(pos / 0.25), atol=1e-6)  # multiples of 0.25
    assert pos.min() >= 0.25
    shift = pos - proc.reachable_positions()  # the same lattice, moved by whole cells
    np.testing.assert_allclose(shift, np.broadcast_to(shift[0], shift.shape), atol=1e-6)
    np.testing.assert_allclose(shift[0] / 0.25, np.rint(shift[0] / 0.25), atol=1e-6)
    # AI2-THOR's own coordinates are kept for teleporting
    np.testing.assert_allclose(room.world_positions[:, [0, 2]], proc.reachable_positions() + OFFSET, atol=1e-5)
    np.testing.assert_allclose(room.world_positions[:, 1], AGENT_Y)
    np.testing.assert_allclose(np.stack(room.to_world(pos[:, 0], pos[:, 1]), 1), room.world_positions[:, [0, 2]],
                               atol=1e-5)
    # the scene's bounds lie inside the local floor [0, width] x [0, depth]
    assert room.origin[0] <= OFFSET[0] + 1e-6 and room.origin[1] <= OFFSET[1] + 1e-6
    assert room.width >= proc.width + OFFSET[0] - room.origin[0] - 1e-6
    np.testing.assert_array_equal(room.position_index(pos[:, 0], pos[:, 1]), np.arange(len(pos)))
    assert room.all_viewpoints().shape == (len(pos) * 8, 3)
    # same grid, same row-major order: navigation is exactly the procedural room's
    np.testing.assert_array_equal(transition_table(room), transition_table(proc))


def test_snap_positions_drops_off_grid_and_islands():
    pts = [dict(x=1.13 + 0.25 * i, y=0.9, z=-0.4 + 0.25 * j) for i in range(3) for j in range(3)]
    pts += [dict(x=1.13 + 1e-5, y=0.9, z=-0.4)]  # a duplicate with float noise: merged
    pts += [dict(x=1.13 + 0.1, y=0.9, z=-0.4 + 0.25)]  # 0.1 m off the lattice: dropped
    pts += [dict(x=1.13 + 2.0, y=0.9, z=-0.4)]  # an island: dropped
    with pytest.warns(UserWarning) as record:
        world, ij = snap_positions(pts)
    assert len(record) == 2
    assert len(world) == 9 and ij.min() == 0 and ij.max() == 2
    assert list(map(tuple, ij)) == sorted(map(tuple, ij)), "row-major in (x, z)"


def test_class_mapping():
    assert thor_class_id("Sofa") == CLASS_ID["Sofa"] and thor_class_id("FloorLamp") == CLASS_ID["FloorLamp"]
    assert thor_class_id("BathtubBasin") == CLASS_ID["Bathtub"] and thor_class_id("HandTowel") == CLASS_ID["Towel"]
    assert thor_class_id("Mug") == 0 and thor_class_id("RemoteControl") == 0  # no kit class: Void
    assert name_class_id("Wall|-1|0|-1.05") == CLASS_ID["Wall"]
    assert name_class_id("FP212:StandardDoorFrame1|-1.85|0|-1.45") == CLASS_ID["Door"]
    assert name_class_id("Floor|+00.00|+00.00|+00.00") == CLASS_ID["Floor"]
    assert name_class_id("FP401:Ceiling1") == CLASS_ID["Ceiling"]
    assert name_class_id("FP212:StandardKnob1|-4.25|0|-0.75") == 0


def test_instance_table(tmp_path):
    a = make_backend(tmp_path / "a").load_room(ROOM)
    b = make_backend(tmp_path / "b").load_room(ROOM)  # another start: other colours, same table
    assert a.object_ids == b.object_ids and a.object_ids[0] == "" and a.instance_class[0] == 0
    cls = {oid: CLASS_NAMES[c] for oid, c in zip(a.object_ids, a.instance_class)}
    assert all(cls[o] == "Wall" for o in a.object_ids if o.startswith("Wall|"))
    assert all(cls[o] == "Door" for o in a.object_ids if "DoorFrame" in o)
    assert cls["FP426:Ceiling1"] == "Ceiling"
    assert all(cls[o] == "Towel" for o in a.object_ids if o.startswith("HandTowel|"))
    spray = [i for i, t in enumerate(a.object_types) if t == "SprayBottle"]
    assert spray and (a.instance_class[spray] == 0).all(), "no kit class: Void, type kept"
    assert "Toilet" not in a.object_ids, "semantic type names are no instances"
    assert len(a.boxes) and a.boxes.shape[1:] == (2, 3) and (a.boxes[:, 0, [0, 2]] >= -1e-6).all()


def test_render_matches_the_fake(tmp_path):
    backend = make_backend(tmp_path)
    room = backend.load_room(ROOM)
    proc = load_room(ROOM)
    idx = np.arange(0, len(room.all_viewpoints()), 5)
    camera = Camera(horizon_deg=15.0)
    out = backend.render(room, room.all_viewpoints()[idx], size=16, camera=camera)
    ref = render(proc, proc.all_viewpoints()[idx], size=16, camera=camera, device="cpu")
    for k, dtype in (("rgb", np.uint8), ("class_ids", np.int16), ("instance_ids", np.int16), ("depth", np.float32)):
        assert out[k].dtype == dtype and out[k].shape == ref[k].shape, k
    np.testing.assert_array_equal(out["rgb"], ref["rgb"])
    np.testing.assert_array_equal(out["depth"], ref["depth"])
    fake = backend.fakes[0]
    # instance ids name the same AI2-THOR objects as the fake's (unmapped colours: instance 0)
    names = np.array(room.object_ids, dtype=object)[out["instance_ids"]]
    expect = np.array([o if CLASS_NAMES[proc.instance_class[i]] not in UNMAPPED else ""
                       for i, o in enumerate(fake.ids)], dtype=object)[ref["instance_ids"]]
    assert (names == expect).all()
    # classes: the same, but SprayBottle -> Void; LightSwitch (unknown instance) from semantics
    want = ref["class_ids"].copy()
    want[want == CLASS_ID["SoapBottle"]] = 0
    np.testing.assert_array_equal(out["class_ids"], want)
    switch = ref["class_ids"] == CLASS_ID["LightSwitch"]
    assert switch.any() and (out["instance_ids"][switch] == 0).all(), "the sample shows the unmapped colours"
    # what was sent: AI2-THOR's own coordinates, 45-degree rotations about y, standing, forced
    sent = fake.teleports
    assert len(sent) == len(idx)
    for args, v in zip(sent, idx):
        p, h = divmod(int(v), 8)
        assert args["rotation"] == dict(x=0.0, y=45.0 * h, z=0.0)
        assert args["horizon"] == 15.0 and args["standing"] is True and args["forceAction"] is True
        np.testing.assert_allclose([args["x"], args["y"], args["z"]], room.world_positions[p], atol=1e-9)


def test_bad_viewpoints_raise(tmp_path):
    backend = make_backend(tmp_path)
    room = backend.load_room(ROOM)
    x, z = room.reachable_positions()[0]
    for bad in ([x + 0.1, z, 0.0], [x, z, 30.0], [-5.0, -5.0, 0.0], [x, z]):
        with pytest.raises(ValueError):
            backend.render(room, [bad], size=16)
    assert backend.fakes[0].teleports == []
    with pytest.raises(ValueError, match="not contained"):
        backend.load_room("FloorPlan999")
    with pytest.raises(ValueError, match="0.25"):
        AI2ThorBackend(grid_size=0.5)


def test_clear_error_without_ai2thor(monkeypatch, tmp_path):
    """The real import path: no controller factory, ai2thor not importable."""
    monkeypatch.setitem(sys.modules, "ai2thor", None)
    monkeypatch.setitem(sys.modules, "ai2thor.controller", None)
    backend = AI2ThorBackend(room_root=False)  # constructing needs no ai2thor
    with pytest.raises(ImportError, match=r"pip install 'esd-kit\[ai2thor\]'") as info:
        backend.load_room("FloorPlan1")
    assert "CloudRendering" in str(info.value) and "local_executable_path" in str(info.value)
    monkeypatch.delitem(BACKENDS, "ai2thor", raising=False)
    assert isinstance(get_backend("ai2thor"), AI2ThorBackend)  # lazily created, nothing started
    with pytest.raises(ValueError, match="unknown backend"):
        get_backend("no-such-simulator")


def test_rooms_reload_from_disk_without_the_simulator(tmp_path):
    room = make_backend(tmp_path).load_room(ROOM)

    def no_simulator(**kwargs):
        raise AssertionError("the simulator should not start")

    again = AI2ThorBackend(controller_factory=no_simulator, room_root=tmp_path / "rooms").load_room(ROOM)
    np.testing.assert_array_equal(again.reachable_positions(), room.reachable_positions())
    assert again.object_ids == room.object_ids and again.origin == room.origin


def test_extra_procedural_rooms_are_refused_before_the_simulator_starts(tmp_path):
    def no_simulator(**kwargs):
        raise AssertionError("the simulator should not start")

    backend = AI2ThorBackend(controller_factory=no_simulator, room_root=tmp_path / "rooms")
    with pytest.raises(ValueError, match="extra procedural rooms, not an AI2-THOR scene"):
        backend.load_room("Extra-kitchen-1")


def test_room_map_plots(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from esd_lib.app.plots import plot_room_map

    room = make_backend(tmp_path).load_room(ROOM)
    ax = plot_room_map(room, values=np.arange(len(room.reachable_positions())))
    assert ax.get_title().startswith(ROOM)


def test_pipeline_end_to_end_on_the_fake(tmp_path):
    """cache -> scores -> worlds -> demonstrations -> IL -> evaluation, on fake AI2-THOR rooms."""
    backend = register_backend("ai2thor-fake", make_backend(tmp_path))
    try:
        spec = RenderSpec(size=16, backend="ai2thor-fake")
        rooms = ["FloorPlan401", ROOM]  # a training room and a val/test room
        paths = build_views(rooms, spec, root=tmp_path, progress=False)
        assert all("ai2thor-fake" in views.path.name for views in paths.values())
        assert views_file(ROOM, spec).path != views_file(ROOM, RenderSpec(size=16)).path, "caches never mix backends"
        assert load_views(ROOM, spec, root=tmp_path, build=False).backend == "ai2thor-fake"
        describer = MeanColourDescriber()
        train, valtest = (load_world(r, describer, spec, segmentation="oracle", root=tmp_path) for r in rooms)
        assert isinstance(train.room, ThorRoom) and train.room is backend.load_room(rooms[0])
        assert train.rgb.shape == (len(train.room.all_viewpoints()), 16, 16, 3)
        assert train.score.max() > train.score.min()

        demos = make_demonstrations([train], DemoConfig(per_room=24, seed=0))
        check_demonstrations(demos, [train])
        val_starts = evaluation_starts([valtest], "val")
        config = ILConfig(epochs=2, batch_trajectories=8, progress=False, device="cpu")
        net, history = train_il([train], demos, [valtest], val_starts, config, run_dir=tmp_path / "il",
                                policy=PolicyConfig(image_size=16, hidden=32))
        assert len(history["train_loss"]) == 2 and np.isfinite(history["train_loss"]).all()

        summary = run_episodes(net, [train], all_starts([train], "train")[::16], T=10).summary()
        assert 0 <= summary["NoS"] <= 10 and np.isfinite(summary["SoL"])
        runs = [Run(name, policy, [valtest], greedy=name != "Random")
                for name, policy in (("Random", RandomPolicy()), ("Oracle", OraclePolicy()), ("IL", net))]
        rows = evaluate_runs(runs, T=20, metrics=("BLEU-1",))
        for row in rows.values():
            assert {"NoS", "SoL", "SoL*", "BLEU-1"} <= set(row) and np.isfinite(row["SoL"])
        assert rows["Oracle"]["SoL/s_max"] == pytest.approx(1.0)
    finally:
        BACKENDS.pop("ai2thor-fake", None)


def test_procedural_cache_keys_unchanged():
    """Adding backends left the procedural views key as it was, so existing caches stay valid."""
    import dataclasses

    from esd_lib.core.cache import content_key
    from esd_lib.renders.views import views_key
    from esd_lib.sim import GENERATOR_VERSION, RENDERER_VERSION

    old = content_key(kind="views", format=1, room_id=ROOM, generator=GENERATOR_VERSION,
                      renderer=RENDERER_VERSION, size=16, camera=dataclasses.asdict(Camera()))
    assert views_key(ROOM, RenderSpec(size=16)) == old
    assert RenderSpec().backend == "procedural" and get_backend().parallel


def test_simulator_backends_ignore_executors(tmp_path):
    from concurrent.futures import ThreadPoolExecutor

    register_backend("ai2thor-fake-exec", make_backend(tmp_path))
    try:
        spec = RenderSpec(size=8, backend="ai2thor-fake-exec")
        with ThreadPoolExecutor(2) as pool, pytest.warns(UserWarning, match="executor is not used"):
            paths = build_views([ROOM], spec, executor=pool, root=tmp_path, progress=False)
        assert paths[ROOM].path.exists()
    finally:
        BACKENDS.pop("ai2thor-fake-exec", None)
