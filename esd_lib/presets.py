"""Presets: which rooms a run uses and how big its work is.

``quick`` is for CI and a first look (a few rooms per category, minutes on a laptop);
``paper`` is the paper's dataset (all 120 rooms: per category 25 train and 5 val/test rooms).
Notebooks take a ``preset`` parameter and read everything else from here, so one switch scales
the whole series.
"""
from __future__ import annotations

from dataclasses import dataclass

from .splits import rooms_of


@dataclass(frozen=True)
class Preset:
    """Size of a run.

    Attributes:
        name: ``"quick"`` or ``"paper"``.
        train_per_category: train rooms per category (None = all 25).
        valtest_per_category: val/test rooms per category (None = all 5).
        render_size: side of the square renders in pixels (the cache and the captioner use it).
        demos_per_room: demonstration trajectories per train room (notebook 03).
        il_epochs: imitation-learning epochs per variant (notebook 04).
        rl_updates: REINFORCE updates (notebook 05).
        rl_episodes: episodes per REINFORCE update.
        seeds: training seeds of the learned rows (the table reports mean and std over them).
    """

    name: str
    train_per_category: int | None
    valtest_per_category: int | None
    render_size: int = 64
    demos_per_room: int = 100
    il_epochs: int = 12
    rl_updates: int = 100
    rl_episodes: int = 64
    seeds: tuple[int, ...] = (0, 1, 2)

    def rooms(self, split: str) -> tuple[str, ...]:
        """Room ids of ``split`` ("train" or "valtest"), category by category."""
        per = self.train_per_category if split == "train" else self.valtest_per_category
        return rooms_of(split, per_category=per)

    def all_rooms(self) -> tuple[str, ...]:
        return self.rooms("train") + self.rooms("valtest")


PRESETS = {
    "quick": Preset("quick", train_per_category=2, valtest_per_category=1, demos_per_room=60, il_epochs=8,
                    rl_updates=12, rl_episodes=32, seeds=(0,)),
    # IL: 10 epochs x ~80k images ~ 10 min per variant here (benchmarks/bench_il.py)
    "paper": Preset("paper", train_per_category=None, valtest_per_category=None, il_epochs=10, rl_updates=60),
}


def get_preset(name: str | Preset) -> Preset:
    """The preset called ``name``; ValueError listing the known ones otherwise."""
    if isinstance(name, Preset):
        return name
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(PRESETS)}")
    return PRESETS[name]
