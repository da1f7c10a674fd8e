"""The viewpoint cache: round trip, keys, corruption, resume, executors."""
import warnings
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from esd_lib.config import RenderSpec
from esd_lib.core.cache import CacheError
from esd_lib.renders.views import build_views, load_views, views_file
from esd_lib.sim import Camera, load_room, render

ROOM = "FloorPlan401"  # a small bathroom keeps this fast
SPEC = RenderSpec(size=16)


def test_round_trip_matches_direct_render(tmp_path):
    paths = build_views([ROOM], SPEC, root=tmp_path, progress=False)
    views = load_views(ROOM, SPEC, root=tmp_path, build=False)
    room = load_room(ROOM)
    assert paths[ROOM].path.exists() and paths[ROOM].key == views_file(ROOM, SPEC).key
    np.testing.assert_array_equal(views.viewpoints, room.all_viewpoints())
    direct = render(room, views.viewpoints[:40], size=SPEC.size)
    np.testing.assert_array_equal(views.rgb[:40], direct["rgb"])
    np.testing.assert_array_equal(views.class_ids[:40], direct["class_ids"])
    np.testing.assert_array_equal(views.instance_ids[:40], direct["instance_ids"])
    np.testing.assert_allclose(views.depth[:40], direct["depth"], rtol=2e-3, atol=2e-3)  # float16 on disk


def test_key_changes_with_size_and_camera():
    a = views_file(ROOM, SPEC).path
    assert views_file(ROOM, RenderSpec(size=32)).path != a
    assert views_file(ROOM, RenderSpec(size=16, camera=Camera(horizon_deg=0.0))).path != a
    assert views_file("FloorPlan402", SPEC).path != a


def test_missing_cache_raises_without_build(tmp_path):
    with pytest.raises(CacheError, match="does not exist"):
        load_views(ROOM, SPEC, root=tmp_path, build=False)


def test_corrupt_file_is_detected_and_rebuilt(tmp_path):
    path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    good = load_views(ROOM, SPEC, root=tmp_path, build=False).rgb
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # a truncated file
    assert not views_file(ROOM, SPEC, tmp_path).is_cached()
    with pytest.raises(CacheError, match="damaged"):
        load_views(ROOM, SPEC, root=tmp_path, build=False)
    with pytest.warns(UserWarning, match="rebuilding"):
        build_views([ROOM], SPEC, root=tmp_path, progress=False)
    np.testing.assert_array_equal(load_views(ROOM, SPEC, root=tmp_path, build=False).rgb, good)


def test_stale_file_is_detected(tmp_path):
    path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    other = build_views(["FloorPlan402"], SPEC, root=tmp_path, progress=False)["FloorPlan402"].path
    path.write_bytes(other.read_bytes())  # right name, content of another room
    with pytest.raises(CacheError, match="stale"):
        load_views(ROOM, SPEC, root=tmp_path, build=False)


def test_finished_rooms_are_not_rebuilt(tmp_path):
    path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    before = path.stat().st_mtime_ns
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_views([ROOM, "FloorPlan402"], SPEC, root=tmp_path, progress=False)
    assert path.stat().st_mtime_ns == before
    assert views_file("FloorPlan402", SPEC, tmp_path).is_cached()
    assert not list(tmp_path.rglob("*.tmp")), "no temporary files are left behind"


def test_any_executor_can_build(tmp_path):
    with ThreadPoolExecutor(max_workers=2) as pool:
        build_views(["FloorPlan403", "FloorPlan404"], SPEC, executor=pool, root=tmp_path, progress=False)
    assert all(views_file(rid, SPEC, tmp_path).is_cached() for rid in ("FloorPlan403", "FloorPlan404"))


def test_bad_room_id_fails_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="unknown room id"):
        build_views([ROOM, "FloorPlan999"], SPEC, root=tmp_path, progress=False)
    assert not list(tmp_path.rglob("*.npz"))


def _damage_member(path, member: str) -> None:
    """Flip bytes in the middle of one member's compressed data in an .npz (its CRC no longer fits)."""
    import zipfile

    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member + ".npy")
    data = bytearray(path.read_bytes())
    name_len, extra_len = int.from_bytes(data[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(data[info.header_offset + 28:info.header_offset + 30], "little")
    start = info.header_offset + 30 + name_len + extra_len
    middle = start + info.compress_size // 2
    for i in range(middle, middle + min(4, info.compress_size // 2)):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("member", ["rgb", "_key", "class_ids"])
def test_damage_inside_a_member_is_named_and_rebuilt(tmp_path, member):
    path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    good = load_views(ROOM, SPEC, root=tmp_path, build=False).rgb
    _damage_member(path, member)
    assert not views_file(ROOM, SPEC, tmp_path).is_cached()  # the CRC check finds it without a full load
    with pytest.raises(CacheError, match=f"{path.name}.*damaged"):
        load_views(ROOM, SPEC, root=tmp_path, build=False)
    with pytest.warns(UserWarning, match=f"rebuilding {ROOM}.*damaged"):
        build_views([ROOM], SPEC, root=tmp_path, progress=False)
    np.testing.assert_array_equal(load_views(ROOM, SPEC, root=tmp_path, build=False).rgb, good)


def test_cache_files_follow_the_umask(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # group and others may read, as the umask allows


@pytest.mark.parametrize("member, change", [
    ("depth", lambda a: a.astype(np.float32)),  # CRC-valid, right key, wrong dtype
    ("rgb", lambda a: a[:, :8, :8]),  # wrong shape: renders of another size
    ("viewpoints", lambda a: a[:-8]),  # fewer viewpoints than the room has
])
def test_members_of_the_wrong_shape_or_dtype_are_named_and_rebuilt(tmp_path, member, change):
    from esd_lib.core.cache import atomic_savez
    from esd_lib.renders.views import views_key

    path = build_views([ROOM], SPEC, root=tmp_path, progress=False)[ROOM].path
    good = load_views(ROOM, SPEC, root=tmp_path, build=False)
    arrays = {name: getattr(good, name) for name in ("viewpoints", "rgb", "class_ids", "instance_ids", "depth")}
    arrays[member] = change(arrays[member])
    atomic_savez(path, views_key(ROOM, SPEC), arrays)
    assert not views_file(ROOM, SPEC, tmp_path).is_cached()
    with pytest.raises(CacheError, match=f"{path.name} has {member} of shape"):
        load_views(ROOM, SPEC, root=tmp_path, build=False)
    with pytest.warns(UserWarning, match=f"rebuilding the renders of {ROOM}: .*{member}"):
        rebuilt = load_views(ROOM, SPEC, root=tmp_path)
    np.testing.assert_array_equal(rebuilt.rgb, good.rgb)
    assert rebuilt.depth.dtype == np.float16 and views_file(ROOM, SPEC, tmp_path).is_cached()
    atomic_savez(path, views_key(ROOM, SPEC), {**arrays})
    with pytest.warns(UserWarning, match=f"rebuilding {ROOM}: .*{member}"):
        build_views([ROOM], SPEC, root=tmp_path, progress=False)
    assert views_file(ROOM, SPEC, tmp_path).is_cached()


def test_a_read_only_or_file_views_fails_before_rendering(tmp_path, monkeypatch):
    import os

    import esd_lib.renders.views as V

    rendered = []
    monkeypatch.setattr(V, "render_room", lambda *a, **k: rendered.append(a))
    (tmp_path / "file").mkdir()
    (tmp_path / "file" / "views").write_text("not a folder")
    with pytest.raises(CacheError, match="views is a file, not a folder .*ESD_CACHE"):
        build_views([ROOM], SPEC, root=tmp_path / "file", progress=False)
    with pytest.raises(CacheError, match="views is a file"):
        load_views(ROOM, SPEC, root=tmp_path / "file")
    (tmp_path / "views").mkdir()
    (tmp_path / "views").chmod(0o500)
    try:
        if os.access(tmp_path / "views", os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        with pytest.raises(CacheError, match="views is not writable .*ESD_CACHE"):
            build_views([ROOM], SPEC, root=tmp_path, progress=False)
        with pytest.raises(CacheError, match="views is not writable"):
            load_views(ROOM, SPEC, root=tmp_path)
    finally:
        (tmp_path / "views").chmod(0o700)
        assert not rendered


def test_one_room_id_as_a_string_is_named(tmp_path):
    with pytest.raises(TypeError, match=r"room_ids must be a list of room ids, got the string 'FloorPlan401' "
                                        r"\(use \['FloorPlan401'\]\)"):
        build_views(ROOM, SPEC, root=tmp_path, progress=False)
