"""``ESDEnv``: the embodied scene description task as a gymnasium environment.

Registered as ``"ESD-v0"`` when :mod:`esd_lib` is imported. ``gymnasium.make("ESD-v0", preset="quick",
split="train")`` builds a preset's worlds itself (:func:`esd_lib.pipeline.make_env`);
``gymnasium.make("ESD-v0", worlds=[...])`` takes ready :class:`RoomWorld` s.
"""
from __future__ import annotations

import math
import numbers

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from esd_lib.agent.actions import NUM_ACTIONS, STOP
from esd_lib.agent.navigation import start_viewpoints
from esd_lib.agent.world import MAX_BOW, RoomWorld, default_bow_vocabulary, step_reward
from esd_lib.paper import RHO
from esd_lib.paper import T as MAX_STEPS
from esd_lib.sim import segmentation_palette


class ESDEnv(gym.Env):
    """An agent in one of several rooms looks for the viewpoint with the best description.

    **Action space** ``Discrete(72)``: ``a = move * 8 + rotation`` with 9 moves (no move, then
    forward, forward-right, right, back-right, back, back-left, left, forward-left, 0.25 m,
    relative to the heading) and 8 rotations (turn right by ``45 * rotation`` degrees after the
    move). ``a = 0`` (no move, no turn) is STOP. Only the actions in ``observation["action_mask"]``
    are available (A_t of the paper): a move into furniture, a wall, or across a blocked corner is
    not. An unavailable action is a documented no-op: the agent stays where it is, the step and its
    time penalty count, and ``info["invalid_action"]`` is True (``invalid_action="raise"`` raises
    a ValueError instead). :meth:`action_masks` gives the same mask as a bool array, the method
    sb3-contrib's ``MaskablePPO`` reads. An action is an integer (a Python ``int`` or a numpy
    integer; a float, a bool or a numpy float is a TypeError) in 0..71 (else a ValueError).

    **Observation** ``Dict``: ``rgb`` uint8 (S, S, 3), the render of the current viewpoint;
    ``segmentation`` uint8 (S, S, 3), its class segmentation colourised with the kit's fixed
    palette; ``bow`` int64 (12,), the word ids of the caption's bag of words (0 pads);
    ``action_mask`` int8 (72,), 1 for available actions.

    **Reward** the change of the paper's progress ``p_t = score(I_t) - rho * t``:
    ``r_t = p_t - p_{t-1}``, so an episode's return is ``score(I_T) - score(I_0) - rho * T``.

    **Termination** on STOP; **truncation** after ``max_steps`` (T = 40) steps. ``step`` before the
    first ``reset`` or after the episode ended (terminated or truncated) is a RuntimeError: call
    ``reset``.

    **Info** ``room_id``, ``viewpoint`` (index), ``pose`` (x, z, heading), ``caption``, ``score``,
    ``s_max``, ``steps`` and ``invalid_action``.

    **Rendering** ``render_mode="rgb_array"``: ``render()`` returns the first-person RGB uint8
    (S, S, 3) of the current viewpoint; ``render_mode=None`` (default): ``render()`` returns None.

    **Reset options** ``room``: a room id or an integer index into ``worlds``; ``viewpoint``: an
    integer viewpoint index of that room (else one of its ``starts``, at random). Any other key,
    a value out of range or not an integer, is a ValueError.

    Args:
        worlds: the rooms (:class:`esd_lib.agent.world.RoomWorld`) to draw episodes from.
        starts: which start viewpoints ``reset`` draws from: "any" (every viewpoint), or
            "train" / "select" / "val" / "test" (the split of start points, see ``esd_lib.agent.navigation``).
        max_steps, rho: T (an integer >= 1) and rho (a finite number) of the paper.
        invalid_action: "noop" (default) or "raise".
        render_mode: None or "rgb_array" (``metadata["render_modes"]``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, worlds: list[RoomWorld], starts: str = "any", max_steps: int = MAX_STEPS,
                 rho: float = RHO, invalid_action: str = "noop", render_mode: str | None = None):
        if not worlds:
            raise ValueError("ESDEnv needs at least one RoomWorld")
        check_arguments(starts=starts, max_steps=max_steps, rho=rho, invalid_action=invalid_action,
                        render_mode=render_mode)
        max_steps, rho = int(max_steps), float(rho)
        self.worlds, self.max_steps, self.rho = list(worlds), max_steps, rho
        self.invalid_action, self.render_mode = invalid_action, render_mode
        self.starts = [np.arange(w.num_viewpoints) if starts == "any" else start_viewpoints(w.room, starts)
                       for w in self.worlds]
        size = self.worlds[0].rgb.shape[1]
        self.palette = segmentation_palette()
        self.observation_space = spaces.Dict({
            "rgb": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "segmentation": spaces.Box(0, 255, (size, size, 3), np.uint8),
            "bow": spaces.Box(0, len(default_bow_vocabulary()) - 1, (MAX_BOW,), np.int64),
            "action_mask": spaces.Box(0, 1, (NUM_ACTIONS,), np.int8),
        })
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self.world, self.v, self.t = self.worlds[0], 0, 0
        self.needs_reset = True  # before the first reset and after an episode ended

    # ----------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may fix ``room`` (id or index) and ``viewpoint`` (index);
        ``seed`` is None or an integer >= 0 (else a ValueError, before anything changes)."""
        if seed is not None and not (is_integer(seed) and seed >= 0):
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
        super().reset(seed=seed)
        options = {} if options is None else options
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict with keys {list(RESET_OPTIONS)}, got {options!r}")
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; the options are {list(RESET_OPTIONS)}")
        w = options.get("room")
        if w is None:
            w = int(self.np_random.integers(len(self.worlds)))
        elif isinstance(w, str):
            ids = [x.room_id for x in self.worlds]
            if w not in ids:
                raise ValueError(f"room {w!r} is not one of this environment's rooms {ids}")
            w = ids.index(w)
        elif not is_integer(w) or not 0 <= w < len(self.worlds):
            raise ValueError(f"room must be a room id or an integer index in 0..{len(self.worlds) - 1}, got {w!r}")
        world = self.worlds[int(w)]
        v = options.get("viewpoint")
        if v is None:
            v = int(self.np_random.choice(self.starts[int(w)]))
        elif not is_integer(v):
            raise ValueError(f"viewpoint must be an integer index, got {v!r} of type {type(v).__name__}")
        elif not 0 <= v < world.num_viewpoints:
            raise ValueError(f"viewpoint {v} is outside 0..{world.num_viewpoints - 1} of {world.room_id}")
        self.world, self.v, self.t, self.needs_reset = world, int(v), 0, False
        return self._observation(), self._info(invalid=False)

    def step(self, action):
        if self.needs_reset:
            raise RuntimeError("the episode has ended (terminated or truncated) or not started: call reset() "
                               "before step()")
        if not is_integer(action):
            raise TypeError(f"action must be an integer in 0..71 (int or numpy integer), got {action!r} "
                            f"of type {type(action).__name__}")
        action = int(action)
        if not 0 <= action < NUM_ACTIONS:
            raise ValueError(f"action {action} is outside the 72 actions 0..71")
        before = float(self.world.score[self.v])
        nxt = int(self.world.transitions[self.v, action])
        invalid = nxt < 0
        if invalid and self.invalid_action == "raise":
            raise ValueError(f"action {action} is not available at viewpoint {self.v} of {self.world.room_id} "
                             f"(see observation['action_mask'])")
        self.t += 1
        if not invalid:
            self.v = nxt
        reward = step_reward(before, float(self.world.score[self.v]), self.rho)
        terminated = action == STOP and not invalid
        truncated = not terminated and self.t >= self.max_steps
        self.needs_reset = terminated or truncated
        return self._observation(), float(reward), terminated, truncated, self._info(invalid)

    def render(self) -> np.ndarray | None:
        """The first-person RGB uint8 (S, S, 3) with ``render_mode="rgb_array"``; None without a render mode."""
        if self.render_mode == "rgb_array":
            return self.world.rgb[self.v].copy()
        return None

    def action_masks(self) -> np.ndarray:
        """bool (72,): the actions available at the current viewpoint (A_t; ``observation["action_mask"]``)."""
        return self.world.transitions[self.v] >= 0

    # ----------------------------------------------------------------------------- helpers
    def _observation(self) -> dict:
        w, v = self.world, self.v
        return {  # copies: callers may keep and modify what they get
            "rgb": w.rgb[v].copy(),
            "segmentation": self.palette[w.segmentation[v]],
            "bow": w.bow[v].copy(),
            "action_mask": self.action_masks().astype(np.int8),
        }

    def _info(self, invalid: bool) -> dict:
        w, v = self.world, self.v
        return {"room_id": w.room_id, "viewpoint": v, "pose": tuple(float(x) for x in w.viewpoint(v)),
                "caption": str(w.scores.captions[v]), "score": float(w.score[v]), "s_max": w.s_max,
                "steps": self.t, "invalid_action": invalid}


RESET_OPTIONS = ("room", "viewpoint")
STARTS = ("any", "train", "select", "val", "test")


def check_arguments(starts="any", max_steps=MAX_STEPS, rho=RHO, invalid_action="noop", render_mode=None) -> None:
    """ValueError naming the first bad argument of :class:`ESDEnv` (cheap: no world is needed, so
    :func:`esd_lib.pipeline.make_env` checks them before it builds any)."""
    if starts not in STARTS:
        raise ValueError(f"starts must be one of {list(STARTS)}, got {starts!r}")
    if invalid_action not in ("noop", "raise"):
        raise ValueError(f"invalid_action must be 'noop' or 'raise', got {invalid_action!r}")
    if not is_integer(max_steps) or max_steps <= 0:
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    if not (isinstance(rho, numbers.Real) and not isinstance(rho, (bool, np.bool_)) and math.isfinite(rho)):
        raise ValueError(f"rho must be a finite number, got {rho!r}")
    modes = ESDEnv.metadata["render_modes"]
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be None or one of {modes}, got {render_mode!r}")


def is_integer(x) -> bool:
    """True for a Python int or a numpy integer (0-d integer arrays too); False for bools and floats."""
    if isinstance(x, (bool, np.bool_)):
        return False
    if isinstance(x, np.ndarray):
        return x.ndim == 0 and np.issubdtype(x.dtype, np.integer)
    return isinstance(x, (int, np.integer))
