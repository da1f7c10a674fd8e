"""Where torch runs and how it is seeded: device choice, seeding, CPU thread settings, and
handing freed memory back to the operating system."""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import gc

import numpy as np
import torch


def default_device(device=None) -> torch.device:
    """``device`` if given, else CUDA when available, else CPU."""
    if device is not None:
        return torch.device(device)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def seed_everything(seed: int) -> None:
    """The one place that seeds torch and numpy's legacy global generator."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)


@contextlib.contextmanager
def torch_threads(threads: int | None):
    """Run the block with ``threads`` torch CPU threads (None: leave the setting), then restore it."""
    before = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def deterministic_algorithms(enabled: bool = True):
    """Turn on torch's deterministic algorithms for the block, then restore the previous setting."""
    prev = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    if enabled:
        torch.use_deterministic_algorithms(True, warn_only=True)  # warn, not fail, on CUDA-only gaps
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(prev, warn_only=prev_warn)


@functools.lru_cache(maxsize=1)
def _glibc():
    """glibc, or None (macOS, Windows, musl): only glibc keeps freed heap memory resident this way."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        return libc if libc is not None and hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


def release_free_memory(collect: bool = True) -> None:
    """Collect garbage and return the C heap's free pages to the operating system.

    Building an observation bank room by room leaves hundreds of MB of freed, fragmented heap that
    glibc keeps resident (it only trims the top of its heaps); ``malloc_trim(0)`` releases every
    free page. Called after the big builds and between training runs: it changes no result, only
    the resident set size (the paper preset's memory target, docs/benchmarks.md "Memory"). ``collect=False``
    skips the garbage collection (for calls in a loop). A no-op without glibc.
    """
    if collect:
        gc.collect()
    libc = _glibc()
    if libc is not None:
        libc.malloc_trim(0)
