# ---
# jupyter:
#   kernelspec:
#     display_name: Python (ESD kit)
#     language: python
#     name: esd-kit
# ---

# %% [markdown]
# # 00 · The environment: rooms, viewpoints, renders
#
# *Embodied Scene Description* (Tan et al.) puts an agent in an AI2-THOR room and lets it move on a
# grid and turn until the caption of what it sees is as good as it can be. This notebook is the
# first step of the kit's data flow:
#
# **room → viewpoints → renders** → descriptions and detections → scores → demonstrations → policy → episodes → metrics → table
#
# AI2-THOR cannot be downloaded here, so the kit ships procedural AI2-THOR-style rooms for all 120
# iTHOR ids (`FloorPlan1-30` kitchens, `201-230` living rooms, `301-330` bedrooms, `401-430`
# bathrooms) and renders them with its own batched torch ray caster. Conventions are AI2-THOR's:
# y is up, the agent stands at $(x, z)$, its heading $\phi$ is the rotation about y in degrees
# ($0$ faces $+z$, $90$ faces $+x$). The paper discretises a scene into grid points
# $\Delta_m = 0.25$ m apart and headings $\Delta_r = 45^\circ$ apart, so the set of viewpoints is
#
# $$\mathcal{S}_D = \{(x, z, \phi) : (x, z) \text{ reachable},\ \phi \in \{0, 45, \dots, 315\}\}.$$

# %% tags=["parameters"]
preset = "quick"          # "quick" or "paper": which rooms the cache holds
# settings changed for the whole run, each "key=value", e.g. ["score.lam=1", "il.epochs=4"]
overrides = []
run_dir = "runs/quick"    # where this run writes its outputs
tour_rooms = ["FloorPlan1", "FloorPlan201", "FloorPlan301", "FloorPlan401"]
image_size = 128          # render size for the pictures in this tour (the cache uses the preset's)

# %%
import time

import matplotlib.pyplot as plt
import numpy as np

from esd_lib.app.plots import (
    colorize_segmentation,
    plot_room_map,
    segmentation_legend,
    show_views,
    use_style,
)
from esd_lib.config import load_config
from esd_lib.evaluation.perception import segmentation_figures, write_perception
from esd_lib.perception.segmentation import load_predicted_classes
from esd_lib.pipeline import run_folder
from esd_lib.renders.views import build_views, load_views, views_file
from esd_lib.sim import CLASS_NAMES, STRUCTURAL, load_room, render

use_style()
config = load_config(preset, overrides)
run_dir = run_folder(run_dir)

# %% [markdown]
# ## Four rooms from above
#
# Each room is a set of axis-aligned boxes: the floor, four walls and the ceiling, things set into
# walls (windows with curtains, a door, paintings, mirrors), and furniture made of several parts (a
# chair is a seat, a back and four legs). Blue dots are the reachable grid points: where the agent,
# a disc of radius 0.2 m, fits without touching a wall or furniture, in one connected area as AI2-THOR's
# `GetReachablePositions` returns.

# %%
rooms = [load_room(r) for r in tour_rooms]
# two maps a row: the labels stay at 8 pt in a notebook column (about 850 px)
nrows = -(-len(rooms) // 2)
fig, axes = plt.subplots(nrows, 2, figsize=(8.5, 4.4 * nrows), squeeze=False)
for ax in axes.flat[len(rooms):]:
    ax.axis("off")
for ax, room in zip(axes.flat, rooms):
    plot_room_map(room, ax=ax)
fig.tight_layout()
for room in rooms:
    objects = sorted({CLASS_NAMES[c] for c in room.instance_class if c not in STRUCTURAL})
    print(f"{room.room_id:13s} {room.category:12s} {room.width:.2f} x {room.depth:.2f} m, "
          f"{len(room.boxes):3d} boxes, {len(room.reachable_positions()):3d} reachable points: "
          f"{', '.join(objects)}")

# %% [markdown]
# ## What the agent sees: all 8 headings from the middle of each room
#
# `render(room, viewpoints)` casts one ray per pixel from the camera at eye height (field of view
# 90° as AI2-THOR's default, looking slightly down) and returns RGB, class and instance
# segmentation and depth. Below each RGB image is its exact class segmentation, colourised with the
# fixed palette the policy reads as its three extra input channels (the legend names the classes).

# %%
centres = {}  # the 8 viewpoints of each room's middle position, for the exercises
for room in rooms:
    views = room.all_viewpoints()
    centre = np.array([room.width / 2, room.depth / 2])
    p = int(np.argmin(np.linalg.norm(room.reachable_positions() - centre, axis=1)))
    chosen = centres[room.room_id] = views[p * 8:(p + 1) * 8]
    frames = render(room, chosen, size=image_size)
    show_views(frames["rgb"], frames["class_ids"],
               [f"{room.room_id} {int(h)}°" for h in chosen[:, 2]], legend=True,
               ncols=4, size=2.1);  # 4 a row: 8.4 in, readable in a notebook column

# %% [markdown]
# ## Poor and rich viewpoints
#
# How much of a room's furniture a viewpoint shows varies a lot: some views face a wall or a corner,
# others a whole seating area. Here we count, for every viewpoint of a room, how many objects
# (non-structural instances) cover at least 1% of the image, and show the poorest and the richest.

# %%
room = rooms[1]
views = room.all_viewpoints()
frames = render(room, views, size=64)
inst = frames["instance_ids"].reshape(len(views), -1)
structural = np.isin(room.instance_class, list(STRUCTURAL))
counts = np.zeros(len(views), int)
for v in range(len(views)):
    ids, n = np.unique(inst[v], return_counts=True)
    counts[v] = int(((n >= 0.01 * inst.shape[1]) & ~structural[ids]).sum())
order = np.argsort(counts, kind="stable")
pick = np.concatenate([order[:4], order[-4:]])
show_views(frames["rgb"][pick], frames["class_ids"][pick], [f"{counts[i]} objects" for i in pick],
           legend=True, ncols=4, size=2.1);
plt.figure(figsize=(5, 3))
plt.hist(counts, bins=np.arange(counts.max() + 2) - 0.5)
plt.xlabel("objects covering >= 1% of the view")
plt.ylabel("viewpoints")
plt.title(room.room_id);
print(f"{len(views)} viewpoints of {room.room_id}: {(counts == 0).mean():.0%} see no object, "
      f"{(counts <= 1).mean():.0%} at most one, the median sees {np.median(counts):.0f} "
      f"and the richest {counts.max()}")
assert counts.max() > np.median(counts) + 2, "the richest views must stand out"

# %% [markdown]
# ## The viewpoint cache
#
# Every later notebook reads the renders of every viewpoint from a cache, one compressed `.npz`
# file per room under `cache/views/`, keyed by the room id, the generator and renderer versions, the
# render size and the camera. `build_views` renders the rooms that are missing, in parallel (a
# process pool by default; any `concurrent.futures.Executor` can be passed), and is resumable: a
# killed build keeps every room it finished.

# %%
spec = config.render
room_ids = config.all_rooms()
start = time.perf_counter()
files = build_views(room_ids, spec)  # room id -> ViewsFile (key, path, layout)
elapsed = time.perf_counter() - start
n_views = sum(len(load_room(r).all_viewpoints()) for r in room_ids)
size_mb = sum(views.path.stat().st_size for views in files.values()) / 2**20
print(f"preset {config.name}: {len(room_ids)} rooms, {n_views} viewpoints, {size_mb:.1f} MiB "
      f"on disk, {elapsed:.1f} s (0 s means everything was cached already)")
cached = load_views(room_ids[0], spec)
assert cached.rgb.shape == (len(cached), spec.size, spec.size, 3)

# %% [markdown]
# ## What the agent's Segm. input is: a learned segmentation
#
# The paper's policy reads a class segmentation *predicted* by a trained network (PSPNet), not the
# simulator's exact one. The kit's stand-in is a small PSPNet-style network (strided convolutions, a
# pyramid pooling module, a decoder with skip connections) trained on renders of the **train rooms
# only** (`tools/train_segmenter.py`, weights in `data/segmenter/`). Its predictions, cached per room
# and keyed by the weights, are what the policy and the manual agent see; the exact map stays
# available as the option `segmentation=oracle`. Below: val/test views, the prediction and the truth,
# and the segmenter's mean IoU and pixel accuracy over every viewpoint of this run's val/test rooms.

# %%
test_rooms = config.rooms("valtest")
seg = segmentation_figures(test_rooms, spec)
print(f"segmenter {seg['file']} ({seg['sha256']}): mIoU {seg['mIoU']:.3f}, "
      f"pixel accuracy {seg['pixel_accuracy']:.3f} "
      f"over {seg['num_pixels']:,} pixels of {len(test_rooms)} val/test rooms "
      f"({seg['num_classes']} classes present)")
worst = sorted(seg["per_class_IoU"].items(), key=lambda kv: kv[1])[:5]
print("hardest classes:", ", ".join(f"{name} {iou:.2f}" for name, iou in worst))
write_perception(run_dir, "segmentation", seg)
views = load_views(test_rooms[0], spec)
predicted = load_predicted_classes(views_file(test_rooms[0], spec))
pick = np.linspace(0, len(views) - 1, 6).astype(int)
handles = segmentation_legend(np.stack([predicted[pick], views.class_ids[pick]]))
legend_h = 0.2 * -(-len(handles) // 5) + 0.1  # inches for the legend's rows, below the views
fig, axes = plt.subplots(3, len(pick), figsize=(8.5, 4.6 + legend_h))
for j, v in enumerate(pick):
    for i, (img, name) in enumerate([(views.rgb[v], "RGB"),
                                     (colorize_segmentation(predicted[v]), "predicted"),
                                     (colorize_segmentation(views.class_ids[v]), "exact")]):
        axes[i, j].imshow(img, interpolation="nearest")
        axes[i, j].axis("off")
        axes[i, j].set_title(f"v{v} {name}", fontsize=8)
fig.legend(handles=handles, loc="lower center", ncol=5, frameon=False, bbox_to_anchor=(0.5, 0))
fig.tight_layout(rect=(0, legend_h / fig.get_figheight(), 1, 1))
assert seg["pixel_accuracy"] > 0.8, seg["pixel_accuracy"]

# %% [markdown]
# ## Takeaway
#
# A room is a grid of reachable positions times 8 headings; every viewpoint is rendered once and
# cached, with RGB, the exact class and instance maps and depth. What the policy will see as its
# segmentation channels is not the exact map but a learned network's prediction, with its errors,
# as in the paper.
#
# ## Exercises
#
# Each exercise ends in a code cell: put your answer in place of `None` and run it. The check
# computes the expected answer from the library and this run's data and prints **right** or
# **not yet**, with why and a hint (`hint("NN.k")` prints a nudge, more each call). Solutions:
# `notebooks/solutions/00_environment.py`.
#
# **1.** A larger living room: how many viewpoints does `"FloorPlan220"` have (add it to
# `tour_rooms` to see its map), and how does that compare with FloorPlan201's?

# %%
from esd_lib.app.exercises import check, hint  # noqa: F401 -- hint is for the student

answer = None  # an int: the number of viewpoints of FloorPlan220
check("00.1", answer, room_id="FloorPlan220")

# %% [markdown]
# **2.** A narrower camera: render the tour's centre views of the first room again with a 60° field
# of view (`render(room, views, size=image_size, camera=Camera(fov_deg=60))`, `Camera` from
# `esd_lib.sim`; the cache keeps the preset's camera, so nothing is rebuilt). Which classes seen at
# 90° drop out of these views?

# %%
answer = None  # a set of class names, e.g. {"Painting"}
check("00.2", answer, room=rooms[0], viewpoints=centres[rooms[0].room_id], size=image_size)

# %% [markdown]
# **3.** Write the segmenter's per-class IoU yourself from `predicted` and `views.class_ids` (the
# first val/test room above), as a function `class_iou(predicted, exact) -> {class name: IoU}`; the
# check compares it with `esd_lib.perception.segmentation`. Is the class with the lowest IoU one of the
# hardest classes printed above, and why might it be hard at 64 px?

# %%
answer = None  # a function class_iou(predicted, exact)
check("00.3", answer, predicted=predicted, exact=views.class_ids)
