"""Runtime helpers: handing freed heap memory back to the operating system."""
import numpy as np
import pytest

from esd_lib.core.runtime import _glibc, release_free_memory


def rss_mb() -> float:
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    pytest.skip("no /proc/self/status")


@pytest.mark.skipif(_glibc() is None, reason="malloc_trim is glibc's")
def test_fragmented_free_heap_is_returned():
    # 64 KiB blocks come from the heap (below glibc's mmap threshold); keeping every 16th alive
    # pins the heap's top, so plain free() keeps the other 15/16 resident
    blocks = [np.ones(64 * 1024 // 8) for _ in range(3200)]  # 200 MiB
    keep = blocks[::16]
    del blocks
    before = rss_mb()
    release_free_memory()
    after = rss_mb()
    assert before - after > 100, (before, after)
    assert all(float(b[0]) == 1.0 for b in keep)  # live blocks are untouched

