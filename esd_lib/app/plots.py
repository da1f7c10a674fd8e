"""Pictures for the notebooks: one figure style, room maps, first-person views, trajectories.

Maps are drawn in world metres with x to the right and z up, as a floor plan seen from above.
One style for the series (:func:`use_style`): ticks and legends at 8 pt or more, one colour per
method (:func:`esd_lib.evaluation.methods.method_colour`), captions wrapped (:func:`wrap`), never cut.
"""
from __future__ import annotations

import textwrap

import matplotlib as mpl
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import offset_copy

from esd_lib.sim import CLASS_ID, CLASS_NAMES, STRUCTURAL, Room, segmentation_palette

_SHELL = {CLASS_ID["Floor"], CLASS_ID["Ceiling"], CLASS_ID["Wall"]}

#: Colours of the parts of a trajectory.
PATH_COLOUR, HEADING_COLOUR, TARGET_COLOUR = "#d62728", "#1f1f1f", "#ff7f0e"

#: Line styles and markers of :func:`run_styles`: runs stay apart in grey-scale prints and where hues are close.
LINE_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)), (0, (1, 1)), (0, (3, 1, 1, 1)))
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def use_style() -> None:
    """The series' figure style: readable fonts (ticks and legends 8 pt or more), light grids."""
    mpl.rcParams.update({"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 9, "xtick.labelsize": 8,
                         "ytick.labelsize": 8, "legend.fontsize": 8, "figure.dpi": 100, "axes.grid": False,
                         "savefig.bbox": "tight"})


def run_styles(names, colours=None) -> dict:
    """``{name: {"color", "ls", "marker"}}`` with a different colour, line style and marker for each
    run, in the order given: ``colours[name]`` (e.g. the method's colour) where it is not taken
    yet, else the next unused colour of matplotlib's tab10. Pass the result as ``**style``."""
    colours = colours or {}
    palette = [mpl.colors.to_hex(c) for c in plt.get_cmap("tab10").colors]
    used, out = set(), {}
    for i, name in enumerate(dict.fromkeys(names)):
        c = colours.get(name)
        if c is None or c in used:
            c = next((p for p in palette if p not in used), palette[i % len(palette)])
        used.add(c)
        out[name] = {"color": c, "ls": LINE_STYLES[i % len(LINE_STYLES)], "marker": MARKERS[i % len(MARKERS)]}
    return out


def clipped_scale(values, step: float = 0.05, percentile: float = 2.0) -> tuple[float, float]:
    """``(vmin, vmax)``: a colour scale clipped to the data, from its ``percentile``-th percentile
    rounded down to ``step`` to its maximum rounded up. When most values crowd near the top (a
    room's best headings nearly all reach s_max), [0, 1] paints everything one colour; this scale
    spends the colours where the data are. Values below vmin take the lowest colour: draw the
    colour bar with ``extend="min"``."""
    v = np.concatenate([np.ravel(x) for x in values]) if isinstance(values, (list, tuple)) else np.ravel(values)
    lo = np.floor(np.percentile(v, percentile) / step) * step
    hi = np.ceil(v.max() / step) * step
    return float(lo), float(max(hi, lo + step))


def wrap(text: str, width: int = 28) -> str:
    """``text`` wrapped onto lines of about ``width`` characters, words kept whole (titles are never cut)."""
    return "\n".join(textwrap.wrap(str(text), width, break_long_words=False)) or " "


# --------------------------------------------------------------------------- room maps
def plot_room_map(room: Room, ax=None, values=None, cmap="viridis", vmin=None, vmax=None, trajectory=None,
                  targets=None, best=None, target=None, label_objects=True, title=None, colorbar_label=None,
                  legend=True, extend="neither"):
    """Floor plan of ``room``: furniture footprints, reachable grid points, optional overlays.

    Args:
        values: optional (P,) number per reachable position, drawn as coloured grid cells on the
            colour scale [vmin, vmax] (give both to compare panels; :func:`clipped_scale` fits
            them to the data), with a colour bar labelled ``colorbar_label`` (``extend="min"``
            marks values below vmin).
        trajectory: optional (T, 3) viewpoints (x, z, heading): see :func:`draw_trajectory`.
        targets: optional (M, 2) positions to ring (e.g. the target band).
        best: optional viewpoint (x, z, heading) drawn as a star with its heading.
        target: optional viewpoint a demonstration walks to, drawn as a ringed cross.
        label_objects: name each piece of furniture, skipping names that would overlap.
    """
    ax = ax or plt.subplots(figsize=(5, 5 * room.depth / room.width))[1]
    ax.add_patch(Rectangle((0, 0), room.width, room.depth, fc="#f4f1ea", ec="#444", lw=2))
    for k in np.argsort(room.boxes[:, 1, 1]):  # low parts first, so table tops cover their legs
        if int(room.box_class[k]) in _SHELL:
            continue
        (x0, _, z0), (x1, _, z1) = room.boxes[k]
        ax.add_patch(Rectangle((x0, z0), x1 - x0, z1 - z0, fc=room.box_color[k], ec="none", alpha=0.9))
    pos = room.reachable_positions()
    if values is None:
        ax.scatter(pos[:, 0], pos[:, 1], s=4, c="#3a6ea5", zorder=3)
    else:
        sc = ax.scatter(pos[:, 0], pos[:, 1], s=28, c=values, cmap=cmap, vmin=vmin, vmax=vmax, marker="s", zorder=3)
        plt.colorbar(sc, ax=ax, fraction=0.046, pad=0.02, label=colorbar_label, extend=extend)
    if label_objects:
        _label_furniture(ax, room)
    handles = []
    if targets is not None and len(targets):
        t = np.asarray(targets)
        ax.scatter(t[:, 0], t[:, 1], s=60, facecolors="none", edgecolors=TARGET_COLOUR, lw=1.5, zorder=5)
        handles.append(Line2D([], [], marker="o", ls="", mfc="none", mec=TARGET_COLOUR, label="target band"))
    if trajectory is not None and len(trajectory):
        handles += draw_trajectory(ax, np.asarray(trajectory))
    if target is not None:
        ax.scatter([target[0]], [target[1]], marker="X", s=120, c=TARGET_COLOUR, edgecolors="k", zorder=9)
        _arrow(ax, target[0], target[1], target[2], TARGET_COLOUR, 0.3)
        handles.append(Line2D([], [], marker="X", ls="", color=TARGET_COLOUR, mec="k", label="its target"))
    if best is not None:
        ax.scatter([best[0]], [best[1]], marker="*", s=220, c="gold", edgecolors="k", zorder=7)
        _arrow(ax, best[0], best[1], best[2], "k")
        handles.append(Line2D([], [], marker="*", ls="", color="gold", mec="k", ms=12, label="best viewpoint"))
    if legend and handles:
        # below the x-axis label at a distance in points: the same gap for flat and tall rooms
        below = offset_copy(ax.transAxes, fig=ax.figure, y=-34, units="points")
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0, 0), bbox_transform=below, ncol=3,
                  frameon=False)
    ax.set_xlim(-0.2, room.width + 0.2)
    ax.set_ylim(-0.2, room.depth + 0.2)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(title or f"{room.room_id} ({room.category.replace('_', ' ')})")
    return ax


def map_grid(rooms, ncols: int = 2, width: float = 8.5, extra_h: float = 1.3):
    """``(fig, axes)`` for floor plans of ``rooms``, ``ncols`` a row in a figure ``width`` inches
    wide (8.5: a notebook column at 100 dpi, so 8-pt text stays 8 pt), each row as tall as its
    flattest-to-tallest room needs plus ``extra_h`` inches for the title, axis labels and a legend;
    the unused panels are switched off. ``axes`` is flat, one per room."""
    n = max(1, len(rooms))
    nrows = -(-n // ncols)
    map_w = width / ncols - 1.4  # less the colour bar and the z label
    aspect = max((r.depth + 0.4) / (r.width + 0.4) for r in rooms) if len(rooms) else 1.0
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, nrows * (map_w * aspect + extra_h)), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    return fig, axes.flat[:n]


def _label_furniture(ax, room: Room, fontsize: int = 8) -> None:
    """Class names at the furniture's centres, biggest first, leaving out any that would overlap."""
    placed = []  # (x0, z0, x1, z1) of the labels drawn so far, in metres
    # metres per inch of this map (equal aspect: the tighter side decides), to size the labels in metres
    fig_w, fig_h = ax.figure.get_size_inches()
    box = ax.get_position()
    per_inch = max((room.width + 0.4) / (box.width * fig_w), (room.depth + 0.4) / (box.height * fig_h))
    char_w, line_h = 0.6 * fontsize / 72 * per_inch, 1.5 * fontsize / 72 * per_inch
    items = []
    for inst, cls in enumerate(room.instance_class):
        b = room.boxes[room.box_instance == inst]
        if int(cls) in STRUCTURAL or not len(b):
            continue
        lo, hi = b[:, 0].min(0), b[:, 1].max(0)
        items.append(((hi[0] - lo[0]) * (hi[2] - lo[2]), (lo[0] + hi[0]) / 2, (lo[2] + hi[2]) / 2, CLASS_NAMES[cls]))
    for _, x, z, name in sorted(items, reverse=True):
        half = len(name) * char_w / 2
        box = (x - half, z - line_h / 2, x + half, z + line_h / 2)
        if any(box[0] < p[2] and p[0] < box[2] and box[1] < p[3] and p[1] < box[3] for p in placed):
            continue
        placed.append(box)
        ax.text(x, z, name, fontsize=fontsize, ha="center", va="center", zorder=4, color="#222",
                bbox=dict(fc="white", ec="none", alpha=0.6, pad=0.2))


def _arrow(ax, x, z, heading, color, length=0.3, width=0.08, zorder=8):
    h = np.radians(heading)
    ax.arrow(x, z, length * np.sin(h), length * np.cos(h), head_width=width, color=color, zorder=zorder,
             length_includes_head=True)


def draw_trajectory(ax, trajectory: np.ndarray, color=PATH_COLOUR, label="path") -> list:
    """A path of viewpoints (T, 3) (x, z, heading): arrows along the motion between positions, a
    short dark tick for the heading at every viewpoint, a circle at the start and a square at
    the end. Returns legend handles."""
    xz = trajectory[:, :2]
    for (x0, z0), (x1, z1) in zip(xz[:-1], xz[1:]):
        if (x0, z0) != (x1, z1):
            ax.annotate("", (x1, z1), (x0, z0), zorder=6,
                        arrowprops=dict(arrowstyle="-|>", color=color, lw=2, shrinkA=0, shrinkB=0))
    for x, z, h in trajectory:
        _arrow(ax, x, z, h, HEADING_COLOUR, length=0.14, width=0.05, zorder=7)
    ax.scatter(xz[:1, 0], xz[:1, 1], c=color, s=60, marker="o", edgecolors="k", zorder=9)
    # a hollow, larger square: an episode that stops where it started shows both markers
    ax.scatter(xz[-1:, 0], xz[-1:, 1], facecolors="none", s=150, marker="s", edgecolors=color, lw=2, zorder=10)
    return [Line2D([], [], color=color, lw=2, marker=">", label=f"{label} (motion)"),
            Line2D([], [], color=HEADING_COLOUR, lw=1, label="heading"),
            Line2D([], [], marker="o", ls="", color=color, mec="k", label="start"),
            Line2D([], [], marker="s", ls="", mfc="none", mec=color, mew=2, ms=9, label="end")]


def best_per_position(values: np.ndarray) -> np.ndarray:
    """(P * 8,) per-viewpoint values -> (P,) the best over the 8 headings of each position."""
    return np.asarray(values).reshape(-1, 8).max(axis=1)


# --------------------------------------------------------------------------- first-person views
def colorize_segmentation(class_ids: np.ndarray) -> np.ndarray:
    """Class ids (..., H, W) -> uint8 colours (..., H, W, 3) with the policy's fixed palette."""
    return segmentation_palette()[class_ids]


def segmentation_legend(class_ids, ax=None, ncol: int = 4, min_pixels: int = 1):
    """Legend patches for the classes present in ``class_ids`` (any shape), with their palette
    colours; drawn on ``ax`` (below it) when given. Returns the handles."""
    ids, counts = np.unique(np.asarray(class_ids), return_counts=True)
    palette = segmentation_palette() / 255.0
    handles = [Patch(fc=palette[i], ec="k", lw=0.3, label=CLASS_NAMES[i])
               for i, n in sorted(zip(ids, counts), key=lambda t: -t[1]) if n >= min_pixels]
    if ax is not None:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=ncol, frameon=False)
    return handles


def show_views(rgb, class_ids=None, titles=None, ncols=8, size=1.8, wrap_at=24, legend=False):
    """A grid of first-person views; with ``class_ids`` each RGB is followed by its segmentation
    (and, with ``legend``, one class legend for all of them, in a strip of its own below the
    views). Titles are wrapped, not cut."""
    n = len(rgb)
    cols = min(n, ncols)
    rows = int(np.ceil(n / ncols)) * (2 if class_ids is not None else 1)
    lines = max((wrap(t, wrap_at).count("\n") + 1 for t in titles), default=0) if titles is not None else 0
    handles = segmentation_legend(np.asarray(class_ids)) if legend and class_ids is not None else []
    legend_cols = max(1, min(len(handles), int(size * cols / 1.3)))  # about 1.3 in per 8-pt class name
    legend_h = (0.2 * -(-len(handles) // legend_cols) + 0.1) if handles else 0.0  # inches
    fig, axes = plt.subplots(rows, cols, figsize=(size * cols, (size + 0.16 * lines) * rows + legend_h),
                             squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for i in range(n):
        r, c = divmod(i, ncols)
        r *= 2 if class_ids is not None else 1
        axes[r, c].imshow(rgb[i], interpolation="nearest")
        if titles is not None:
            axes[r, c].set_title(wrap(titles[i], wrap_at), fontsize=8)
        if class_ids is not None:
            axes[r + 1, c].imshow(colorize_segmentation(class_ids[i]), interpolation="nearest")
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=legend_cols, frameon=False, bbox_to_anchor=(0.5, 0))
    fig.tight_layout(rect=(0, legend_h / fig.get_figheight(), 1, 1))  # the legend's strip stays clear of the views
    return fig


# --------------------------------------------------------------------------- the matching, curves
def draw_matching(matching, ax=None, title=None):
    """The bipartite graph of a :class:`esd_lib.scoring.matching.Matching`: object terms on the
    left, caption nouns on the right, every edge's cosine R in grey, the chosen one-to-one
    matching in red with its weight."""
    n, m = len(matching.object_terms), len(matching.noun_terms)
    ax = ax or plt.subplots(figsize=(5, 0.5 + 0.45 * max(n, m, 1)))[1]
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
    ax.set_title(title or f"O(I) (detected) vs W(U(I)) (caption nouns): sim = {matching.similarity:.3f}")
    return ax


def plot_score_curves(history: dict, keys, ax=None, xlabel="epoch", title=None, ylabel=None):
    """Lines of ``history[k]`` for each key against 1, 2, ... (whole units: integer ticks), e.g.
    train and val loss per epoch."""
    ax = ax or plt.subplots(figsize=(5, 3))[1]
    for k in keys:
        if history.get(k):
            ax.plot(np.arange(1, len(history[k]) + 1), history[k], marker="o", label=k)
    ax.xaxis.set_major_locator(mpl.ticker.MaxNLocator(integer=True))
    ax.set_xlabel(xlabel)
    if ylabel:
        ax.set_ylabel(ylabel)
    ax.legend()
    if title:
        ax.set_title(title)
    return ax


def draw_regions(ax, image: np.ndarray, regions, title: str | None = None, fontsize: int = 8, colour="#ffd400"):
    """Show uint8 (S, S, 3) ``image`` with dense-captioning regions drawn on it.

    ``regions``: (box (x0, y0, x1, y1) pixels, phrase, confidence) tuples (or Regions / TrueRegions,
    whose ``phrases[0]`` is used); each box is outlined and numbered at its top-left corner (a
    number moved aside where another sits), and the numbered "phrase (confidence)" lines are
    listed under the image: phrases of nearby boxes never cover each other or the view.
    """
    ax.imshow(image, interpolation="nearest")
    fig_w, _ = ax.figure.get_size_inches()
    px_per_inch = image.shape[1] / (ax.get_position().width * fig_w)
    tag = 1.5 * fontsize / 72 * px_per_inch  # a one- or two-digit number's box, in image pixels
    placed, lines = [], []
    for k, r in enumerate(regions, 1):
        box, text, conf = (r.box, r.phrases[0], None) if hasattr(r, "phrases") else tuple(r)
        x0, y0, x1, y1 = box
        ax.add_patch(Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False, lw=1.5, ec=colour))
        tx, ty = float(x0), float(y0)
        for _ in range(8):  # step right past the numbers already there, then down a row
            if not any(abs(tx - px) < tag and abs(ty - py) < tag for px, py in placed):
                break
            tx += tag
            if tx > image.shape[1] - tag:
                tx, ty = float(x0), ty + tag
        placed.append((tx, ty))
        ax.text(tx, ty, str(k), fontsize=fontsize, color="k", ha="left", va="top", zorder=5,
                bbox=dict(boxstyle="square,pad=0.1", fc=colour, ec="none", alpha=0.9))
        lines.append(f"{k} {text}" if conf is None else f"{k} {text} ({conf:.2f})")
    ax.set_xticks([])
    ax.set_yticks([])
    width = int(ax.get_position().width * fig_w * 72 / (0.55 * fontsize))  # characters across the image
    ax.set_xlabel("\n".join(wrap(line, width) for line in lines) or "(no regions)", fontsize=fontsize, loc="left")
    if title:
        ax.set_title(wrap(title, width), fontsize=fontsize + 1)
