"""Pictures of the manual agent's state: PNG bytes for the app, the mini-map, one static figure.

* :func:`png_bytes`: an image as PNG, upscaled with nearest neighbour (a small render stays crisp).
* :func:`draw_map` / :func:`minimap_png`: the room from above. Every cell is coloured by the
  score of the viewpoint there *facing the agent's current heading*, as % of the room's best
  s_max, on a fixed 0..100 scale; with the path, the agent's pose and the best viewpoint, and a
  legend for them.
* :func:`segmentation_legend_html`: colour swatches and names of the classes in view.
* :func:`snapshot_figure`: agent view, human view, segmentation with its legend and the map in
  one matplotlib figure, for places where widgets do not render (a notebook shown on a code host).
"""
from __future__ import annotations

import html
import io

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.lines import Line2D
from matplotlib.transforms import offset_copy
from PIL import Image as PILImage
from PIL import ImageDraw

from esd_lib.app.plots import PATH_COLOUR, plot_room_map, segmentation_legend, wrap
from esd_lib.app.stepper import StepperModel

YOU_COLOUR = "#1f5fd6"  # the agent's current pose on the map


def png_bytes(image: np.ndarray, size: int | None = None) -> bytes:
    """PNG of a uint8 (H, W, 3) image, upscaled with nearest neighbour to ``size`` px (crisp pixels)."""
    img = PILImage.fromarray(np.ascontiguousarray(image))
    if size is not None and img.size != (size, size):
        img = img.resize((size, size), PILImage.NEAREST)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def with_regions(image: np.ndarray, regions, view_px: int, size: int) -> bytes:
    """PNG of ``image`` at ``size`` px with dense-captioning regions (boxes in pixels of a
    ``view_px`` view, phrase, confidence) outlined and labelled."""
    img = PILImage.fromarray(np.ascontiguousarray(image)).resize((size, size), PILImage.NEAREST)
    draw, scale = ImageDraw.Draw(img), size / view_px
    for box, text, conf in regions:
        x0, y0, x1, y1 = (float(b) * scale for b in box)
        draw.rectangle([x0, y0, x1 - 1, y1 - 1], outline=(255, 212, 0), width=2)
        label = f"{text} {conf:.2f}"
        top = max(y0 - 11, 0)
        draw.rectangle([x0, top, x0 + 6 * len(label), top + 10], fill=(255, 212, 0))
        draw.text((x0 + 1, top - 1), label, fill=(0, 0, 0))
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()


def map_title(model: StepperModel) -> str:
    """What the map's colours mean, in words: the score facing the current heading."""
    return f"cell colour: score facing {model.pose[2]:.0f}° (as you do), % of best"


def draw_map(model: StepperModel, ax, fontsize: int = 7, title: str | None = None) -> None:
    """The room from above on ``ax``: :meth:`StepperModel.heading_scores` per cell (0..100 %),
    the path so far, the agent ("you", blue arrow) and the best viewpoint (star), with a legend.
    ``title`` defaults to :func:`map_title`, what the colours mean."""
    world, room = model.world, model.world.room
    plot_room_map(room, ax=ax, values=model.heading_scores(), vmin=0, vmax=100,
                  trajectory=world.viewpoint(np.asarray(model.trajectory)), best=world.viewpoint(world.best),
                  label_objects=False, title=title or wrap(map_title(model), 36), colorbar_label="score / s_max (%)",
                  legend=False)
    x, z, h = model.pose
    ax.scatter([x], [z], s=70, c=YOU_COLOUR, edgecolors="white", zorder=9)
    ax.arrow(x, z, 0.35 * np.sin(np.radians(h)), 0.35 * np.cos(np.radians(h)), head_width=0.12,
             color=YOU_COLOUR, zorder=10, length_includes_head=True)
    handles = [Line2D([], [], marker="o", ls="", color=YOU_COLOUR, mec="white", label="you (arrow: heading)"),
               Line2D([], [], color=PATH_COLOUR, lw=2, marker=">", label="path"),
               Line2D([], [], marker="o", ls="", color=PATH_COLOUR, mec="k", label="start"),
               Line2D([], [], marker="*", ls="", color="gold", mec="k", ms=10, label="best (s_max)")]
    # below the x-axis label, at a distance in points: the same gap for flat and tall rooms
    below = offset_copy(ax.transAxes, fig=ax.figure, y=-(2.8 * fontsize + 4), units="points")
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0), bbox_transform=below, ncol=2,
              frameon=False, fontsize=fontsize)
    ax.title.set_fontsize(fontsize + 1)
    ax.tick_params(labelsize=fontsize - 1)
    ax.xaxis.label.set_fontsize(fontsize)
    ax.yaxis.label.set_fontsize(fontsize)
    ax.figure.axes[-1].tick_params(labelsize=fontsize - 1)  # the colour bar plot_room_map added
    ax.figure.axes[-1].yaxis.label.set_fontsize(fontsize)


def minimap_png(model: StepperModel, width_in: float = 3.6, dpi: int = 100, title: str | None = None,
                max_height_in: float | None = None) -> bytes:
    """PNG of :func:`draw_map` (about 0.1 s), cropped to what is drawn so the legend is never cut;
    at most ``max_height_in`` inches tall (a deep room is then drawn narrower)."""
    room = model.world.room
    # the colour bar takes about a fifth of the width; the rest keeps the room's aspect ratio
    height = 0.8 * width_in * room.depth / room.width + 0.5
    fig, ax = plt.subplots(figsize=(width_in, height if max_height_in is None else min(height, max_height_in)))
    try:
        draw_map(model, ax, title=title)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.05)
        return buf.getvalue()
    finally:
        plt.close(fig)  # never left for the notebook's inline backend to show


def segmentation_legend_html(classes, min_share: float = 0.005) -> str:
    """HTML swatches for :meth:`StepperModel.classes_in_view`: colour, class name, share of the view."""
    items = [f"<span class='esd-legend-item' style='white-space:nowrap;margin-right:8px'>"
             f"<span style='display:inline-block;width:11px;height:11px;border:1px solid #555;"
             f"vertical-align:middle;background:rgb{tuple(colour)}'></span> {html.escape(name)} {share:.0%}</span>"
             for name, colour, share in classes if share >= min_share]
    return "<div style='font-size:12px;line-height:1.5'>" + " ".join(items) + "</div>"


def snapshot_figure(model: StepperModel, human_px: int = 256):
    """One figure of the app's state: the agent's view (the render, before the policy resizes it),
    the human view, the segmentation with a legend of the classes in view, and the map; the
    caption and score in the title. The figure is returned open (a notebook shows it as a plain image)."""
    # 2 x 2 in 8.5 inches: a notebook column shows it at its size, so 8 pt text stays 8 pt
    fig, axes = plt.subplots(2, 2, figsize=(8.5, 8.6))
    axes = axes.reshape(-1)
    v = model.viewpoint
    rgb = model.rgb()
    seen_px = f"; the policy reads {model.policy.config.image_size} px" if model.policy is not None else ""
    panels = [(rgb, f"agent view ({rgb.shape[0]} px render{seen_px})"),
              (model.human_view(human_px), f"human view ({human_px} px render)"),
              (model.segmentation(), "segmentation (the policy's Segm. input)")]
    for ax, (image, title) in zip(axes, panels):
        ax.imshow(image, interpolation="nearest")
        ax.set_title(wrap(title, 30), fontsize=9)
        ax.axis("off")
    axes[2].legend(handles=segmentation_legend(model.world.segmentation[v]), loc="upper center", fontsize=8,
                   bbox_to_anchor=(0.5, -0.01), ncol=3, frameon=False, handlelength=1.2, columnspacing=0.8)
    draw_map(model, axes[3], fontsize=8)
    t = model.score_terms()
    state = "stopped" if model.terminated else "out of steps" if model.truncated else "running"
    fig.suptitle(wrap(f"{model.room_id}, viewpoint {v}, step {model.steps} ({state}): \"{model.caption()}\" "
                      f"score {t['score']:.3f} = {t['percent']:.0f}% of s_max {t['s_max']:.3f}", 90), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))  # keep the panel titles below the figure's title
    return fig  # a notebook's inline backend saves with bbox_inches="tight": the legends below stay in
