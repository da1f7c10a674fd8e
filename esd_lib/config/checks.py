"""The checks every settings class runs in ``__post_init__``: each raises :class:`ConfigError`
naming the key and what it allows."""
from __future__ import annotations

import math
import re

MAX_RENDER_SIZE = 512  # render.size: a room of 1,560 viewpoints at 512 px is 3.3 GB of frames
MAX_IMAGE_SIZE = 256  # il/rl.image_size: the paper preset's observation bank at 256 px would be ~50 GB


class ConfigError(ValueError):
    """A setting that does not exist, or a value it does not allow (one line, names the key)."""


def require(ok: bool, message: str) -> None:
    if not ok:
        raise ConfigError(message)


def finite(name: str, value, low=None, high=None, low_open=False) -> None:
    """ConfigError unless ``value`` is a finite number in [low, high] ((low, high] if low_open)."""
    require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
             f"{name} must be a finite number, got {value!r}")
    if low is not None:
        relation = ">" if low_open else ">="
        require(value > low if low_open else value >= low, f"{name} must be {relation} {low}, got {value!r}")
    if high is not None:
        require(value <= high, f"{name} must be <= {high}, got {value!r}")


def integer(name: str, value, low: int = 1) -> None:
    require(isinstance(value, int) and not isinstance(value, bool) and value >= low,
             f"{name} must be an integer >= {low}, got {value!r}")


def choice(name: str, value, allowed) -> None:
    require(value in allowed, f"{name} must be one of {list(allowed)}, got {value!r}")


def bounded(name: str, value, low: int, high: int, why: str) -> None:
    """ConfigError unless ``value`` is an integer in low..high (``why`` says what the bound is for)."""
    require(isinstance(value, int) and not isinstance(value, bool) and low <= value <= high,
             f"{name} must be an integer in {low}..{high} ({why}), got {value!r}")


_DEVICE = re.compile(r"cpu|cuda(:\d+)?")


def device_name(name: str, value) -> None:
    """ConfigError unless ``value`` is None, "cpu", "cuda" or "cuda:N", and CUDA (device N) is there when asked
    for, so a training notebook cannot fail on its device after the earlier notebooks ran."""
    require(value is None or (isinstance(value, str) and _DEVICE.fullmatch(value) is not None),
             f"{name} must be None (CUDA when available, else CPU), 'cpu', 'cuda' or 'cuda:N', got {value!r}")
    if value is not None and value.startswith("cuda"):
        import torch  # only a CUDA device needs torch to check: the configuration loads without it

        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        index = int(value.partition(":")[2] or 0)
        have = f"{count} CUDA devices (cuda:0..cuda:{count - 1})" if count else "no CUDA device; use 'cpu' or None"
        require(index < count, f"{name}={value!r} but this machine has {have}")
