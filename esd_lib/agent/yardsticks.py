"""Yardsticks: agents that learn nothing, to stand beside every learned row.

worlds -> **yardstick episodes** -> table. A learned policy is worth something only where it
beats what needs no learning. Two yardsticks use only what the agent itself has at test time,
the score of the view it stands in (its own describer and detector run at every step):

* :class:`LookAroundPolicy` turns through its 8 headings, one 45° turn per action (7 turns show
  the 7 headings it did not start with), turns to the best view seen and STOPs: NoS <= 8.
* :class:`LookAroundClimbPolicy` looks around, steps one move toward the best view's heading and
  looks around again, as long as each new position shows a view better than the best seen before
  it; then it returns to the best view seen (one action: it is at the last position or the one
  before) and STOPs. Every turn and every move is one action, as for every row; STOP is not counted.

Two read the score table of views the agent has not seen (**privileged**, like the oracle):

* :class:`BestWithinOneMovePolicy` takes the one action (or none) that reaches the best-scoring
  viewpoint within one step of its start.
* :class:`NearestBandPolicy` walks the shortest path to the nearest viewpoint of the target band
  [gamma * s_max, s_max] (the best-scoring one among the nearest) and STOPs.

Each plans its whole episode at ``reset`` and replays it action by action (the plan depends only
on what the episode will see), behind the :class:`~esd_lib.agent.episodes.Agent` interface; in
ESD-v0 the plan functions step the environment directly::

    for action in look_around(env.world, env.v):
        obs, reward, terminated, truncated, info = env.step(action)
"""
from __future__ import annotations

import numpy as np
import torch

from esd_lib.agent.actions import NUM_ACTIONS, STOP, Move, action_index, relative_move
from esd_lib.agent.navigation import nav_graph
from esd_lib.agent.world import RoomWorld
from esd_lib.paper import GAMMA, NUM_HEADINGS
from esd_lib.paper import T as HORIZON

TURN_RIGHT = action_index(Move.NONE, 1)  # one 45° turn, no move


class Walk:
    """One episode walked through a world's transition table, reading a view's score only while
    standing in it: ``seen`` maps every visited viewpoint to its score, in the order seen."""

    def __init__(self, world: RoomWorld, start: int):
        self.world, self.viewpoint, self.actions = world, int(start), []
        self.seen = {self.viewpoint: float(world.score[self.viewpoint])}

    @property
    def position(self) -> int:
        return self.viewpoint // NUM_HEADINGS

    @property
    def heading(self) -> int:
        return self.viewpoint % NUM_HEADINGS

    def take(self, action: int) -> None:
        """Take an available action (ValueError otherwise) and look at the view it leads to."""
        nxt = int(self.world.transitions[self.viewpoint, action])
        if nxt < 0:
            raise ValueError(f"action {action} is not available at viewpoint {self.viewpoint} of {self.world.room_id}")
        self.actions.append(int(action))
        self.viewpoint = nxt
        self.seen.setdefault(nxt, float(self.world.score[nxt]))

    def look_around(self) -> None:
        """Seven 45° turns: all 8 headings of the current position seen."""
        for _ in range(NUM_HEADINGS - 1):
            self.take(TURN_RIGHT)

    def best_seen(self, position: int | None = None) -> int:
        """The best-scoring viewpoint seen (at ``position`` only, if given); the first seen on ties."""
        views = [v for v in self.seen if position is None or v // NUM_HEADINGS == position]
        return max(views, key=lambda v: self.seen[v])  # max keeps the first of equal keys

    def go_to_seen(self, target: int) -> None:
        """Walk to a viewpoint seen before, by the shortest path (one action from the positions the
        climb leaves behind; a turn, or nothing, at the same position)."""
        if target not in self.seen:
            raise ValueError(f"viewpoint {target} has not been seen")
        for a in nav_graph(self.world.room).shortest_actions(self.viewpoint, target)[:-1]:
            self.take(a)

    def plan(self) -> list[int]:
        """The actions taken, then STOP."""
        return self.actions + [STOP]


def look_around(world: RoomWorld, start: int) -> list[int]:
    """Look around's actions from ``start``: 7 turns, a turn to the best view seen (if it is not
    the one faced), STOP."""
    walk = Walk(world, start)
    walk.look_around()
    walk.go_to_seen(walk.best_seen())
    return walk.plan()


def step_toward(walk: Walk, direction: int) -> int | None:
    """The move action toward world ``direction`` (or the available move whose direction is nearest
    to it), turning to face the direction moved in; None when no move is available."""
    moves = []
    for d in range(NUM_HEADINGS):
        turn = (d - walk.heading) % NUM_HEADINGS
        a = action_index(relative_move(walk.heading, d), turn)
        if walk.world.transitions[walk.viewpoint, a] >= 0:
            moves.append((min((d - direction) % 8, (direction - d) % 8), d, a))
    return min(moves)[2] if moves else None


def look_around_climb(world: RoomWorld, start: int, T: int = HORIZON) -> list[int]:
    """Look around + climb's actions from ``start`` (at most T, STOP included).

    Each climb costs one move and 7 turns; one is made only while it leaves room to return to the
    best view seen (one action) and STOP within T.
    """
    walk = Walk(world, start)
    walk.look_around()
    while len(walk.actions) + 1 + (NUM_HEADINGS - 1) + 1 + 1 <= T:
        best_before = walk.seen[walk.best_seen()]
        a = step_toward(walk, walk.best_seen(walk.position) % NUM_HEADINGS)
        if a is None:
            break
        walk.take(a)
        walk.look_around()
        if walk.seen[walk.best_seen(walk.position)] <= best_before:
            break
    walk.go_to_seen(walk.best_seen())
    return walk.plan()


def best_within_one_move(world: RoomWorld, start: int) -> list[int]:
    """(Privileged) the action reaching the best-scoring viewpoint within one step, then STOP
    (STOP alone when the start is that viewpoint)."""
    nxt = world.transitions[start]
    reach = np.where(nxt >= 0, world.score[np.maximum(nxt, 0)], -np.inf)
    reach[STOP] = world.score[start]
    a = int(np.argmax(reach))  # STOP (index 0) wins ties
    return [STOP] if a == STOP else [a, STOP]


def nearest_band(world: RoomWorld, start: int, gamma: float = GAMMA) -> list[int]:
    """(Privileged) the shortest path to the nearest band viewpoint (the best-scoring of the
    nearest), then STOP."""
    band = world.targets(gamma)
    graph = nav_graph(world.room)
    d = np.asarray(graph.viewpoint_distance(np.full(len(band), start), band))
    nearest = band[d == d.min()]
    target = int(nearest[np.argmax(world.score[nearest])])
    return graph.shortest_actions(start, target)


class PlannedPolicy:
    """An :class:`~esd_lib.agent.episodes.Agent` that replays a plan per episode, made at reset by
    ``plan(world, start) -> actions ending with STOP``; greedy rollouts follow it exactly."""

    privileged = False

    def __init__(self, plan, name: str):
        self.plan_episode, self.name = plan, name

    def reset(self, worlds, world_index, start) -> None:
        self.plans = [self.plan_episode(worlds[w], int(v)) for w, v in zip(world_index.tolist(), start.tolist())]
        self.t = np.zeros(len(self.plans), dtype=np.int64)

    def act(self, rows, world_index, viewpoint, mask, prev_action) -> torch.Tensor:
        logits = torch.zeros(len(rows), NUM_ACTIONS)
        for i, r in enumerate(rows.tolist()):
            plan = self.plans[r]
            logits[i, plan[min(self.t[r], len(plan) - 1)]] = 1.0
        self.t[rows] += 1
        return logits

    def __repr__(self) -> str:
        return f"PlannedPolicy({self.name!r})"


class LookAroundPolicy(PlannedPolicy):
    """Look around (see :func:`look_around`): needs only the scores of the views it sees."""

    def __init__(self):
        super().__init__(look_around, "Look around")


class LookAroundClimbPolicy(PlannedPolicy):
    """Look around + climb (see :func:`look_around_climb`): needs only the scores of the views it sees."""

    def __init__(self, T: int = HORIZON):
        super().__init__(lambda w, v: look_around_climb(w, v, T), "Look around + climb")


class BestWithinOneMovePolicy(PlannedPolicy):
    """(Privileged) :func:`best_within_one_move`."""

    privileged = True

    def __init__(self):
        super().__init__(best_within_one_move, "Best within one move (privileged)")


class NearestBandPolicy(PlannedPolicy):
    """(Privileged) :func:`nearest_band`."""

    privileged = True

    def __init__(self, gamma: float = GAMMA):
        super().__init__(lambda w, v: nearest_band(w, v, gamma), "Nearest band (privileged)")
