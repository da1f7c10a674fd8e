"""The manual stepper's logic, without widgets: :class:`StepperModel` and :func:`as_worlds`.

:class:`StepperModel` holds the episode (an :class:`esd_lib.agent.env.ESDEnv`), the trajectory, the
step count, the last policy instruction and, when a :class:`NavPolicy` is given, its LSTM state.
Its methods (:meth:`~StepperModel.move`, :meth:`~StepperModel.rotate`, :meth:`~StepperModel.stop`,
:meth:`~StepperModel.reset`, :meth:`~StepperModel.policy_step`, :meth:`~StepperModel.policy_episode`,
:meth:`~StepperModel.pick_room`) change the state and then tell their listeners. It needs no
ipywidgets, so it is testable (and scriptable) without a browser; :class:`esd_lib.app.widgets.AgentStepper`
is the app on top::

    model = StepperModel(worlds, policy=net, starts="test")
    model.move(1)                      # forward
    model.policy_episode()             # let the policy finish the episode (delay=0.4: one step at a time)
    model.summary()                    # your score as % of s_max, and what the policy reaches from your start

Besides the renders the policy reads (resized to its ``image_size``), :meth:`StepperModel.human_view`
renders the current viewpoint larger with the same renderer and camera (on demand, 0.01-0.05 s at
256 px on a CPU, cached).
"""
from __future__ import annotations

import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.actions import NUM_MOVES, NUM_ROTATIONS, STOP, Move, action_index
from esd_lib.agent.env import MAX_STEPS, ESDEnv
from esd_lib.agent.policy import START_ACTION, NavPolicy, load_policy, observation
from esd_lib.agent.world import RoomWorld, load_world
from esd_lib.agent.yardsticks import look_around
from esd_lib.app.instructions import describe_action
from esd_lib.app.plots import colorize_segmentation
from esd_lib.config import RenderSpec
from esd_lib.describers.registry import default_describer
from esd_lib.sim import CLASS_NAMES, get_backend, segmentation_palette

HUMAN_VIEWS_KEPT = 128  # larger renders kept in memory (256 px: 0.2 MB each)


def as_worlds(source, describer=None, spec=None, root=None) -> list[RoomWorld]:
    """RoomWorlds from a list of RoomWorlds or room ids (ids load with the shipped captioner)."""
    items = [source] if isinstance(source, (str, RoomWorld)) else list(source)
    if all(isinstance(x, RoomWorld) for x in items):
        return items
    describer = default_describer() if describer is None else describer
    spec = RenderSpec() if spec is None else spec
    return [x if isinstance(x, RoomWorld) else load_world(str(x), describer, spec, root=root) for x in items]


def parse_start(text: str, num_viewpoints: int) -> int | None:
    """The start viewpoint typed into the app's start box: None when empty (a random start).

    Anything else than an integer in 0..num_viewpoints-1 is a ValueError whose message says what
    to type, so the app can show it as it is.
    """
    text = str(text).strip()
    if not text:
        return None
    hint = f"enter a viewpoint 0..{num_viewpoints - 1}, or leave it empty for a random start"
    try:
        v = int(text)
    except ValueError:
        raise ValueError(hint) from None
    if not 0 <= v < num_viewpoints:
        raise ValueError(hint)
    return v


def room_label(world: RoomWorld) -> str:
    """'FloorPlan201 · living room': the room id and its category, for the room picker."""
    return f"{world.room_id} · {str(world.room.category).replace('_', ' ')}"


class StepperModel:
    """One interactive episode in an :class:`ESDEnv`, driven step by step.

    Args:
        source: an ESDEnv, or RoomWorlds / room ids to build one from (``starts``,
            ``max_steps``, ``describer``, ``spec`` and ``root`` apply then).
        policy: optional :class:`NavPolicy` (or a checkpoint path) for the policy steps.
        seed: seeds the random starts of :meth:`reset`.
        spec: how the worlds were rendered (size, camera, backend); :meth:`human_view` renders
            with its camera and backend, so the larger view shows what the agent's view shows.

    Every step, manual or not, also advances the policy's LSTM state (when there is a policy),
    so a policy step after a few manual ones conditions on the true history s_0, a_0, ..., s_t.
    Unavailable moves and steps after the episode ended raise instead of being silent no-ops.
    """

    def __init__(self, source, policy=None, starts: str = "any", max_steps: int = MAX_STEPS, seed: int | None = 0,
                 describer=None, spec=None, root=None):
        if isinstance(source, ESDEnv):
            self.env = source
        else:
            self.env = ESDEnv(as_worlds(source, describer, spec, root), starts=starts, max_steps=max_steps)
        if isinstance(policy, (str, Path)):
            policy = load_policy(Path(policy), device="cpu")
        self.policy: NavPolicy | None = policy.eval() if policy is not None else None
        self.spec = RenderSpec() if spec is None else spec
        self._listeners = []
        self._quiet = False  # set while policy_episode runs without delay, so listeners hear once at the end
        self._human_views: OrderedDict = OrderedDict()  # (room, viewpoint, size) -> rgb, least recent first
        self._policy_runs: dict = {}  # (room, start) -> outcome of the policy's own episode
        self._reset(seed=seed)

    # ----------------------------------------------------------------------------- state
    @property
    def worlds(self) -> list[RoomWorld]:
        return self.env.worlds

    @property
    def room_ids(self) -> list[str]:
        return [w.room_id for w in self.worlds]

    @property
    def world(self) -> RoomWorld:
        return self.env.world

    @property
    def room_id(self) -> str:
        return self.world.room_id

    @property
    def viewpoint(self) -> int:
        return int(self.env.v)

    @property
    def steps(self) -> int:
        return int(self.env.t)

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated

    @property
    def pose(self) -> tuple[float, float, float]:
        """(x, z, heading) of the current viewpoint."""
        return tuple(float(x) for x in self.world.viewpoint(self.viewpoint))

    def available_moves(self) -> np.ndarray:
        """bool (9,): which moves (0 = no move) are available here; the rotation does not matter."""
        return self.world.transitions[self.viewpoint, ::NUM_ROTATIONS] >= 0

    def rgb(self) -> np.ndarray:
        return self.world.rgb[self.viewpoint]

    def segmentation(self) -> np.ndarray:
        return colorize_segmentation(self.world.segmentation[self.viewpoint])

    def human_view(self, size: int = 256) -> np.ndarray:
        """uint8 (size, size, 3): the current viewpoint rendered at ``size`` px, same camera.

        Rendered on demand (one viewpoint, 0.01-0.05 s at 256 px on a CPU) and kept in memory
        for the last :data:`HUMAN_VIEWS_KEPT` viewpoints, so stepping back and forth is instant.
        """
        key = (self.room_id, self.viewpoint, int(size))
        if key not in self._human_views:
            backend = get_backend(self.spec.backend)
            frames = backend.render(self.world.room, self.world.viewpoint([self.viewpoint]), size=int(size),
                                    camera=self.spec.camera)
            self._human_views[key] = frames["rgb"][0]
            if len(self._human_views) > HUMAN_VIEWS_KEPT:
                self._human_views.popitem(last=False)
        self._human_views.move_to_end(key)
        return self._human_views[key]

    def classes_in_view(self) -> list[tuple[str, tuple[int, int, int], float]]:
        """(class name, palette colour, share of the pixels) of every class in the agent's
        segmentation of the current view, largest share first: the segmentation's legend."""
        ids, counts = np.unique(np.asarray(self.world.segmentation[self.viewpoint]), return_counts=True)
        palette = segmentation_palette()
        share = counts / counts.sum()
        order = np.argsort(-share, kind="stable")
        return [(CLASS_NAMES[ids[i]], tuple(int(c) for c in palette[ids[i]]), float(share[i])) for i in order]

    def heading_scores(self) -> np.ndarray:
        """(P,) score / s_max in % of every reachable position when facing the current heading.

        What the map colours: the score you would get standing there facing as you do now
        (the best over all headings would paint a cell yellow that scores little from here).
        """
        heading = self.viewpoint % NUM_ROTATIONS  # viewpoint index v = position * 8 + heading
        return 100.0 * self.world.score.reshape(-1, NUM_ROTATIONS)[:, heading] / self.world.s_max

    def caption(self) -> str:
        return str(self.world.scores.captions[self.viewpoint])

    def regions(self) -> list:
        """The dense describer's regions (box in pixels of the agent's view, phrase, confidence) of
        the current view; empty for captions and paragraphs."""
        regions = self.world.scores.regions
        return [] if regions is None else list(regions[self.viewpoint])

    def description_kind(self) -> str:
        """What U(I) is here: "regions" (dense captions), "paragraph" (several sentences) or "caption"."""
        if self.world.scores.regions is not None:
            return "regions"
        return "paragraph" if ". " in self.caption() else "caption"

    def detections(self) -> list[tuple[str, float]]:
        """(label, confidence) of the detector's objects in the current view, most confident first."""
        dets = self.world.scores.detections[self.viewpoint]
        return sorted(((d.label, float(d.confidence)) for d in dets), key=lambda x: -x[1])

    def score_terms(self) -> dict[str, float]:
        """score = sim + richness (richness = lambda |O| / N) of the current view, and the room's s_max."""
        s, v = self.world.scores, self.viewpoint
        return {"score": float(self.world.score[v]), "sim": float(s.sim[v]), "richness": float(s.richness[v]),
                "objects": len(s.terms_of(v)[0]), "s_max": self.world.s_max,
                "percent": 100.0 * float(self.world.score[v]) / self.world.s_max}

    def outcome(self) -> dict:
        """Where the episode stands: steps, score of the current view, s_max, score as % of s_max."""
        t = self.score_terms()
        return {"steps": self.steps, "score": t["score"], "s_max": t["s_max"], "percent": t["percent"],
                "stopped": self.terminated, "viewpoint": self.viewpoint}

    def policy_from_start(self, start: int | None = None) -> dict | None:
        """:meth:`outcome` of the policy's own greedy episode from ``start`` (default: this
        episode's start), run in a separate env so this episode is not touched; None without a
        policy. Cached per room and start."""
        if self.policy is None:
            return None
        start = self.trajectory[0] if start is None else int(start)
        key = (self.room_id, start)
        if key not in self._policy_runs:
            env = ESDEnv([self.world], max_steps=self.env.max_steps, rho=self.env.rho)
            twin = StepperModel(env, self.policy, seed=None, spec=self.spec)
            twin.reset(start=start)
            twin.policy_episode()
            self._policy_runs[key] = {**twin.outcome(), "actions": list(twin.actions)}
        return self._policy_runs[key]

    def summary(self) -> dict | None:
        """After the episode ended (STOP or out of steps): ``you`` (:meth:`outcome`), ``policy``
        (:meth:`policy_from_start`, None without a policy) and ``start``; None while it runs."""
        if not self.done:
            return None
        return {"you": self.outcome(), "policy": self.policy_from_start(), "start": self.trajectory[0]}

    # ----------------------------------------------------------------------------- listeners
    def subscribe(self, callback) -> None:
        """Call ``callback(model)`` after every change (the app redraws itself this way)."""
        self._listeners.append(callback)

    def _changed(self) -> None:
        if not self._quiet:
            for cb in self._listeners:
                cb(self)

    # ----------------------------------------------------------------------------- actions
    def step(self, action: int) -> None:
        """Take action index ``action`` (0..71; 0 is STOP) and tell the listeners."""
        self._take(int(action))
        self._changed()

    def move(self, move: int, rotation: int = 0) -> None:
        """Move ``move`` (1..8 relative to the heading, see :class:`Move`; 0 = none), then turn
        right by ``45 * rotation`` degrees. No move and no turn is STOP: use :meth:`stop`."""
        if not (0 <= move < NUM_MOVES):
            raise ValueError(f"move must be in 0..8 ({', '.join(m.label for m in Move)}); got {move}")
        if move == Move.NONE and rotation % NUM_ROTATIONS == 0:
            raise ValueError("no move and no turn is the STOP action; call stop() to end the episode")
        self.step(action_index(move, rotation % NUM_ROTATIONS))

    def rotate(self, k: int) -> None:
        """Turn on the spot by ``45 * k`` degrees, right for k > 0 and left for k < 0."""
        if k % NUM_ROTATIONS == 0:
            raise ValueError("rotate(k) needs k that is not a multiple of 8 (that would be STOP)")
        self.step(action_index(Move.NONE, k % NUM_ROTATIONS))

    def stop(self) -> None:
        """STOP: end the episode here (the paper's SoL is the score of this view)."""
        self.step(STOP)

    def reset(self, start: int | None = None, room: str | None = None) -> None:
        """Start again at viewpoint ``start`` (None: a random start of the env's start split),
        in ``room`` (None: the current room). Clears the trajectory and the policy state."""
        self._reset(start=start, room=self.room_id if room is None else room)
        self._changed()

    def pick_room(self, room_id: str) -> None:
        """Switch to another of the worlds, at a random start."""
        self.reset(start=None, room=room_id)

    def policy_step(self) -> int:
        """Let the policy take one (greedy) step; returns the action and sets the instruction."""
        action = self._policy_step()
        self._changed()
        return action

    def policy_episode(self, delay: float = 0.0) -> list[int]:
        """Let the policy step until it STOPs or the episode runs out of steps; returns its actions.

        With ``delay`` > 0 the listeners hear after every step and each step waits ``delay``
        seconds, so the app animates the walk (0.4 s reads well); with 0 (scripts, tests,
        papermill) no time is lost and the listeners hear once at the end.
        """
        return self._episode(self._policy_step, delay)

    def look_around_episode(self, delay: float = 0.0) -> list[int]:
        """Play the no-learning yardstick *Look around* from here (:func:`esd_lib.agent.yardsticks.look_around`:
        turn through the 8 headings, face the best view seen, STOP); returns its actions. ``delay`` as
        in :meth:`policy_episode`."""
        self._check_running()
        plan = iter(look_around(self.world, self.viewpoint))

        def next_action() -> int:
            action = next(plan)
            self._take(action)
            self.last_instruction = f"look around: {describe_action(action)}"
            return action

        return self._episode(next_action, delay)

    def _episode(self, next_action, delay: float) -> list[int]:
        """Take ``next_action()`` until the episode ends; the listeners hear as :meth:`policy_episode` says."""
        actions = []
        self._quiet = delay <= 0
        try:
            while not self.done:
                actions.append(next_action())
                if delay > 0:
                    self._changed()
                    if not self.done:
                        time.sleep(delay)
        finally:
            self._quiet = False
            if delay <= 0 or not actions:
                self._changed()
        return actions

    # ----------------------------------------------------------------------------- internals
    def _reset(self, start=None, room=None, seed=None) -> None:
        options = {"room": room, "viewpoint": start}
        self.env.reset(seed=seed, options={k: v for k, v in options.items() if v is not None})
        self.trajectory: list[int] = [self.viewpoint]
        self.actions: list[int] = []
        self.terminated = self.truncated = False
        self.last_instruction = ""
        self.policy_instructions: list[tuple[int, str]] = []  # (step, instruction) of every policy step
        self.last_reward = 0.0
        self._state = None  # LSTM (h, c) of the policy, fresh every episode
        self._prev_action = START_ACTION

    def _policy_logits(self):
        """The policy's logits (72,) at the current view and its next LSTM state."""
        cfg = self.policy.config
        obs = observation(self.world, self.viewpoint, cfg.variant, cfg.image_size)
        mask = torch.from_numpy(self.world.transitions[self.viewpoint] >= 0)[None]
        with torch.no_grad():
            logits, state = self.policy.step(obs, mask, torch.tensor([self._prev_action]), self._state)
        return logits[0], state

    def _policy_step(self) -> int:
        if self.policy is None:
            raise RuntimeError("no policy was given to this stepper")
        self._check_running()
        logits, state = self._policy_logits()
        action = int(logits.argmax())  # unavailable actions are masked to the lowest logit
        self._take(action, state)
        self.last_instruction = describe_action(action)
        self.policy_instructions.append((self.steps, self.last_instruction))
        return action

    def _check_running(self) -> None:
        if self.done:
            why = "stopped" if self.terminated else f"ran out of steps ({self.env.max_steps})"
            raise RuntimeError(f"the episode {why}; reset to start a new one")

    def _take(self, action: int, state=None) -> None:
        self._check_running()
        if self.world.transitions[self.viewpoint, action] < 0:
            raise ValueError(f"'{describe_action(action)}' is not available at viewpoint {self.viewpoint} "
                             f"of {self.room_id}: it would leave the floor or cut a corner")
        if self.policy is not None and state is None:
            _, state = self._policy_logits()  # keep the LSTM's history in step with the episode
        if self.policy is not None:
            self._state, self._prev_action = state, action
        _, reward, self.terminated, self.truncated, _ = self.env.step(action)
        self.last_reward = float(reward)
        self.actions.append(action)
        if action != STOP:
            self.trajectory.append(self.viewpoint)
