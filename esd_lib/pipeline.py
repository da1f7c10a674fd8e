"""What the notebook series shares: a run's worlds, its describer, its folders and checkpoints.

Every notebook starts from the same three parameters (``preset``, ``overrides``, ``run_dir``)::

    config = load_config(preset, overrides)          # esd_lib.config
    run_dir = run_folder(run_dir)                    # absolute, against the repository root
    train_worlds = load_worlds(config, "train")      # renders, scores, worlds (cached)

and finds each learned method's checkpoints with :func:`checkpoint_dir` / :func:`best_checkpoint`.
"""
from __future__ import annotations

from pathlib import Path

from esd_lib.agent.world import RoomWorld, load_world
from esd_lib.captions.describers import default_describer
from esd_lib.config import RunConfig
from esd_lib.core.cache import REPO
from esd_lib.renders.views import build_views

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


def run_folder(run_dir: Path | str) -> Path:
    """``run_dir`` as an absolute path (relative ones are taken from the repository root, so
    papermill, JupyterLab and the command line agree), created if missing."""
    path = Path(run_dir).expanduser()
    path = path if path.is_absolute() else REPO / path
    path.mkdir(parents=True, exist_ok=True)
    return path


def make_describer(config: RunConfig):
    """The describer U(I) the configuration names (``config.describer``)."""
    if config.describer == "captioner":
        return default_describer()
    raise ValueError(f"unknown describer {config.describer!r}")  # RunConfig checked the name already


def load_worlds(config: RunConfig, split: str, describer=None) -> list[RoomWorld]:
    """The run's ``split`` rooms ("train" or "valtest") as scored RoomWorlds (caches built as needed)."""
    describer = make_describer(config) if describer is None else describer
    room_ids = config.rooms(split)
    build_views(room_ids, config.render)
    return [load_world(r, describer, config.render, config.detector, config.score) for r in room_ids]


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
