"""Spoken-style instructions for actions, as the paper's robot receives them.

Rotation ``k`` turns the heading by +45 k degrees. Heading 0 faces +z and 90 faces +x, and in
AI2-THOR's y-up (left-handed) frame +x is on the agent's right when it faces +z, so a growing
heading is a turn to the right (clockwise seen from above): k = 1..3 is "turn right 45 k
degrees", k = 4 is "turn around", k = 5..7 is "turn left 45 (8 - k) degrees".

>>> from esd_lib.agent.actions import action_index
>>> describe_action(action_index(8, 2))
'step forward-left, then turn right 90 degrees'
"""
from __future__ import annotations

from esd_lib.agent.actions import NUM_ROTATIONS, STOP, Move, split_action


def describe_rotation(rotation: int) -> str:
    """Words for rotation 1..7 (k * 45 degrees clockwise seen from above); '' for 0."""
    if rotation == 0:
        return ""
    if rotation == NUM_ROTATIONS // 2:
        return "turn around"
    if rotation < NUM_ROTATIONS // 2:
        return f"turn right {45 * rotation} degrees"
    return f"turn left {45 * (NUM_ROTATIONS - rotation)} degrees"


def describe_move(move: int) -> str:
    """Words for move 1..8 relative to the heading ('step back-left'); '' for no move."""
    return "" if move == Move.NONE else f"step {Move(move).label}"


def describe_action(action: int) -> str:
    """Short instruction for an action index: 'stop here', 'step right', 'turn around', ...

    The move comes first and the rotation second, as the agent executes them.
    """
    if action == STOP:
        return "stop here"
    move, rotation = split_action(action)
    parts = [p for p in (describe_move(move), describe_rotation(rotation)) if p]
    return ", then ".join(parts)
