"""Honest statistics for a table whose starts cluster in rooms.

Starts of one room share its layout, describer errors and score scale, so they are not
independent: a standard error over starts is too small. Here the unit is the room.

For per-start values x_i (i = 1..N) in G rooms, the mean's cluster-robust (CR1) standard error is

    se^2 = G / (G - 1) * sum_g ( sum_{i in g} (x_i - mean) )^2 / N^2,

and a claim "A over B" is judged on the paired differences d_i = a_i - b_i of the same starts:
the 95 % interval mean(d) +- t_{G-1, 0.975} se(d). It **holds** when the interval lies above 0,
is a **tie** when it contains 0 and is **broken** when it lies below 0.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

VERDICTS = ("holds", "tie", "broken")


def clustered_se(values, clusters) -> float:
    """Cluster-robust (CR1) standard error of the mean of ``values`` (N,) grouped by ``clusters``
    (N,) labels; nan with fewer than two clusters."""
    x = np.asarray(values, dtype=np.float64)
    g = np.asarray(clusters)
    if x.shape != g.shape or x.ndim != 1:
        raise ValueError(f"values and clusters must be 1-d of one length, got {x.shape} and {g.shape}")
    labels, idx = np.unique(g, return_inverse=True)
    G, N = len(labels), len(x)
    if G < 2:
        return float("nan")
    sums = np.bincount(idx, weights=x - x.mean(), minlength=G)
    return float(np.sqrt(G / (G - 1) * np.sum(sums ** 2)) / N)


def verdict(low: float, high: float) -> str:
    """"holds" when the interval is above 0, "broken" when below, "tie" when it contains 0."""
    return "holds" if low > 0 else "broken" if high < 0 else "tie"


@dataclass(frozen=True)
class PairedDifference:
    """mean(a - b) over the same starts, its room-clustered se and 95 % interval, and the verdict."""

    better: str
    worse: str
    diff: float
    se: float
    low: float
    high: float
    verdict: str
    rooms: int
    starts: int

    def __str__(self) -> str:
        return (f"{self.better} over {self.worse}: {self.diff:+.4f} "
                f"[{self.low:+.4f}, {self.high:+.4f}] ({self.verdict})")

    def to_dict(self) -> dict:
        return asdict(self)


def paired_difference(a, b, clusters, better: str = "A", worse: str = "B", level: float = 0.95) -> PairedDifference:
    """Paired difference of per-start values ``a`` and ``b`` (N,) of the same starts, clustered by
    ``clusters`` (N,); the interval uses Student's t with G - 1 degrees of freedom."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired values must come from the same starts, got shapes {a.shape} and {b.shape}")
    d = a - b
    se = clustered_se(d, clusters)
    G = len(np.unique(clusters))
    half = stats.t.ppf(0.5 + level / 2, G - 1) * se if G > 1 else float("nan")
    mean = float(d.mean())
    low, high = mean - half, mean + half
    v = verdict(low, high) if np.isfinite(half) else "tie"
    return PairedDifference(better, worse, mean, float(se), float(low), float(high), v, G, len(d))
