"""Glue shared by the notebook series: a preset's worlds and where each method's checkpoints live.

Notebooks 03-07 all need "the train (or val/test) rooms of this preset, described and scored"
and "the checkpoint of method M, seed k"; these two functions keep them in one place.
"""
from __future__ import annotations

from pathlib import Path

from .dataset import RenderSpec, build_views
from .presets import Preset, get_preset
from .world import RoomWorld, load_world

#: checkpoint folder of each learned method under ``run_dir/checkpoints/``
METHOD_DIRS = {
    "IL (RGB)": "il_rgb",
    "IL (Segm.)": "il_segm",
    "IL (RGB+Segm.)": "il_rgb+segm",
    "RL (RGB+Segm.)": "rl_rgb+segm",
    "IL+RL (RGB+Segm.)": "il+rl_rgb+segm",
    "IL+RL (RGB+Segm.), entropy + Adam": "il+rl_rgb+segm_tuned",
}
IL_VARIANTS = {"IL (RGB)": "rgb", "IL (Segm.)": "segm", "IL (RGB+Segm.)": "rgb+segm"}


def render_spec(preset: Preset | str) -> RenderSpec:
    return RenderSpec(size=get_preset(preset).render_size)


def preset_worlds(preset: Preset | str, split: str, describer=None) -> list[RoomWorld]:
    """The preset's ``split`` rooms ("train" or "valtest") as scored RoomWorlds (caches built as needed)."""
    from .caption_corpus import default_describer

    preset = get_preset(preset)
    describer = default_describer() if describer is None else describer
    spec = render_spec(preset)
    room_ids = preset.rooms(split)
    build_views(room_ids, spec)
    return [load_world(r, describer, spec) for r in room_ids]


def checkpoint_dir(run_dir: Path | str, method: str, seed: int) -> Path:
    """``run_dir/checkpoints/<method folder>/seed<k>``; ValueError for an unknown method."""
    if method not in METHOD_DIRS:
        raise ValueError(f"unknown method {method!r}; expected one of {list(METHOD_DIRS)}")
    return Path(run_dir) / "checkpoints" / METHOD_DIRS[method] / f"seed{seed}"


def best_checkpoint(run_dir: Path | str, method: str, seed: int) -> Path:
    """The best.pt of a trained method (last.pt when no validation ran); FileNotFoundError otherwise."""
    folder = checkpoint_dir(run_dir, method, seed)
    for name in ("best.pt", "last.pt"):
        if (folder / name).exists():
            return folder / name
    raise FileNotFoundError(f"no checkpoint of {method!r} seed {seed} in {folder}: run the notebook that trains it "
                            "(04 for IL, 05 for RL) with the same run_dir")
