"""The paper's action space A = A_M x A_R: a move, then a rotation.

* move ``m`` (:class:`Move`): ``NONE``, or one step of 0.25 m in a direction relative to the
  agent's heading, numbered clockwise seen from above: forward, forward-right, right,
  back-right, back, back-left, left, forward-left. Headings are multiples of 45 degrees, so
  every move lands on one of the 8 grid neighbours (diagonals are 0.25 m in both x and z).
* rotation ``r`` in 0..7: heading += 45 * r degrees, i.e. turn right by 45 * r (heading grows
  from +z toward +x, which is clockwise seen from above in AI2-THOR's y-up frame).

Action index ``a = m * 8 + r``; ``a = 0`` (no move, no rotation) is :data:`STOP`, always
available. World direction ``d`` points along heading ``45 d``, so move ``m`` at heading index
``h`` goes in world direction ``(h + m - 1) % 8``.
"""
from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

import numpy as np

from esd_lib.paper import NUM_HEADINGS


class Move(IntEnum):
    """The 9 moves of A_M, relative to the agent's heading (0 = no move)."""

    NONE = 0
    FORWARD = 1
    FORWARD_RIGHT = 2
    RIGHT = 3
    BACK_RIGHT = 4
    BACK = 5
    BACK_LEFT = 6
    LEFT = 7
    FORWARD_LEFT = 8

    @property
    def label(self) -> str:
        """Lower-case words: "none", "forward-right", ..."""
        return self.name.lower().replace("_", "-")


NUM_MOVES = len(Move)  # 9
NUM_ROTATIONS = NUM_HEADINGS  # 8 rotations by k * 45 degrees
NUM_ACTIONS = NUM_MOVES * NUM_ROTATIONS  # 72
STOP = 0  # no move and no rotation

#: Grid offset (dix, diz) of world direction d, i.e. (sin, cos) of heading 45 d rounded to the grid.
DIRECTIONS = np.array([(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.int64)


class Action(NamedTuple):
    """An action split into its parts: ``move`` and ``rotation`` in 0..7."""

    move: Move
    rotation: int


def action_index(move: int, rotation: int) -> int:
    """Index ``move * 8 + rotation`` of (move in 0..8, rotation in 0..7)."""
    if not (0 <= move < NUM_MOVES and 0 <= rotation < NUM_ROTATIONS):
        raise ValueError(f"move must be in 0..8 and rotation in 0..7; got ({move}, {rotation})")
    return int(move) * NUM_ROTATIONS + int(rotation)


def split_action(action: int) -> Action:
    """(move, rotation) of an action index in 0..71."""
    if not 0 <= action < NUM_ACTIONS:
        raise ValueError(f"action must be in 0..{NUM_ACTIONS - 1}; got {action}")
    return Action(Move(int(action) // NUM_ROTATIONS), int(action) % NUM_ROTATIONS)


def relative_move(heading_index: int, direction: int) -> Move:
    """Relative move 1..8 that steps in world direction ``direction`` at ``heading_index``."""
    return Move((direction - heading_index) % NUM_HEADINGS + 1)
