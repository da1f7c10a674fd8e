"""What a view shows, as a person would name it: the salient objects, their colours, the surfaces.

renders -> **view contents** -> reference captions (:mod:`esd_lib.annotations.references`). Computed
from the renderer's instance segmentation (:func:`esd_lib.renders.stats.view_stats`) and, for
colour names, the RGB image.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass, field

import numpy as np

from esd_lib.renders.stats import view_stats
from esd_lib.sim import CLASS_ID, CLASS_NAMES

#: Surfaces whose share of the image :func:`view_contents` reports.
SURFACES = ("Wall", "Floor", "Ceiling", "Window", "Door")

#: Classes whose colour is worth saying ("a blue couch"); others ("a black tv") are left plain.
COLOURED = frozenset({"Sofa", "ArmChair", "Chair", "Bed", "Ottoman", "Fridge", "Cabinet",
                      "Dresser", "Towel", "Pillow", "Wall", "Door", "Floor", "Bathtub",
                      "Stool", "GarbageCan", "Vase", "Toaster", "Kettle", "Bowl"})

MIN_INSTANCE_FRACTION = 0.004  # an instance smaller than this (~16 px at 64x64) is not counted
MIN_OBJECT_FRACTION = 0.012  # a class covering less of the image is not named


@dataclass
class ViewObject:
    """One named class in a view (all its counted instances together)."""

    class_name: str
    """AI2-THOR type name."""
    pixel_fraction: float
    """Share of the image its instances cover."""
    bbox: tuple[float, float, float, float]
    """(x0, y0, x1, y1) pixels, x = column: the union of its instances' boxes."""
    count: int = 1
    """Instances of at least MIN_INSTANCE_FRACTION."""
    salience: float = 0.0
    """Pixel fraction weighted by closeness to the image centre: the sort key."""
    colour: str | None = None
    """Colour name of its pixels when rgb was given and the class is in COLOURED."""


@dataclass
class ViewContents:
    """What a view shows: objects by salience and the shares of the room's surfaces."""

    objects: list[ViewObject]
    """Non-structural classes covering at least MIN_OBJECT_FRACTION, most salient first."""
    surfaces: dict[str, float] = field(default_factory=dict)
    """Share of the image of each of SURFACES."""
    surface_colours: dict[str, str] = field(default_factory=dict)
    """Colour names of the wall and floor when rgb was given."""

    @property
    def object_fraction(self) -> float:
        """Share of the image covered by the named objects."""
        return sum(o.pixel_fraction for o in self.objects)


# ----------------------------------------------------------------------------- colours
#: The renderer's lighting dims albedo to about 0.55-0.6 of it (ambient + Lambert, distance
#: falloff); a person names the surface's colour, not its shading, so colours are brightened back.
EXPOSURE = 1.75


def colour_name(rgb) -> str:
    """A basic colour word for a rendered mean sRGB colour (3,) in 0..255 (see EXPOSURE)."""
    r, g, b = (min(float(c) * EXPOSURE / 255.0, 1.0) for c in rgb)
    h, s, v = colorsys.rgb_to_hsv(r, g, b)
    hue = h * 360.0
    if v < 0.25:
        return "black"
    if s < 0.2:
        return "white" if v > 0.6 else "gray"
    if hue < 15 or hue >= 340:
        if s > 0.45:
            return "red" if v > 0.4 else "brown"
        return "pink" if v > 0.55 else "brown"
    if hue < 45:  # orange hues: wood reads as brown, pale ones as beige
        return "beige" if s < 0.35 and v > 0.75 else "brown"
    if hue < 70:
        return "yellow" if v > 0.6 and s > 0.4 else "brown"
    if hue < 165:
        return "green"
    if hue < 260:
        return "blue"
    return "purple" if v < 0.6 or s > 0.5 else "pink"


# ----------------------------------------------------------------------------- contents
def _mean_colour(sums: np.ndarray) -> str | None:
    """Colour name of (r, g, b, count) sums (4,); None when no pixel was sampled."""
    return colour_name(sums[:3] / sums[3]) if sums[3] > 0 else None


def _contents_from_stats(pixels, boxes, instance_class, size, surface_pixels,
                         colour_sums=None, surface_sums=None) -> ViewContents:
    """ViewContents of one view from per-instance pixels (I,), boxes (I, 4) and sums."""
    total = float(size * size)
    frac = pixels / total
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2.0 - size / 2.0
    # centrality in [0.5, 1]: an object at the frame's centre counts double one in a corner
    dist = np.hypot(centre[:, 0], centre[:, 1]) / (size / np.sqrt(2.0))
    salience = frac * (1.0 - 0.5 * np.clip(dist, 0.0, 1.0))
    by_class: dict[int, list[int]] = {}
    for i in np.flatnonzero(frac >= MIN_INSTANCE_FRACTION):
        by_class.setdefault(int(instance_class[i]), []).append(int(i))
    objects = []
    for cls, members in by_class.items():
        f = float(frac[members].sum())
        if f < MIN_OBJECT_FRACTION:
            continue
        box = boxes[members]
        bbox = (float(box[:, 0].min()), float(box[:, 1].min()),
                float(box[:, 2].max()), float(box[:, 3].max()))
        name = CLASS_NAMES[cls]
        colour = None
        if colour_sums is not None and name in COLOURED:
            colour = _mean_colour(colour_sums[members].sum(0))
        objects.append(ViewObject(name, f, bbox, len(members), float(salience[members].sum()),
                                  colour))
    objects.sort(key=lambda o: (-o.salience, o.class_name))
    surfaces = {n: float(surface_pixels[CLASS_ID[n]]) / total for n in SURFACES}
    colours = {}
    if surface_sums is not None:
        for n in ("Wall", "Floor"):
            colour = _mean_colour(surface_sums[CLASS_ID[n]])
            if colour:
                colours[n] = colour
    return ViewContents(objects, surfaces, colours)


def _colour_sums(keys: np.ndarray, rgb: np.ndarray, slots: int) -> np.ndarray:
    """(slots, 4) sums of r, g, b and pixel counts per key; keys (N,), rgb (N, 3)."""
    cols = [np.bincount(keys, rgb[:, c], slots) for c in range(3)]
    return np.stack(cols + [np.bincount(keys, minlength=slots).astype(np.float64)], 1)


def batch_contents(class_ids, instance_ids, instance_class, rgb=None,
                    chunk: int = 256) -> list[ViewContents]:
    """ViewContents of every view: class_ids, instance_ids (V, S, S), rgb (V, S, S, 3) or None."""
    instance_class = np.asarray(instance_class)
    num_i, size = len(instance_class), np.shape(class_ids)[-1]
    out = []
    for start in range(0, len(class_ids), chunk):
        cls = np.asarray(class_ids[start:start + chunk]).astype(np.int64)
        inst = np.asarray(instance_ids[start:start + chunk]).astype(np.int64)
        n = len(cls)
        pixels, boxes = view_stats(cls, inst, num_i)  # skips structural pixels, as objects need
        view = np.arange(n)[:, None, None]
        surf = np.bincount((view * 256 + cls).ravel(), minlength=n * 256).reshape(n, 256)
        obj_sums = surf_sums = [None] * n
        if rgb is not None:
            # a mean colour needs no full resolution: every other row and column is plenty
            sub = np.asarray(rgb[start:start + chunk])[:, ::2, ::2]
            sub = sub.reshape(-1, 3).astype(np.float64)
            sub_view = view[:, :, :1]
            obj_sums = _colour_sums((sub_view * num_i + inst[:, ::2, ::2]).ravel(), sub,
                                    n * num_i).reshape(n, num_i, 4)
            surf_sums = _colour_sums((sub_view * 256 + cls[:, ::2, ::2]).ravel(), sub,
                                     n * 256).reshape(n, 256, 4)
        out += [_contents_from_stats(pixels[v], boxes[v], instance_class, size, surf[v],
                                     obj_sums[v], surf_sums[v]) for v in range(n)]
    return out


def view_contents(class_ids, instance_ids, instance_class, rgb=None) -> ViewContents:
    """What one view shows.

    Args:
        class_ids, instance_ids: (S, S) segmentation of the view.
        instance_class: (I,) class id of each instance id.
        rgb: optional (S, S, 3) uint8 image; gives colour names.
    """
    return batch_contents(np.asarray(class_ids)[None], np.asarray(instance_ids)[None],
                           np.asarray(instance_class),
                           None if rgb is None else np.asarray(rgb)[None])[0]
