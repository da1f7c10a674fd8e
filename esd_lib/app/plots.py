"""Pictures for the notebooks: top-down room maps, first-person views, trajectories.

Maps are drawn in world metres with x to the right and z up, as a floor plan seen from above.
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

from esd_lib.paper import ROTATION_STEP
from esd_lib.sim import CLASS_ID, CLASS_NAMES, STRUCTURAL, Room, segmentation_palette

_SHELL = {CLASS_ID["Floor"], CLASS_ID["Ceiling"], CLASS_ID["Wall"]}


def plot_room_map(room: Room, ax=None, values=None, cmap="viridis", trajectory=None, targets=None,
                  best=None, label_objects=True, title=None, colorbar_label=None):
    """Floor plan of ``room``: furniture footprints, reachable grid points, optional overlays.

    Args:
        values: optional (P,) number per reachable position (e.g. the best score over headings),
            drawn as coloured grid cells instead of plain dots.
        trajectory: optional (T, 3) viewpoints (x, z, heading), drawn as a red path with arrows.
        targets: optional (M, 2) positions to ring (e.g. target candidates within 0.95 s_max).
        best: optional viewpoint (x, z, heading) drawn as a star with its heading.
    """
    ax = ax or plt.subplots(figsize=(5, 5 * room.depth / room.width))[1]
    ax.add_patch(Rectangle((0, 0), room.width, room.depth, fc="#f4f1ea", ec="#444", lw=2))
    order = np.argsort(room.boxes[:, 1, 1])  # low parts first, so table tops cover their legs
    for k in order:
        cls = int(room.box_class[k])
        if cls in _SHELL:
            continue
        (x0, _, z0), (x1, _, z1) = room.boxes[k]
        ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, fc=room.box_color[k], ec="none", alpha=0.9))
    pos = room.reachable_positions()
    if values is None:
        ax.scatter(pos[:, 0], pos[:, 1], s=4, c="#3a6ea5", zorder=3, label="reachable")
    else:
        sc = ax.scatter(pos[:, 0], pos[:, 1], s=28, c=values, cmap=cmap, marker="s", zorder=3)
        plt.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, label=colorbar_label)
    if label_objects:
        for inst, cls in enumerate(room.instance_class):
            if int(cls) in STRUCTURAL:
                continue
            b = room.boxes[room.box_instance == inst]
            if not len(b):  # e.g. an AI2-THOR instance without a bounding box
                continue
            lo, hi = b[:, 0].min(0), b[:, 1].max(0)
            ax.text((lo[0] + hi[0]) / 2, (lo[2] + hi[2]) / 2, CLASS_NAMES[cls], fontsize=6,
                    ha="center", va="center", zorder=4, color="#222")
    if targets is not None and len(targets):
        t = np.asarray(targets)
        ax.scatter(t[:, 0], t[:, 1], s=60, facecolors="none", edgecolors="orange", lw=1.5, zorder=5,
                   label="targets")
    if trajectory is not None and len(trajectory):
        draw_trajectory(ax, np.asarray(trajectory))
    if best is not None:
        bx, bz, bh = best
        ax.scatter([bx], [bz], marker="*", s=220, c="gold", edgecolors="k", zorder=7, label="best")
        _arrow(ax, bx, bz, bh, "k")
    ax.set_xlim(-0.2, room.width + 0.2)
    ax.set_ylim(-0.2, room.depth + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title or f"{room.room_id} ({room.category.replace('_', ' ')})")
    return ax


def _arrow(ax, x, z, heading, color, length=0.3):
    h = np.radians(heading)
    ax.arrow(x, z, length * np.sin(h), length * np.cos(h), head_width=0.08, color=color, zorder=8,
             length_includes_head=True)


def draw_trajectory(ax, trajectory: np.ndarray, color="red"):
    """A path of viewpoints (T, 3): a line through the positions and a heading arrow per step."""
    ax.plot(trajectory[:, 0], trajectory[:, 1], "-", color=color, lw=2, zorder=6)
    ax.scatter(trajectory[:1, 0], trajectory[:1, 1], c=color, s=40, marker="o", zorder=7, label="start")
    for x, z, h in trajectory:
        _arrow(ax, x, z, h, color, length=0.18)


def colorize_segmentation(class_ids: np.ndarray) -> np.ndarray:
    """Class ids (..., H, W) -> uint8 colours (..., H, W, 3) with the policy's fixed palette."""
    return segmentation_palette()[class_ids]


def show_views(rgb, class_ids=None, titles=None, ncols=8, size=1.8):
    """A grid of first-person views; with ``class_ids`` each RGB is followed by its segmentation."""
    n = len(rgb)
    rows = int(np.ceil(n / ncols)) * (2 if class_ids is not None else 1)
    fig, axes = plt.subplots(rows, min(n, ncols), figsize=(size * min(n, ncols), size * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for i in range(n):
        r, c = divmod(i, ncols)
        r *= 2 if class_ids is not None else 1
        axes[r, c].imshow(rgb[i])
        if titles is not None:
            axes[r, c].set_title(titles[i], fontsize=7)
        if class_ids is not None:
            axes[r + 1, c].imshow(colorize_segmentation(class_ids[i]))
    fig.tight_layout()
    return fig


def heading_label(heading: float) -> str:
    names = ["+z", "+x+z", "+x", "+x-z", "-z", "-x-z", "-x", "-x+z"]
    return f"{int(heading)}° ({names[int(round(heading / ROTATION_STEP)) % 8]})"


def draw_matching(matching, ax=None, title=None):
    """The bipartite graph of a :class:`esd_lib.scoring.Matching`: object words on the left,
    caption nouns on the right, every edge's cosine R in grey, the chosen one-to-one matching
    in red with its weight."""
    ax = ax or plt.subplots(figsize=(5, 0.5 + 0.45 * max(len(matching.object_terms), len(matching.noun_terms), 1)))[1]
    n, m = len(matching.object_terms), len(matching.noun_terms)
    yo = np.linspace(1, 0, n) if n > 1 else np.array([0.5])
    yn = np.linspace(1, 0, m) if m > 1 else np.array([0.5])
    chosen = set(matching.pairs)
    for i in range(n):
        for j in range(m):
            r = float(matching.R[i, j])
            if (i, j) in chosen:
                ax.plot([0, 1], [yo[i], yn[j]], color="red", lw=1 + 3 * r, zorder=3)
                ax.text(0.5, (yo[i] + yn[j]) / 2, f"{r:.2f}", color="red", fontsize=8, ha="center",
                        va="bottom", zorder=4, bbox=dict(fc="white", ec="none", pad=0.5))
            elif r > 0:
                ax.plot([0, 1], [yo[i], yn[j]], color="0.8", lw=0.5 + r, zorder=1)
    for i, w in enumerate(matching.object_terms):
        ax.text(-0.03, yo[i], w, ha="right", va="center", fontsize=9)
    for j, w in enumerate(matching.noun_terms):
        ax.text(1.03, yn[j], w, ha="left", va="center", fontsize=9)
    ax.scatter(np.zeros(n), yo, c="#3a6ea5", zorder=5)
    ax.scatter(np.ones(m), yn, c="#d98c1f", zorder=5)
    ax.set_xlim(-0.6, 1.6)
    ax.set_ylim(-0.15, 1.15)
    ax.axis("off")
    ax.set_title(title or f"O(I) (detected) vs W(U(I)) (caption nouns): sim = {matching.similarity:.3f}", fontsize=9)
    return ax


def best_per_position(values: np.ndarray) -> np.ndarray:
    """(P * 8,) per-viewpoint values -> (P,) the best over the 8 headings of each position."""
    return np.asarray(values).reshape(-1, 8).max(axis=1)


def plot_score_curves(history: dict, keys, ax=None, xlabel="epoch", title=None):
    """Lines of ``history[k]`` for each key, e.g. train and val loss."""
    ax = ax or plt.subplots(figsize=(5, 3))[1]
    for k in keys:
        if history.get(k):
            ax.plot(np.arange(1, len(history[k]) + 1), history[k], marker="o", label=k)
    ax.set_xlabel(xlabel)
    ax.legend()
    if title:
        ax.set_title(title)
    return ax
