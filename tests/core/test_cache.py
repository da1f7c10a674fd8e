"""The cache's writes under concurrency, and its folder errors: runs sharing a cache never delete each
other's temporary files, and a bad ESD_CACHE is named in one line."""
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from esd_lib.core import cache
from esd_lib.core.cache import CacheError, atomic_savez, cache_root, load_npz, remove_stale_temporaries


def dead_pid() -> int:
    """The id of a process that has ended (and was not reused yet)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_only_temporaries_of_ended_writers_are_removed(tmp_path):
    host = cache._HOST
    live = tmp_path / f"a.npz.~{host}~{os.getpid()}~q1w2e3.tmp"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    other_live = tmp_path / f"b.npz.~{host}~{sleeper.pid}~abc.tmp"
    dead = tmp_path / f"c.npz.~{host}~{dead_pid()}~xyz.tmp"
    elsewhere = tmp_path / f"d.npz.~some-other-host~{dead_pid()}~xyz.tmp"
    old = tmp_path / "views" / "e.npzq1w2e3.tmp"  # a name without its writer: only its age counts
    old.parent.mkdir()
    try:
        for p in (live, other_live, dead, elsewhere, old):
            p.write_bytes(b"half a file")
        assert remove_stale_temporaries(tmp_path) == 1
        assert not dead.exists() and live.exists() and other_live.exists() and elsewhere.exists() and old.exists()
        week_ago = time.time() - 7 * 24 * 3600
        os.utime(old, (week_ago, week_ago))
        os.utime(elsewhere, (week_ago, week_ago))
        assert remove_stale_temporaries(tmp_path) == 2
        assert not old.exists() and not elsewhere.exists() and live.exists() and other_live.exists()
    finally:
        sleeper.kill()
        sleeper.wait()
    assert remove_stale_temporaries(tmp_path) == 1 and not other_live.exists()  # its writer has ended now


def test_a_second_run_starting_mid_write_leaves_the_write_alone(tmp_path):
    path = tmp_path / "views" / "room.npz"
    seen = []

    def write(f):
        seen.extend(tmp_path.rglob("*.tmp"))
        assert remove_stale_temporaries(tmp_path) == 0  # what another run's start does
        np.savez(f, _key=np.array("k"), x=np.arange(3))

    cache.atomic_write(path, write)
    assert len(seen) == 1 and f"~{os.getpid()}~" in seen[0].name
    np.testing.assert_array_equal(load_npz(path, "k")["x"], np.arange(3))
    assert not list(tmp_path.rglob("*.tmp"))


def test_two_builds_at_once_on_one_cache_both_finish(tmp_path):
    # Each start removes stale temporaries while the other renders and writes into the same folder.
    env = {**os.environ, "ESD_CACHE": str(tmp_path / "cache"), "PYTHONPATH": os.getcwd()}
    command = [sys.executable, "-m", "esd_lib", "build-views", "--preset", "quick", "--set", "render.size=8",
               "--set", "train_per_category=1", "--set", "valtest_per_category=1"]
    first = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((tmp_path / "cache").rglob("*.tmp")):
        time.sleep(0.05)  # start the second while the first writes
    second = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    results = [p.communicate(timeout=240) for p in (first, second)]
    for proc, (out, err) in zip((first, second), results):
        assert proc.returncode == 0, err
        assert "8 rooms cached" in out
    assert not list((tmp_path / "cache").rglob("*.tmp"))


def test_a_cache_folder_that_cannot_be_made_names_esd_cache(tmp_path, monkeypatch):
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("ESD_CACHE", str(tmp_path / "file" / "cache"))  # [Errno 20] Not a directory
    with pytest.raises(CacheError, match=r"^ESD_CACHE='.*file/cache': .* cannot be created \(Not a directory; set "
                                         "ESD_CACHE to a writable folder\\)$"):
        cache_root()
    monkeypatch.setenv("ESD_CACHE", str(tmp_path / "file"))
    with pytest.raises(CacheError, match="^ESD_CACHE=.* is a file, not a folder"):
        cache_root()


def test_a_lazy_array_of_the_wrong_dtype_is_refused(tmp_path):
    atomic_savez(tmp_path / "a.npz", "k", {"x": np.zeros((2, 3), np.float32)})
    lazy = cache.LazyArray(lambda: cache.load_npz_member(tmp_path / "a.npz", "k", "x"), (2, 3), np.uint8)
    with pytest.raises(CacheError, match=r"dtype uint8, read \(2, 3\) float32"):
        lazy.get()
