"""Memory-mapped cache arrays: written once, read by every process, stale or corrupt ones rebuilt."""
import numpy as np
import pytest

from esd_lib.core.cache import CacheError
from esd_lib.core.mapped import get_or_build_mapped, open_mapped, write_mapped


def parts():
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, size=(n, 3, 4, 4), dtype=np.uint8) for n in (5, 2, 7)]


def test_round_trip_is_memory_mapped(tmp_path):
    path = write_mapped(tmp_path / "a.npy", "k1", (14, 3, 4, 4), parts())
    array = open_mapped(path, "k1", (14, 3, 4, 4))
    assert isinstance(array, np.memmap) and np.array_equal(array, np.concatenate(parts()))


def test_stale_and_corrupt_files_are_named(tmp_path):
    path = write_mapped(tmp_path / "a.npy", "k1", (14, 3, 4, 4), parts())
    with pytest.raises(CacheError, match="stale"):
        open_mapped(path, "k2", (14, 3, 4, 4))
    with pytest.raises(CacheError, match="stale"):
        open_mapped(path, "k1", (15, 3, 4, 4))
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF  # one flipped byte in the last image
    path.write_bytes(bytes(data))
    with pytest.raises(CacheError, match="corrupt"):
        open_mapped(path, "k1", (14, 3, 4, 4))
    with pytest.warns(UserWarning, match="rebuilding the array.*corrupt"):
        fixed = get_or_build_mapped(path, "k1", (14, 3, 4, 4), parts)
    assert np.array_equal(fixed, np.concatenate(parts()))
    path.with_suffix(".json").unlink()  # killed between the two writes: rebuilt, not trusted
    with pytest.warns(UserWarning, match="cannot be read"):
        get_or_build_mapped(path, "k1", (14, 3, 4, 4), parts)


def test_parts_that_do_not_fit_are_refused(tmp_path):
    with pytest.raises(ValueError, match="does not fit"):
        write_mapped(tmp_path / "b.npy", "k", (14, 3, 5, 5), parts())
    with pytest.raises(ValueError, match="hold 14 rows"):
        write_mapped(tmp_path / "c.npy", "k", (20, 3, 4, 4), parts())
    assert not (tmp_path / "c.npy").exists()
