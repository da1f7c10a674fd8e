"""The paper's action space A = A_M x A_R, transitions on a room's grid, and shortest paths.

An action is a *move* followed by a *rotation* (the paper moves first, then rotates):

* move ``m`` in 0..8: 0 is no move; 1..8 step 0.25 m in a direction relative to the agent's
  heading, clockwise seen from above: forward, forward-right, right, back-right, back,
  back-left, left, forward-left. Because headings are multiples of 45 degrees, every move lands
  on one of the 8 grid neighbours; diagonal neighbours are 0.25 m away in both x and z.
* rotation ``r`` in 0..7: heading += 45 * r degrees, i.e. turn right by 45 * r (heading grows from
  +z toward +x, which is clockwise seen from above in AI2-THOR's y-up frame).

Action index ``a = m * 8 + r``; ``a = 0`` (no move, no rotation) is :data:`STOP`, always available.
A move is available when it lands on a reachable position and, for a diagonal step, both
orthogonally adjacent grid points are reachable too (no cutting corners past furniture).

Grid directions are numbered like headings: world direction ``d`` points along heading ``45 d``,
so move ``m`` at heading index ``h`` goes in world direction ``(h + m - 1) % 8``.

Typical use (``room`` from ``esd_lib.sim.load_room``)::

    table = transition_table(room)           # (P * 8, 72) next viewpoint index or -1
    graph = nav_graph(room)                  # all-pairs Floyd-Warshall, cached on the room
    graph.shortest_actions(v_start, v_goal)  # action indices, the last one is STOP
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import floyd_warshall

from .sim.room import GRID_STEP, NUM_HEADINGS, Room

NUM_MOVES = 9
NUM_ROTATIONS = NUM_HEADINGS  # 8 rotations by k * 45 degrees
NUM_ACTIONS = NUM_MOVES * NUM_ROTATIONS  # 72
STOP = 0
NO_MOVE = 0
MOVE_NAMES: tuple[str, ...] = (
    "none",
    "forward",
    "forward-right",
    "right",
    "back-right",
    "back",
    "back-left",
    "left",
    "forward-left",
)

# Grid offset (dix, diz) of world direction d, i.e. (sin, cos) of heading 45 d rounded to the grid.
DIRECTIONS = np.array(
    [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)], dtype=np.int64
)


class Action(NamedTuple):
    """An action split into its parts: ``move`` in 0..8 and ``rotation`` in 0..7."""

    move: int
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
    return Action(int(action) // NUM_ROTATIONS, int(action) % NUM_ROTATIONS)


def world_direction(heading_index: int, move: int) -> int:
    """World direction 0..7 of relative move 1..8 taken at heading index 0..7."""
    return (heading_index + move - 1) % NUM_HEADINGS


def relative_move(heading_index: int, direction: int) -> int:
    """Relative move 1..8 that steps in world direction ``direction`` at ``heading_index``."""
    return (direction - heading_index) % NUM_HEADINGS + 1


# --------------------------------------------------------------------------- position moves


def grid_indices(room: Room) -> np.ndarray:
    """(P, 2) int64 grid indices (ix, iz) = round((x, z) / 0.25) of the reachable positions."""
    return np.rint(room.reachable_positions() / GRID_STEP).astype(np.int64)


def neighbour_table(room: Room) -> np.ndarray:
    """(P, 8) int64: position reached by one step in world direction d, or -1 if not allowed.

    A diagonal step needs both orthogonal neighbours it passes between to be reachable, so
    the agent never squeezes past the corner of an obstacle.
    """
    if "nav_neighbours" not in room._cache:
        ij = grid_indices(room)

        def lookup(offset: np.ndarray) -> np.ndarray:  # (P,) position index or -1
            cell = (ij + offset) * GRID_STEP
            return room.position_index(cell[:, 0], cell[:, 1])

        table = np.stack([lookup(off) for off in DIRECTIONS], axis=1)
        for d in (1, 3, 5, 7):  # diagonals: the orthogonal directions either side are d -/+ 1
            blocked = (table[:, d - 1] < 0) | (table[:, (d + 1) % 8] < 0)
            table[blocked, d] = -1
        room._cache["nav_neighbours"] = table
    return room._cache["nav_neighbours"]


def transition_table(room: Room) -> np.ndarray:
    """(V, 72) int64 next viewpoint index for every viewpoint and action, -1 if unavailable.

    ``V = P * 8`` and viewpoint ``v = p * 8 + h``; ``table >= 0`` is the available mask A_t.
    Cached on the room (rollouts index it for whole batches at once).
    """
    if "nav_transitions" not in room._cache:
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
        room._cache["nav_transitions"] = nxt.reshape(len(p), NUM_ACTIONS)
    return room._cache["nav_transitions"]


def available_actions(room: Room, viewpoint: int) -> np.ndarray:
    """bool (72,) mask of the actions available at viewpoint index ``viewpoint`` (A_t)."""
    return transition_table(room)[_check_viewpoint(room, viewpoint)] >= 0


def step_viewpoint(room: Room, viewpoint: int, action: int) -> int:
    """Viewpoint index after taking ``action`` at ``viewpoint``; ValueError if unavailable."""
    move, rotation = split_action(action)
    nxt = int(transition_table(room)[_check_viewpoint(room, viewpoint), action])
    if nxt < 0:
        raise ValueError(
            f"action {action} (move {MOVE_NAMES[move]}, rotate {45 * rotation} degrees) is not "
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

    def shortest_actions(self, v_from: int, v_to: int) -> list[int]:
        """Action indices leading from ``v_from`` to ``v_to``, ending with :data:`STOP`.

        Length is ``viewpoint_distance(v_from, v_to) + 1``. The heading stays fixed along the
        path and the last move also rotates to the target heading (moves are relative to the
        heading, so each grid step is translated with the heading at that step).
        """
        p_from, h = divmod(int(v_from), NUM_HEADINGS)
        p_to, h_to = divmod(int(v_to), NUM_HEADINGS)
        path = self.path(p_from, p_to)
        if len(path) == 1:
            return [STOP] if h == h_to else [action_index(NO_MOVE, (h_to - h) % 8), STOP]
        actions = []
        for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
            direction = int(np.flatnonzero(self.neighbours[a] == b)[0])
            last = i == len(path) - 2
            rotation = (h_to - h) % NUM_HEADINGS if last else 0
            actions.append(action_index(relative_move(h, direction), rotation))
            h = (h + rotation) % NUM_HEADINGS
        return actions + [STOP]


def nav_graph(room: Room) -> NavGraph:
    """:meth:`NavGraph.from_room`, cached on the room (Floyd-Warshall is O(P^3))."""
    if "nav_graph" not in room._cache:
        room._cache["nav_graph"] = NavGraph.from_room(room)
    return room._cache["nav_graph"]


def viewpoint_distance(room: Room, v_from, v_to):
    """:meth:`NavGraph.viewpoint_distance` on the room's cached graph."""
    return nav_graph(room).viewpoint_distance(v_from, v_to)


def shortest_actions(room: Room, v_from: int, v_to: int) -> list[int]:
    """:meth:`NavGraph.shortest_actions` on the room's cached graph (ends with STOP)."""
    return nav_graph(room).shortest_actions(v_from, v_to)


def rollout(room: Room, v_start: int, actions) -> list[int]:
    """Viewpoints visited by taking ``actions`` from ``v_start`` (len(actions) + 1 entries).

    Raises ValueError on an unavailable action; STOP leaves the viewpoint unchanged.
    """
    out = [int(v_start)]
    for a in actions:
        out.append(step_viewpoint(room, out[-1], int(a)))
    return out
