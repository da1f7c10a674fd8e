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

from esd_lib.app.plots import plot_room_map, show_views
from esd_lib.config import load_config
from esd_lib.pipeline import run_folder
from esd_lib.renders.views import build_views, load_views
from esd_lib.sim import CLASS_NAMES, STRUCTURAL, load_room, render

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
fig, axes = plt.subplots(1, len(rooms), figsize=(5 * len(rooms), 5))
for ax, room in zip(np.atleast_1d(axes), rooms):
    plot_room_map(room, ax=ax)
fig.tight_layout()
for room in rooms:
    objects = sorted({CLASS_NAMES[c] for c in room.instance_class if c not in STRUCTURAL})
    print(f"{room.room_id:13s} {room.category:12s} {room.width:.2f} x {room.depth:.2f} m, "
          f"{len(room.boxes):3d} boxes, {len(room.reachable_positions()):3d} reachable points: {', '.join(objects)}")

# %% [markdown]
# ## What the agent sees: all 8 headings from the middle of each room
#
# `render(room, viewpoints)` casts one ray per pixel from the camera at eye height (field of view
# 90° as AI2-THOR's default, looking slightly down) and returns RGB, class and instance
# segmentation and depth. Below each RGB image is its class segmentation, colourised with the
# fixed palette the policy reads as its three extra input channels.

# %%
for room in rooms:
    views = room.all_viewpoints()
    centre = np.array([room.width / 2, room.depth / 2])
    p = int(np.argmin(np.linalg.norm(room.reachable_positions() - centre, axis=1)))
    chosen = views[p * 8:(p + 1) * 8]
    frames = render(room, chosen, size=image_size)
    show_views(frames["rgb"], frames["class_ids"], [f"{room.room_id} {int(h)}°" for h in chosen[:, 2]]);

# %% [markdown]
# ## A wall versus the room centre
#
# Most viewpoints of a room look at little: a wall, a corner, a door. A few see a rich scene. That
# imbalance is what makes the embodied task worth solving. Here we count, for every viewpoint of a
# room, how many objects (non-structural instances) cover at least 1% of the image, and show the
# poorest and the richest views.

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
show_views(frames["rgb"][pick], frames["class_ids"][pick], [f"{counts[i]} objects" for i in pick]);
plt.figure(figsize=(5, 3))
plt.hist(counts, bins=np.arange(counts.max() + 2) - 0.5)
plt.xlabel("objects covering >= 1% of the view")
plt.ylabel("viewpoints")
plt.title(room.room_id);
share_poor = float((counts <= 1).mean())
print(f"{len(views)} viewpoints; {(counts == 0).mean():.0%} see no object at all, {share_poor:.0%} at most one; "
      f"the richest sees {counts.max()}")
assert counts.max() >= 4 and share_poor > 0.1, "rooms should mix bare walls and rich views"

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
paths = build_views(room_ids, spec)
elapsed = time.perf_counter() - start
n_views = sum(len(load_room(r).all_viewpoints()) for r in room_ids)
size_mb = sum(p.stat().st_size for p in paths.values()) / 2**20
print(f"preset {config.name}: {len(room_ids)} rooms, {n_views} viewpoints, {size_mb:.1f} MiB on disk, "
      f"{elapsed:.1f} s (0 s means everything was cached already)")
cached = load_views(room_ids[0], spec)
assert cached.rgb.shape == (len(cached), spec.size, spec.size, 3)
