"""Episodes: a policy stepping through cached viewpoints, many episodes at once.

policy + worlds -> **episodes** -> NoS / SoL (and, with ``train=True``, log-probabilities for
REINFORCE). An episode starts at a viewpoint, and at each step t = 0..T-1 the policy picks an
action from the available set A_t; STOP ends the episode at the current viewpoint. NoS is the
number of steps taken before STOP (T when it never stops), SoL the score of the last viewpoint.

Four policies share one interface (:class:`Agent`): the learned :class:`~esd_lib.agent.policy.NavPolicy`
(wrapped by :func:`as_agent`), :class:`RandomPolicy` (the paper's "Random" baseline),
:class:`StayPolicy` (stops at once) and :class:`OraclePolicy` (the shortest path to the room's
best viewpoint). All episodes of a batch
step together; finished ones are left out of later steps.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from esd_lib.agent.actions import NUM_ACTIONS, STOP
from esd_lib.agent.navigation import nav_graph, start_viewpoints
from esd_lib.agent.policy import START_ACTION, NavPolicy, ObservationBank, masked_logits
from esd_lib.agent.world import RoomWorld
from esd_lib.core.runtime import default_device
from esd_lib.paper import T as HORIZON


class Agent(Protocol):
    """What :func:`run_episodes` needs from a policy.

    ``reset(worlds, world_index, start)`` begins a batch of B episodes; ``act(rows, world_index,
    viewpoint, mask, prev_action)`` returns logits (b, 72) for the b still-running episodes
    ``rows`` (indices into the batch) at their viewpoints; unavailable actions are masked after.
    """

    def reset(self, worlds: list[RoomWorld], world_index: np.ndarray, start: np.ndarray) -> None: ...

    def act(self, rows: np.ndarray, world_index: np.ndarray, viewpoint: np.ndarray,
            mask: torch.Tensor, prev_action: torch.Tensor) -> torch.Tensor: ...


class RandomPolicy:
    """Uniform over the available actions A_t (the paper's "Random" baseline).

    STOP is one of the available actions, so it is drawn with probability 1 / |A_t| each step
    (1/72 in open floor, more next to walls): with T = 40 (the paper's horizon) most random episodes run 20-40 steps,
    in line with the paper's Random NoS of 26.78. Only meaningful with ``greedy=False``.
    """

    def reset(self, worlds, world_index, start) -> None:
        pass

    def act(self, rows, world_index, viewpoint, mask, prev_action) -> torch.Tensor:
        return torch.zeros(len(rows), NUM_ACTIONS)


class StayPolicy:
    """Stops at once: the viewpoint it starts at is where it ends (the "Stay" baseline).

    Not in the paper's table; it shows what an agent gets without moving at all, so a learned
    policy that mostly stops early cannot pass for one that has learned to search.
    """

    def reset(self, worlds, world_index, start) -> None:
        pass

    def act(self, rows, world_index, viewpoint, mask, prev_action) -> torch.Tensor:
        logits = torch.zeros(len(rows), NUM_ACTIONS)
        logits[:, STOP] = 1.0
        return logits


class OraclePolicy:
    """Follows the shortest path to the room's best viewpoint (``world.best``), then STOPs.

    Rooms' reachable positions are one connected component, so the best viewpoint is always
    reachable; NoS equals ``nav_graph(room).viewpoint_distance(start, best)`` and SoL = s_max.
    """

    def reset(self, worlds, world_index, start) -> None:
        self.worlds = worlds
        self._next: dict[tuple[int, int], int] = {}

    def act(self, rows, world_index, viewpoint, mask, prev_action) -> torch.Tensor:
        logits = torch.zeros(len(rows), NUM_ACTIONS)
        for i, (w, v) in enumerate(zip(world_index.tolist(), viewpoint.tolist())):
            if (w, v) not in self._next:
                world = self.worlds[w]
                self._next[(w, v)] = nav_graph(world.room).shortest_actions(v, world.best)[0]
            logits[i, self._next[(w, v)]] = 1.0
        return logits


class NetAgent:
    """A :class:`NavPolicy` behind the :class:`Agent` interface, keeping the LSTM state per episode."""

    def __init__(self, net: NavPolicy, worlds, observations: ObservationBank | None = None):
        self.net = net
        cfg = net.config
        self.obs = observations or ObservationBank(worlds, cfg.variant, cfg.image_size, net.device)

    def reset(self, worlds, world_index, start) -> None:
        B, H = len(world_index), self.net.config.hidden
        zeros = torch.zeros(1, B, H, device=self.net.device)
        self.h, self.c = zeros, zeros.clone()

    def act(self, rows, world_index, viewpoint, mask, prev_action) -> torch.Tensor:
        idx = torch.as_tensor(rows, device=self.net.device)
        state = (self.h[:, idx], self.c[:, idx])
        logits, (h, c) = self.net.step(self.obs(world_index, viewpoint), mask, prev_action, state)
        # out-of-place so that gradients flow through the state when rolling out with train=True
        self.h, self.c = self.h.index_copy(1, idx, h), self.c.index_copy(1, idx, c)
        return logits


def as_agent(policy, worlds, observations: ObservationBank | None = None) -> Agent:
    """``policy`` itself, or a :class:`NetAgent` when it is a :class:`NavPolicy`."""
    return NetAgent(policy, worlds, observations) if isinstance(policy, NavPolicy) else policy


@dataclass
class Episodes:
    """A batch of finished episodes (N of them, horizon T).

    Attributes:
        world_index, start: int64 (N,) world and start viewpoint of each episode.
        viewpoints: int64 (N, T + 1) viewpoints visited, start first; -1 after the last one.
        actions: int64 (N, T) actions taken (STOP included); -1 after the last one.
        step_mask: bool (N, T) steps taken (``actions >= 0``).
        scores: float32 (N, T + 1) score of each visited viewpoint; nan after the last one.
        nos: int64 (N,) steps before STOP (T if the episode never stopped).
        stopped: bool (N,) whether STOP was chosen within T steps.
        sol: float32 (N,) score of the last viewpoint; s_max: float32 (N,) of the episode's room.
        log_probs, entropies: float (N, T) tensors of log pi(a_t | history) and the policy's
            entropy at each step (0 where no step was taken); with grad when run with train=True.
        greedy_probs: float32 (N, T) the probability the policy gave its most likely action at each
            step (nan where no step was taken): how close a sampling policy is to its greedy one.
    """

    world_index: np.ndarray
    start: np.ndarray
    viewpoints: np.ndarray
    actions: np.ndarray
    step_mask: np.ndarray
    scores: np.ndarray
    nos: np.ndarray
    stopped: np.ndarray
    sol: np.ndarray
    s_max: np.ndarray
    log_probs: torch.Tensor
    entropies: torch.Tensor
    greedy_probs: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.start)

    def trajectory(self, i: int) -> list[int]:
        """Viewpoints of episode i, start included (NoS + 1 of them)."""
        return self.viewpoints[i][self.viewpoints[i] >= 0].tolist()

    def summary(self) -> dict[str, float]:
        """Means over episodes: NoS, SoL, SoL / s_max and the fraction that stopped."""
        return {"NoS": float(self.nos.mean()), "SoL": float(self.sol.mean()),
                "SoL/s_max": float((self.sol / np.maximum(self.s_max, 1e-8)).mean()),
                "stopped": float(self.stopped.mean()), "episodes": len(self)}


def _stack_tables(worlds, observations: ObservationBank | None = None):
    """Transitions of all worlds in one (sum V, 72) table of local next viewpoints, their scores
    and offsets; the table is the bank's own when ``observations`` holds these very worlds."""
    offsets = np.concatenate([[0], np.cumsum([w.num_viewpoints for w in worlds])]).astype(np.int64)
    stacked = observations is not None and observations.built_from(worlds)
    table = observations.transitions if stacked else np.concatenate([w.transitions for w in worlds])
    return table, np.concatenate([w.score for w in worlds]), offsets


def run_episodes(policy, worlds: list[RoomWorld], starts, T: int = HORIZON, greedy: bool = True, seed: int = 0,
                 device=None, batch: int = 256, train: bool = False,
                 observations: ObservationBank | None = None) -> Episodes:
    """Roll ``policy`` out from every start ``(world_index, viewpoint)``, ``batch`` episodes at a time.

    Greedy takes the most probable available action; otherwise actions are sampled with a
    ``torch.Generator`` seeded by ``seed`` (reproducible for the same seed and ``batch``; greedy
    results do not depend on ``batch``). A NavPolicy runs in eval mode (BatchNorm uses its
    running statistics, so an episode does not depend on the others in its batch); with
    ``train=True`` the log-probabilities keep their graph for REINFORCE.
    """
    starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
    table, score_all, offsets = _stack_tables(worlds, observations)
    s_max = np.array([w.s_max for w in worlds], dtype=np.float32)
    if isinstance(policy, NavPolicy):
        device = policy.device if device is None else torch.device(device)
        policy.to(device)
        was_training = policy.training
        policy.eval()
    else:
        device, was_training = default_device(device), None
    agent = as_agent(policy, worlds, observations)
    gen = torch.Generator().manual_seed(seed)
    chunks = []
    try:
        with torch.set_grad_enabled(train):
            for lo in range(0, len(starts), batch):
                chunks.append(_run_chunk(agent, worlds, starts[lo:lo + batch], table, score_all, offsets,
                                         T, greedy, gen, device))
    finally:
        if was_training:
            policy.train()

    def cat(k):
        return np.concatenate([c[k] for c in chunks]) if chunks else np.zeros((0,))

    wi = starts[:, 0]
    nos, stopped = cat("nos").astype(np.int64), cat("stopped").astype(bool)
    viewpoints = cat("viewpoints").astype(np.int64).reshape(-1, T + 1)
    last = viewpoints[np.arange(len(wi)), nos]
    scores = np.where(viewpoints >= 0, score_all[offsets[wi][:, None] + np.maximum(viewpoints, 0)], np.nan)
    empty = torch.zeros(0, T)
    return Episodes(
        world_index=wi, start=starts[:, 1], viewpoints=viewpoints,
        actions=cat("actions").astype(np.int64).reshape(-1, T), step_mask=cat("actions").reshape(-1, T) >= 0,
        scores=scores.astype(np.float32), nos=nos, stopped=stopped,
        sol=score_all[offsets[wi] + last].astype(np.float32), s_max=s_max[wi],
        log_probs=torch.cat([c["log_probs"] for c in chunks]) if chunks else empty,
        entropies=torch.cat([c["entropies"] for c in chunks]) if chunks else empty,
        greedy_probs=cat("greedy_probs").astype(np.float32).reshape(-1, T),
    )


def _run_chunk(agent, worlds, starts, table, score_all, offsets, T, greedy, gen, device) -> dict:
    """Step B episodes together until all stopped or T steps; arrays as in :class:`Episodes`."""
    B = len(starts)
    wi, v = starts[:, 0].copy(), starts[:, 1].copy()
    agent.reset(worlds, wi, v.copy())
    viewpoints = np.full((B, T + 1), -1, dtype=np.int64)
    actions = np.full((B, T), -1, dtype=np.int64)
    viewpoints[:, 0] = v
    nos = np.full(B, T, dtype=np.int64)
    alive = np.ones(B, dtype=bool)
    prev = torch.full((B,), START_ACTION, dtype=torch.long)
    log_probs, entropies = [], []
    greedy_probs = np.full((B, T), np.nan, dtype=np.float32)
    for t in range(T):
        rows = np.flatnonzero(alive)
        if len(rows) == 0:
            break
        nxt = table[offsets[wi[rows]] + v[rows]]  # (b, 72) next local viewpoint or -1
        mask = torch.from_numpy(nxt >= 0).to(device)
        logits = masked_logits(agent.act(rows, wi[rows], v[rows], mask, prev[rows].to(device)).to(device), mask)
        logp_all = torch.log_softmax(logits, dim=-1)
        if greedy:
            a = logits.argmax(dim=-1).cpu()
        else:
            a = torch.multinomial(logp_all.detach().exp().cpu(), 1, generator=gen)[:, 0]
        a_dev = a.to(device)
        idx = torch.as_tensor(rows, device=device)
        lp = logp_all.gather(1, a_dev[:, None])[:, 0]
        ent = -(logp_all.exp() * logp_all).sum(-1)
        greedy_probs[rows, t] = logp_all.detach().max(-1).values.exp().cpu().numpy()
        log_probs.append(torch.zeros(B, device=device, dtype=lp.dtype).index_put((idx,), lp))
        entropies.append(torch.zeros(B, device=device, dtype=ent.dtype).index_put((idx,), ent))
        a_np = a.numpy()
        actions[rows, t] = a_np
        prev[rows] = a
        stop = a_np == STOP
        nos[rows[stop]] = t
        alive[rows[stop]] = False
        moving = rows[~stop]
        v[moving] = nxt[~stop, a_np[~stop]]
        viewpoints[moving, t + 1] = v[moving]
    while len(log_probs) < T:  # every episode stopped early: pad the remaining steps
        log_probs.append(torch.zeros(B, device=device))
        entropies.append(torch.zeros(B, device=device))
    return {"nos": nos, "stopped": ~alive, "viewpoints": viewpoints, "actions": actions,
            "log_probs": torch.stack(log_probs, 1), "entropies": torch.stack(entropies, 1),
            "greedy_probs": greedy_probs}


def random_baseline(worlds, starts, T: int = HORIZON, seed: int = 0, batch: int = 1024) -> Episodes:
    """The paper's Random baseline: :class:`RandomPolicy` sampled with ``seed``."""
    return run_episodes(RandomPolicy(), worlds, starts, T=T, greedy=False, seed=seed, batch=batch)


def all_starts(worlds, which: str = "train") -> np.ndarray:
    """int64 (N, 2) (world index, viewpoint) of every start of ``which`` split in the worlds."""
    return np.concatenate([np.stack([np.full(len(s), i), s], 1)
                           for i, w in enumerate(worlds) for s in [start_viewpoints(w.room, which)]])
