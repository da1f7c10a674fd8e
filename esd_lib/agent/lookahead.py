"""Learned look-ahead: the kit's own agent, which walks to a view it could not see from its start.

worlds -> **look-ahead network** -> episodes -> table. Looking around (:mod:`esd_lib.agent.yardsticks`)
finds the best of the start position's 8 headings without learning anything. What it cannot do is
judge the positions next to it. The look-ahead network does that from what the agent sees: for
the view I of heading d it predicts the score of each of the 8 headings h' of the position one
step ahead in direction d,

    f(I)[h'] ~= score(step forward from I, then face h')        (8 outputs per view)

trained by regression on the train rooms' score tables (the only use of scores of unseen views,
and only at training time). An episode:

1. look around: 7 turns, all 8 headings of the start position seen, with their own scores;
2. over the 8 seen views and the 8 headings ahead of each, take the candidate with the highest
   predicted score f(I_d)[h']; if it beats the best view seen by ``margin``, make
   that one action (a move toward d, then the turn to h'), and see the view reached;
3. if the view reached is worse than the best seen, go back to the best seen (one action), then STOP.

So an episode ends at the best view it has seen (never below Look around on the same start) after
at most 7 + 1 + 1 actions. The network is the navigation policy's encoder (the same small ResNet
on the view and mean bag of caption words, :class:`~esd_lib.agent.policy.NavPolicy`) with a
regression head instead of the LSTM.

The end of the module measures the score field (how a view's score relates to its neighbours') and
holds a second agent built on it, *Look around, then probe* (issue 34), which predicts the views
one step ahead from what looking around has seen. After looking around the agent knows the score
of all 8 headings of its position, computed by its own describer and detector (not privileged).
The score field is smooth along positions (a view and the view one step forward on the same
heading correlate by about 0.73), so these 8 scores predict the 64 views one step ahead
(8 directions x 8 headings) better than any single view does:

* :func:`copy_seen_heading` guesses a view ahead by the score seen at the same absolute heading;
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
import torch
from torch import nn

from esd_lib.agent.actions import Move, action_index
from esd_lib.agent.navigation import nav_graph, start_split
from esd_lib.agent.policy import ViewEncoder, built_config, observe
from esd_lib.agent.world import RoomWorld
from esd_lib.agent.yardsticks import PlannedPolicy, Walk
from esd_lib.config import PolicyConfig
from esd_lib.paper import NUM_HEADINGS

#: The 8 actions "one step forward, then turn right by 45 * h' degrees" (h' = 0..7).
FORWARD_THEN_TURN = np.array([action_index(Move.FORWARD, r) for r in range(NUM_HEADINGS)])


class LookaheadNet(ViewEncoder, nn.Module):
    """Observation of a view (images uint8 (N, C, S, S), bag of words (N, L)) -> predicted scores (N, 8)."""

    def __init__(self, config: PolicyConfig = PolicyConfig()):
        super().__init__()
        self.config = config = built_config(config)
        features = self.build_encoder(config)  # the navigation policy's encoder
        self.head = nn.Sequential(nn.Linear(features, 128), nn.ReLU(), nn.Linear(128, NUM_HEADINGS))

    @property
    def device(self) -> torch.device:
        return self.head[0].weight.device

    def forward(self, obs) -> torch.Tensor:
        return self.head(self.encode(obs))


def lookahead_targets(world: RoomWorld) -> tuple[np.ndarray, np.ndarray]:
    """The regression targets of every view of ``world``: float32 (V, 8), the score of the view one
    step forward, then facing h', and valid bool (V, 8) (False where the step is blocked)."""
    nxt = world.transitions[:, FORWARD_THEN_TURN]  # (V, 8) viewpoint ahead, -1 if blocked
    valid = nxt >= 0
    return np.where(valid, world.score[np.maximum(nxt, 0)], 0.0).astype(np.float32), valid


@torch.no_grad()
def predict_lookahead(net: LookaheadNet, world: RoomWorld, viewpoints=None, batch: int = 512) -> np.ndarray:
    """The network's predicted scores ahead, float32 (N, 8), for ``viewpoints`` (N,) of ``world``
    (None: all of them, in order)."""
    net.eval()
    views = np.arange(world.num_viewpoints) if viewpoints is None else np.asarray(viewpoints, np.int64)
    cfg = net.config
    out = [net(observe(world, chunk, cfg.variant, cfg.image_size)).float().cpu()
           for chunk in np.array_split(views, max(1, -(-len(views) // batch)))]
    return torch.cat(out).numpy() if out else np.zeros((0, NUM_HEADINGS), np.float32)


def action_to(world: RoomWorld, frm: int, to: int) -> int | None:
    """The one action that leads from viewpoint ``frm`` to ``to``, or None."""
    hits = np.flatnonzero(world.transitions[frm] == to)
    return int(hits[0]) if len(hits) else None


def look_ahead(world: RoomWorld, start: int, predicted: np.ndarray, margin: float = 0.0) -> list[int]:
    """The episode's actions from ``start`` (see the module docstring), reading only the scores of
    the views it stands in and the predictions ``predicted`` (V, 8) of those views."""
    walk = Walk(world, start)
    walk.look_around()
    best = walk.best_seen()
    position_views = [v for v in walk.seen if v // NUM_HEADINGS == walk.position]
    ahead = world.transitions[np.ix_(position_views, FORWARD_THEN_TURN)]  # (8, 8) viewpoints ahead
    value = np.where(ahead >= 0, predicted[position_views], -np.inf)
    d, h = np.unravel_index(int(np.argmax(value)), value.shape)
    target = int(ahead[d, h])
    step = action_to(world, walk.viewpoint, target) if np.isfinite(value[d, h]) else None
    if step is not None and value[d, h] > walk.seen[best] + margin:
        walk.take(step)
        if walk.seen[walk.viewpoint] > walk.seen[best]:
            return walk.plan()
    walk.go_to_seen(best)
    return walk.plan()


class LookaheadPolicy(PlannedPolicy):
    """Learned look-ahead (:func:`look_ahead`) with a trained :class:`LookaheadNet`. At reset the
    network sees the 8 views of each episode's start position (all it will look at), in one batch
    per world."""

    def __init__(self, net: LookaheadNet, margin: float = 0.0, name: str = "Learned look-ahead"):
        self.net, self.margin = net, margin
        super().__init__(self._plan, name)

    def reset(self, worlds, world_index, start) -> None:
        self._predicted = {}
        world_index, start = np.asarray(world_index), np.asarray(start)
        for w in np.unique(world_index):
            positions = np.unique(start[world_index == w] // NUM_HEADINGS)
            views = (positions[:, None] * NUM_HEADINGS + np.arange(NUM_HEADINGS)).reshape(-1)
            predicted = np.full((worlds[w].num_viewpoints, NUM_HEADINGS), np.nan, np.float32)
            predicted[views] = predict_lookahead(self.net, worlds[w], views)
            self._predicted[id(worlds[w])] = predicted  # nan where the episodes never look
        super().reset(worlds, world_index, start)

    def _plan(self, world: RoomWorld, start: int) -> list[int]:
        return look_ahead(world, start, self._predicted[id(world)], self.margin)


# --------------------------------------------------------------------------- the score field
# How smooth the score is around a view decides what walking can gain: these measure it with the
# transition table, so "a step forward" is the action the agent would take, never a column guessed
# from a heading (the target's columns are turns *relative* to the current heading).


def neighbour_pairs(world: RoomWorld, action: int) -> tuple[np.ndarray, np.ndarray]:
    """(score here, score after ``action``) over the viewpoints where ``action`` is available,
    both float64 (n,) in units of the room's s_max."""
    nxt = world.transitions[:, action]
    here = np.flatnonzero(nxt >= 0)
    s_max = float(world.score.max()) or 1.0
    return world.score[here] / s_max, world.score[nxt[here]] / s_max


def neighbour_correlations(worlds) -> dict[str, float]:
    """Pearson correlation of a view's score with its neighbour's, pooled over ``worlds``, for each
    single move without a turn (``"move forward"``, ...), each turn in place (``"turn 45"`` ...
    ``"turn 315"``) and each forward move then turn (``"forward, turn 45"`` ...)."""
    actions = {f"move {m.label}": action_index(m, 0) for m in list(Move)[1:]}
    actions |= {f"turn {45 * r}": action_index(Move.NONE, r) for r in range(1, NUM_HEADINGS)}
    actions |= {f"forward, turn {45 * r}": action_index(Move.FORWARD, r) for r in range(1, NUM_HEADINGS)}
    out = {}
    for name, a in actions.items():
        here, there = (np.concatenate(x) for x in zip(*(neighbour_pairs(w, a) for w in worlds)))
        out[name] = float(np.corrcoef(here, there)[0, 1])
    return out


def copy_seen_heading(world: RoomWorld) -> tuple[np.ndarray, np.ndarray]:
    """The look-ahead's targets predicted by copying what the agent has seen: for the view of
    heading d, the score ahead facing h' is guessed as the score it saw at the same absolute
    heading, (d + h') % 8, of its own position. Returns (guess, valid), both (V, 8) as
    :func:`lookahead_targets` (guess float32)."""
    v = np.arange(world.num_viewpoints)
    position, heading = v // NUM_HEADINGS, v % NUM_HEADINGS
    absolute = (heading[:, None] + np.arange(NUM_HEADINGS)[None, :]) % NUM_HEADINGS
    guess = world.score[position[:, None] * NUM_HEADINGS + absolute].astype(np.float32)
    return guess, world.transitions[:, FORWARD_THEN_TURN] >= 0


def r_squared(predicted: np.ndarray, true: np.ndarray) -> float:
    """1 - mean squared error / variance of ``true`` (flat arrays of equal length)."""
    return float(1 - ((predicted - true) ** 2).mean() / true.var())


# --------------------------------------------------------------------------- look around, then probe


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


def copy_seen_guess(world: RoomWorld) -> np.ndarray:
    """float32 (V, 8): :func:`copy_seen_heading`'s guess of the scores ahead, as a predictor."""
    return copy_seen_heading(world)[0]


#: The table's probe row: its predictor and budget were chosen on the train rooms' selection starts
#: by ``benchmarks/bench_agent_study.py`` (quick: copying 0.9434 at budget 10, against the linear
#: model's 0.9421 and budget 9's 0.9402), so the row learns nothing and reads only seen views.
PROBE_BUDGET = 10


def look_around_then_probe() -> ProbePolicy:
    """The table's row *Look around, then probe*: copy the seen heading, ``PROBE_BUDGET`` actions."""
    return ProbePolicy(copy_seen_guess, PROBE_BUDGET, name="Look around, then probe")
