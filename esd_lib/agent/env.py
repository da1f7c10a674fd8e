"""``ESDEnv``: the embodied scene description task as a gymnasium environment.

Registered as ``"ESD-v0"`` when :mod:`esd_lib` is imported: ``gymnasium.make("ESD-v0", worlds=[...])``.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from esd_lib.agent.actions import NUM_ACTIONS, STOP
from esd_lib.agent.splits import start_viewpoints
from esd_lib.agent.world import MAX_BOW, RoomWorld, default_bow_vocabulary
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
    a ValueError instead).

    **Observation** ``Dict``: ``rgb`` uint8 (S, S, 3), the render of the current viewpoint;
    ``segmentation`` uint8 (S, S, 3), its class segmentation colourised with the kit's fixed
    palette; ``bow`` int64 (12,), the word ids of the caption's bag of words (0 pads);
    ``action_mask`` int8 (72,), 1 for available actions.

    **Reward** the change of the paper's progress ``p_t = score(I_t) - rho * t``:
    ``r_t = p_t - p_{t-1}``, so an episode's return is ``score(I_T) - score(I_0) - rho * T``.

    **Termination** on STOP; **truncation** after ``max_steps`` (T = 40) steps.

    **Info** ``room_id``, ``viewpoint`` (index), ``pose`` (x, z, heading), ``caption``, ``score``,
    ``s_max`` and ``steps``.

    Args:
        worlds: the rooms (:class:`esd_lib.world.RoomWorld`) to draw episodes from.
        starts: which start viewpoints ``reset`` draws from: "any" (every viewpoint), or
            "train" / "val" / "test" (the paper's split of start points, see ``esd_lib.splits``).
        max_steps, rho: T and rho of the paper.
        invalid_action: "noop" (default) or "raise".
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, worlds: list[RoomWorld], starts: str = "any", max_steps: int = MAX_STEPS,
                 rho: float = RHO, invalid_action: str = "noop", render_mode: str | None = None):
        if not worlds:
            raise ValueError("ESDEnv needs at least one RoomWorld")
        if invalid_action not in ("noop", "raise"):
            raise ValueError(f"invalid_action must be 'noop' or 'raise', got {invalid_action!r}")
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

    # ----------------------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may fix ``room`` (id or index) and ``viewpoint`` (index)."""
        super().reset(seed=seed)
        options = options or {}
        w = options.get("room")
        if w is None:
            w = int(self.np_random.integers(len(self.worlds)))
        elif isinstance(w, str):
            ids = [x.room_id for x in self.worlds]
            if w not in ids:
                raise ValueError(f"room {w!r} is not one of this environment's rooms {ids}")
            w = ids.index(w)
        self.world = self.worlds[w]
        v = options.get("viewpoint")
        if v is None:
            v = int(self.np_random.choice(self.starts[w]))
        elif not 0 <= int(v) < self.world.num_viewpoints:
            raise ValueError(f"viewpoint {v} is outside 0..{self.world.num_viewpoints - 1} of {self.world.room_id}")
        self.v, self.t = int(v), 0
        return self._observation(), self._info(invalid=False)

    def step(self, action):
        action = int(action)
        if not 0 <= action < NUM_ACTIONS:
            raise ValueError(f"action {action} is outside the 72 actions 0..71")
        before = self._progress()
        nxt = int(self.world.transitions[self.v, action])
        invalid = nxt < 0
        if invalid and self.invalid_action == "raise":
            raise ValueError(f"action {action} is not available at viewpoint {self.v} of {self.world.room_id} "
                             f"(see observation['action_mask'])")
        self.t += 1
        if not invalid:
            self.v = nxt
        reward = self._progress() - before
        terminated = action == STOP and not invalid
        truncated = not terminated and self.t >= self.max_steps
        return self._observation(), float(reward), terminated, truncated, self._info(invalid)

    def render(self):
        return self.world.rgb[self.v]

    # ----------------------------------------------------------------------------- helpers
    def _progress(self) -> float:
        return float(self.world.score[self.v]) - self.rho * self.t

    def _observation(self) -> dict:
        w, v = self.world, self.v
        return {  # copies: callers may keep and modify what they get
            "rgb": w.rgb[v].copy(),
            "segmentation": self.palette[w.class_ids[v]],
            "bow": w.bow[v].copy(),
            "action_mask": (w.transitions[v] >= 0).astype(np.int8),
        }

    def _info(self, invalid: bool) -> dict:
        w, v = self.world, self.v
        return {"room_id": w.room_id, "viewpoint": v, "pose": tuple(float(x) for x in w.viewpoint(v)),
                "caption": str(w.scores.captions[v]), "score": float(w.score[v]), "s_max": w.s_max,
                "steps": self.t, "invalid_action": invalid}

