"""Solutions of notebook 00's exercises (the environment)."""
import numpy as np

from esd_lib.sim import CLASS_NAMES, Camera, load_room, render


def ex_00_1(room_id="FloorPlan220"):
    """Viewpoints = reachable points x 8 headings."""
    return len(load_room(room_id).reachable_positions()) * 8


def ex_00_2(room, viewpoints, size=64):
    """Classes in some 90° view but in no 60° view of the same viewpoints."""
    def seen(fov):
        ids = render(room, viewpoints, size=size, camera=Camera(fov_deg=fov))["class_ids"]
        return {CLASS_NAMES[c] for c in np.unique(ids)}
    return seen(90) - seen(60)


def class_iou(predicted, exact):
    """{class name: TP / (TP + FP + FN)} over the classes present in ``exact``, Void pixels ignored."""
    predicted, exact = np.asarray(predicted).ravel(), np.asarray(exact).ravel()
    counted = exact != 0  # pixels whose true class is Void count nowhere
    predicted, exact = predicted[counted], exact[counted]
    out = {}
    for c in np.unique(exact):
        tp = np.sum((exact == c) & (predicted == c))
        union = np.sum((exact == c) | (predicted == c))
        out[CLASS_NAMES[c]] = float(tp / union)
    return out


def ex_00_3(predicted, exact):
    return class_iou
