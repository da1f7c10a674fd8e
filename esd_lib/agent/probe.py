"""Predicting the views one step ahead from what looking around has seen, and an agent that probes them.

worlds -> **seen-eight predictor** -> episodes -> table. After looking around (:mod:`esd_lib.agent.yardsticks`)
the agent knows the score of all 8 headings of its position, computed by its own describer and
detector (not privileged). The score field is smooth along positions (a view and the view one step
forward on the same heading correlate by about 0.73), so these 8 scores predict the 64 views one
step ahead (8 directions x 8 headings) better than any single view does:

* :func:`copy_seen_heading` (in :mod:`esd_lib.agent.lookahead`) guesses a view ahead by the score seen
  at the same absolute heading;
* :func:`neighbours_mean` by the mean of that heading's score and its two neighbouring headings';
* :class:`SeenLinear` by a linear model on the seen eight (per relative heading, 8 x 9 weights),
  fitted by least squares on the train rooms' score tables.

All predict the look-ahead's targets (:func:`~esd_lib.agent.lookahead.lookahead_targets`): for the
view of heading d, column h' is the view one step forward (direction d), then facing (d + h') % 8.

:func:`look_around_probe` is the agent: look around, then visit the neighbouring views in the order
of their predicted score, as long as each visit and the way back to the best view seen fit within
``budget`` actions; end at the best view seen (never below Look around on the same start).
"""
from __future__ import annotations

import numpy as np

from esd_lib.agent.lookahead import FORWARD_THEN_TURN, lookahead_targets
from esd_lib.agent.navigation import nav_graph, start_split
from esd_lib.agent.world import RoomWorld
from esd_lib.agent.yardsticks import PlannedPolicy, Walk
from esd_lib.paper import NUM_HEADINGS


def seen_eight(world: RoomWorld) -> np.ndarray:
    """float32 (V, 8): for the view of heading d, column j is the score of heading (d + j) % 8 at
    the same position (what looking around there shows, relative to the view's heading)."""
    v = np.arange(world.num_viewpoints)
    position, heading = v // NUM_HEADINGS, v % NUM_HEADINGS
    relative = (heading[:, None] + np.arange(NUM_HEADINGS)[None, :]) % NUM_HEADINGS
    return world.score[position[:, None] * NUM_HEADINGS + relative].astype(np.float32)


def neighbours_mean(world: RoomWorld) -> np.ndarray:
    """float32 (V, 8): the look-ahead's targets guessed by the mean of the seen score at the same
    absolute heading and at its two neighbouring headings (45 degrees either side)."""
    seen = seen_eight(world)
    return ((np.roll(seen, 1, axis=1) + seen + np.roll(seen, -1, axis=1)) / 3).astype(np.float32)


class SeenLinear:
    """A linear model of the scores one step ahead on the seen eight: prediction (V, 8) =
    [seen_eight, 1] (V, 9) @ ``weights`` (9, 8), in the units of the scores (no s_max needed)."""

    def __init__(self, weights: np.ndarray):
        self.weights = np.asarray(weights, np.float64).reshape(NUM_HEADINGS + 1, NUM_HEADINGS)

    @classmethod
    def fit(cls, worlds, ridge: float = 1e-3, skip_select: bool = True) -> "SeenLinear":
        """Least squares (with a small ``ridge``) on every view of ``worlds`` with a free step ahead,
        one column at a time over its valid targets; ``skip_select`` leaves out the train rooms'
        held-out selection positions, so agents are chosen on starts the fit has not seen."""
        features, targets, valid = [], [], []
        for w in worlds:
            keep = np.ones(w.num_viewpoints, bool)
            if skip_select:
                keep &= ~np.isin(np.arange(w.num_viewpoints) // NUM_HEADINGS, start_split(w.room)[0])
            t, ok = lookahead_targets(w)
            features.append(design(w)[keep])
            targets.append(t[keep])
            valid.append(ok[keep])
        a, y, ok = (np.concatenate(x) for x in (features, targets, valid))
        eye = ridge * np.eye(a.shape[1])
        columns = [np.linalg.solve(a[ok[:, j]].T @ a[ok[:, j]] + eye, a[ok[:, j]].T @ y[ok[:, j], j])
                   for j in range(NUM_HEADINGS)]
        return cls(np.stack(columns, axis=1))

    def __call__(self, world: RoomWorld) -> np.ndarray:
        """float32 (V, 8) predicted scores ahead of every view of ``world``."""
        return (design(world) @ self.weights).astype(np.float32)


def design(world: RoomWorld) -> np.ndarray:
    """float64 (V, 9): the seen eight and a constant 1, the linear model's inputs."""
    return np.c_[seen_eight(world).astype(np.float64), np.ones(world.num_viewpoints)]


def look_around_probe(world: RoomWorld, start: int, predicted: np.ndarray, budget: int = 10) -> list[int]:
    """Look around, then probe: the actions from ``start`` (STOP last, at most ``budget`` before it).

    ``predicted`` (V, 8) holds the predicted scores ahead of the views (only the start position's
    8 rows are read). After the 7 turns, the 64 views one step away are visited best predicted
    first (shortest path from where the agent stands, usually one action), skipping any whose visit
    and the way from it back to the best view seen would exceed ``budget``; then the agent walks to
    the best view it has seen and STOPs.
    """
    walk = Walk(world, start)
    walk.look_around()
    graph = nav_graph(world.room)
    views = walk.position * NUM_HEADINGS + np.arange(NUM_HEADINGS)
    ahead = world.transitions[np.ix_(views, FORWARD_THEN_TURN)].reshape(-1)  # (64,) views one step away
    value = predicted[views].reshape(-1)
    for i in np.argsort(-value, kind="stable"):
        target = int(ahead[i])
        if target < 0 or target in walk.seen:
            continue
        cost = graph.viewpoint_distance(walk.viewpoint, target) + graph.viewpoint_distance(target, walk.best_seen())
        if len(walk.actions) + cost <= budget:
            for a in graph.shortest_actions(walk.viewpoint, target)[:-1]:
                walk.take(a)
    walk.go_to_seen(walk.best_seen())
    return walk.plan()


class ProbePolicy(PlannedPolicy):
    """Look around, then probe (:func:`look_around_probe`) with the predictions of ``predictor``
    (world -> (V, 8), e.g. :class:`SeenLinear` or :func:`~esd_lib.agent.lookahead.copy_seen_heading`'s
    guess), made once per world at reset."""

    def __init__(self, predictor, budget: int = 10, name: str = "Look around, then probe"):
        self.predictor, self.budget = predictor, budget
        super().__init__(self._plan, name)

    def reset(self, worlds, world_index, start) -> None:
        self._predicted = {id(worlds[w]): self.predictor(worlds[w]) for w in np.unique(np.asarray(world_index))}
        super().reset(worlds, world_index, start)

    def _plan(self, world: RoomWorld, start: int) -> list[int]:
        return look_around_probe(world, start, self._predicted[id(world)], self.budget)
