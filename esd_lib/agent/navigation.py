"""Moves on a room's grid: the available actions A_t, the transition table, shortest paths, and
the start points episodes of each split begin from.

A move (:mod:`esd_lib.agent.actions`) is available when it lands on a reachable position and,
for a diagonal step, both orthogonally adjacent grid points are reachable too (no cutting
corners past furniture). Each table is computed once per room and kept for the
:data:`NAV_CACHE_ROOMS` rooms used most recently (bounded caches keyed by the room object).

Typical use (``room`` from ``esd_lib.sim.load_room``)::

    table = transition_table(room)           # (P * 8, 72) next viewpoint index or -1
    graph = nav_graph(room)                  # all-pairs Floyd-Warshall
    graph.shortest_actions(v_start, v_goal)  # action indices, the last one is STOP
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import floyd_warshall

from esd_lib.agent.actions import (
    DIRECTIONS,
    NUM_ACTIONS,
    NUM_MOVES,
    NUM_ROTATIONS,
    STOP,
    Move,
    action_index,
    relative_move,
    split_action,
)
from esd_lib.config import EXPERTS  # how demonstrations break ties among shortest paths
from esd_lib.paper import GRID_STEP, NUM_HEADINGS, START_BLOCK
from esd_lib.sim import Room, room_split

#: Rooms whose navigation tables are kept, least recently used dropped first: more than the paper
#: preset's 120 rooms, so a pass over a split never rebuilds a table (a table is ~1 MB per room).
NAV_CACHE_ROOMS = 128

# --------------------------------------------------------------------------- position moves


def grid_indices(room: Room) -> np.ndarray:
    """(P, 2) int64 grid indices (ix, iz) = round((x, z) / 0.25) of the reachable positions."""
    return np.rint(room.reachable_positions() / GRID_STEP).astype(np.int64)


@lru_cache(maxsize=NAV_CACHE_ROOMS)
def neighbour_table(room: Room) -> np.ndarray:
    """(P, 8) int64: position reached by one step in world direction d, or -1 if not allowed.

    A diagonal step needs both orthogonal neighbours it passes between to be reachable, so
    the agent never squeezes past the corner of an obstacle.
    """
    ij = grid_indices(room)

    def lookup(offset: np.ndarray) -> np.ndarray:  # (P,) position index or -1
        cell = (ij + offset) * GRID_STEP
        return room.position_index(cell[:, 0], cell[:, 1])

    table = np.stack([lookup(off) for off in DIRECTIONS], axis=1)
    for d in (1, 3, 5, 7):  # diagonals: the orthogonal directions either side are d -/+ 1
        blocked = (table[:, d - 1] < 0) | (table[:, (d + 1) % 8] < 0)
        table[blocked, d] = -1
    return table


@lru_cache(maxsize=NAV_CACHE_ROOMS)
def transition_table(room: Room) -> np.ndarray:
    """(V, 72) int64 next viewpoint index for every viewpoint and action, -1 if unavailable.

    ``V = P * 8`` and viewpoint ``v = p * 8 + h``; ``table >= 0`` is the available mask A_t.
    Cached per room (rollouts index it for whole batches at once).
    """
    nbr = neighbour_table(room)
    num_pos = len(nbr)
    p = np.repeat(np.arange(num_pos), NUM_HEADINGS)  # (V,)
    h = np.tile(np.arange(NUM_HEADINGS), num_pos)  # (V,)
    move = np.arange(NUM_MOVES)
    # target position per (viewpoint, move): itself for no move, else the neighbour
    direction = (h[:, None] + move[None, 1:] - 1) % NUM_HEADINGS  # (V, 8)
    target = np.concatenate([p[:, None], nbr[p[:, None], direction]], axis=1)  # (V, 9)
    new_h = (h[:, None] + np.arange(NUM_ROTATIONS)[None, :]) % NUM_HEADINGS  # (V, 8)
    nxt = target[:, :, None] * NUM_HEADINGS + new_h[:, None, :]  # (V, 9, 8)
    nxt = np.where(target[:, :, None] >= 0, nxt, -1)
    return nxt.reshape(len(p), NUM_ACTIONS)


def available_actions(room: Room, viewpoint: int) -> np.ndarray:
    """bool (72,) mask of the actions available at viewpoint index ``viewpoint`` (A_t)."""
    return transition_table(room)[_check_viewpoint(room, viewpoint)] >= 0


def step_viewpoint(room: Room, viewpoint: int, action: int) -> int:
    """Viewpoint index after taking ``action`` at ``viewpoint``; ValueError if unavailable."""
    move, rotation = split_action(action)
    nxt = int(transition_table(room)[_check_viewpoint(room, viewpoint), action])
    if nxt < 0:
        raise ValueError(
            f"action {action} (move {move.label}, rotate {45 * rotation} degrees) is not "
            f"available at viewpoint {viewpoint} of {room.room_id}: it leaves the reachable area "
            "or cuts a corner"
        )
    return nxt


def viewpoint_index(room: Room, x, z, heading) -> np.ndarray:
    """Viewpoint index ``p * 8 + h`` of (x, z, heading) arrays; -1 where (x, z) is not reachable."""
    p = room.position_index(x, z)
    h = np.mod(np.rint(np.asarray(heading, dtype=np.float64) / 45.0), NUM_HEADINGS)
    return np.where(p >= 0, p * NUM_HEADINGS + h.astype(np.int64), -1)


def _check_viewpoint(room: Room, viewpoint: int) -> int:
    num_views = len(room.reachable_positions()) * NUM_HEADINGS
    if not 0 <= int(viewpoint) < num_views:
        raise ValueError(f"viewpoint index {viewpoint} out of range 0..{num_views - 1} of {room.room_id}")
    return int(viewpoint)


# --------------------------------------------------------------------------- shortest paths


@dataclass(frozen=True, eq=False)
class NavGraph:
    """All-pairs shortest paths over a room's reachable positions (the paper's Floyd-Warshall).

    Attributes:
        neighbours: int64 (P, 8), see :func:`neighbour_table`.
        distances: float64 (P, P) step counts of the 8-neighbour move graph; inf if unconnected.
        predecessors: int32 (P, P), ``predecessors[i, j]`` is the position before j on a
            shortest path from i (-9999 where there is none, scipy's convention).
    """

    neighbours: np.ndarray
    distances: np.ndarray
    predecessors: np.ndarray

    @classmethod
    def from_room(cls, room: Room) -> "NavGraph":
        """Build the move graph (unweighted, undirected, no corner cutting) and run Floyd-Warshall."""
        nbr = neighbour_table(room)
        src, d = np.nonzero(nbr >= 0)
        num_pos = len(nbr)
        graph = csr_matrix(
            (np.ones(len(src)), (src, nbr[src, d])), shape=(num_pos, num_pos)
        )
        dist, pred = floyd_warshall(
            graph, directed=False, unweighted=True, return_predecessors=True
        )
        return cls(neighbours=nbr, distances=dist, predecessors=pred)

    @property
    def num_positions(self) -> int:
        return len(self.neighbours)

    def path(self, p_from: int, p_to: int) -> list[int]:
        """Position indices of a shortest path, both ends included; ValueError if unconnected."""
        if not np.isfinite(self.distances[p_from, p_to]):
            raise ValueError(f"position {p_to} cannot be reached from position {p_from}")
        out = [int(p_to)]
        while out[-1] != p_from:
            out.append(int(self.predecessors[p_from, out[-1]]))
        return out[::-1]

    def viewpoint_distance(self, v_from, v_to) -> np.ndarray | float:
        """Fewest steps from viewpoint(s) ``v_from`` to ``v_to`` (arrays broadcast).

        Each step moves and then rotates freely, so d >= 1 position steps also fix the final
        heading on the last step (cost d); at the same position a wrong heading costs 1 step.
        The final STOP is not counted.
        """
        v_from, v_to = np.asarray(v_from), np.asarray(v_to)
        d = self.distances[v_from // NUM_HEADINGS, v_to // NUM_HEADINGS]
        turn = (v_from % NUM_HEADINGS) != (v_to % NUM_HEADINGS)
        out = np.where(d == 0, turn.astype(np.float64), d)
        return float(out) if out.ndim == 0 else out

    def shortest_actions(self, v_from: int, v_to: int, expert: str = "face-motion") -> list[int]:
        """Action indices of a shortest path from ``v_from`` to ``v_to``, ending with :data:`STOP`.

        Length is ``viewpoint_distance(v_from, v_to) + 1``; shortest paths tie, and ``expert``
        picks one:

        * ``"face-motion"`` (default): each move's rotation turns the agent toward its next move,
          so from the second step on it walks forward, seeing where it goes; among the shortest
          position paths it takes the one whose steps turn least (the first step as close to the
          start heading as possible), and the last move turns to the target's heading.
        * ``"keep-heading"``: the heading stays fixed along a Floyd-Warshall path (sideways or
          backwards if need be) and the last move rotates to the target heading.
        """
        if expert not in EXPERTS:
            raise ValueError(f"expert must be one of {EXPERTS}, got {expert!r}")
        p_from, h = divmod(int(v_from), NUM_HEADINGS)
        p_to, h_to = divmod(int(v_to), NUM_HEADINGS)
        if p_from == p_to:
            return [STOP] if h == h_to else [action_index(Move.NONE, (h_to - h) % NUM_ROTATIONS), STOP]
        if expert == "keep-heading":
            path = self.path(p_from, p_to)
            directions = [int(np.flatnonzero(self.neighbours[a] == b)[0]) for a, b in zip(path[:-1], path[1:])]
            headings = [h] * len(directions) + [h_to]  # the heading each move is taken at, then the target's
        else:
            directions = self.smooth_directions(p_from, p_to, h)
            headings = [h] + directions[1:] + [h_to]
        actions = [action_index(relative_move(headings[i], d), (headings[i + 1] - headings[i]) % NUM_ROTATIONS)
                   for i, d in enumerate(directions)]
        return actions + [STOP]

    def smooth_directions(self, p_from: int, p_to: int, heading: int) -> list[int]:
        """World directions of a shortest position path from ``p_from`` to ``p_to`` that turns as
        little as possible: each step goes to a neighbour one step closer to ``p_to`` whose
        direction is nearest the previous step's (the first step's nearest ``heading``)."""
        if not np.isfinite(self.distances[p_from, p_to]):
            raise ValueError(f"position {p_to} cannot be reached from position {p_from}")
        out, p, facing = [], p_from, heading
        while p != p_to:
            closer = [d for d in range(NUM_HEADINGS) if (q := self.neighbours[p, d]) >= 0
                      and self.distances[q, p_to] == self.distances[p, p_to] - 1]
            facing = min(closer, key=lambda d: (min((d - facing) % 8, (facing - d) % 8), d))
            out.append(facing)
            p = int(self.neighbours[p, facing])
        return out


@lru_cache(maxsize=NAV_CACHE_ROOMS)
def nav_graph(room: Room) -> NavGraph:
    """:meth:`NavGraph.from_room`, cached per room (Floyd-Warshall is O(P^3))."""
    return NavGraph.from_room(room)


def viewpoint_distance(room: Room, v_from, v_to):
    """:meth:`NavGraph.viewpoint_distance` on the room's cached graph."""
    return nav_graph(room).viewpoint_distance(v_from, v_to)


def shortest_actions(room: Room, v_from: int, v_to: int, expert: str = "face-motion") -> list[int]:
    """:meth:`NavGraph.shortest_actions` on the room's cached graph (ends with STOP)."""
    return nav_graph(room).shortest_actions(v_from, v_to, expert)


def rollout(room: Room, v_start: int, actions) -> list[int]:
    """Viewpoints visited by taking ``actions`` from ``v_start`` (len(actions) + 1 entries).

    Raises ValueError on an unavailable action; STOP leaves the viewpoint unchanged.
    """
    out = [int(v_start)]
    for a in actions:
        out.append(step_viewpoint(room, out[-1], int(a)))
    return out


# --------------------------------------------------------------------------- start points
# Start points: the paper's validation and test episodes, and the train rooms' own split.
#
# Rooms are split by :func:`esd_lib.sim.room_split` (per category the first 25 rooms train, the
# last 5 are shared by validation and test). Start points in a val/test room: the floor grid is cut
# into 4 x 4 blocks of grid points, block ``(ix // 4, iz // 4)`` with ``ix = round(x / 0.25)``,
# ``iz = round(z / 0.25)``. The point at the fixed offset :data:`VAL_OFFSET` inside every block
# is a validation start, the other 15 are test starts; only reachable points count, so validation
# and test partition the reachable positions. Everything here is a function of the room alone (no randomness).

VAL_OFFSET = (1, 1)  # (ix % 4, iz % 4) of the validation point of each block


def start_split(room: Room) -> tuple[np.ndarray, np.ndarray]:
    """(val int64 (Pv,), test int64 (Pt,)) position indices of the room's reachable positions.

    Purely geometric, so it works on any room; :func:`start_viewpoints` checks the room split.
    """
    ij = np.rint(room.reachable_positions() / GRID_STEP).astype(np.int64)
    is_val = (ij[:, 0] % START_BLOCK == VAL_OFFSET[0]) & (ij[:, 1] % START_BLOCK == VAL_OFFSET[1])
    return np.flatnonzero(is_val), np.flatnonzero(~is_val)


def start_viewpoints(room: Room, which: str) -> np.ndarray:
    """int64 viewpoint indices ``p * 8 + h`` that episodes of a split may start from.

    Every start position comes with all 8 headings. In a training room the block geometry of
    the val/test rooms holds out one position in 16 for checkpoint selection: ``"train"`` gives
    the others (demonstration and REINFORCE starts), ``"select"`` the held-out ones. ``"val"`` /
    ``"test"`` give the validation / test start points of a val/test room. Asking for a split
    the room is not in raises ValueError, so training data never comes from evaluation rooms and
    vice versa.
    """
    split = room_split(room.room_id)
    if which in ("train", "select"):
        if split != "train":
            raise ValueError(f"{room.room_id} is a val/test room; it has no {which} starts")
        positions = start_split(room)[1 if which == "train" else 0]
    elif which in ("val", "test"):
        if split != "valtest":
            raise ValueError(f"{room.room_id} is a training room; it has no {which} starts")
        positions = start_split(room)[0 if which == "val" else 1]
    else:
        raise ValueError(f"which must be 'train', 'select', 'val' or 'test'; got {which!r}")
    return (positions[:, None] * NUM_HEADINGS + np.arange(NUM_HEADINGS)[None, :]).reshape(-1)
