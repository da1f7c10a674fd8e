"""The exercises of notebook 00, the environment: each a judge registered with its hints."""
from __future__ import annotations

import numpy as np

from esd_lib.app.exercises_registry import as_names, exercise
from esd_lib.perception.segmentation import confusion_matrix, metrics_from_confusion
from esd_lib.sim import CLASS_NAMES, Camera, load_room, render


@exercise("00.1", "the number of viewpoints of a larger living room (FloorPlan220)",
          "load_room(room_id).reachable_positions() are the grid points; every one has 8 headings")
def _00_1(answer, room_id="FloorPlan220"):
    room = load_room(room_id)
    p, v = len(room.reachable_positions()), len(room.all_viewpoints())
    if int(answer) == v:
        return True, (f"{room_id} ({room.width:.2f} x {room.depth:.2f} m) has {p} reachable points, "
                      f"8 x {p} = {v} viewpoints")
    if int(answer) == p:
        return False, f"{answer} is the number of reachable points; how many headings does each have?"
    return False, f"{answer} is not the number of viewpoints of {room_id}"


def visible_classes(class_ids) -> set[str]:
    """Names of the classes with at least one pixel in any of the class maps."""
    return {CLASS_NAMES[c] for c in np.unique(np.asarray(class_ids))}


@exercise("00.2", "the classes seen with the 90° camera but not with a 60° one, from the same viewpoints",
          "render(room, viewpoints, size=64, camera=Camera(fov_deg=60)) (esd_lib.sim.Camera); compare the class maps")
def _00_2(answer, room, viewpoints, size=64):
    wide = visible_classes(render(room, viewpoints, size=size, camera=Camera(fov_deg=90))["class_ids"])
    narrow = visible_classes(render(room, viewpoints, size=size, camera=Camera(fov_deg=60))["class_ids"])
    lost = wide - narrow
    mine = as_names(answer, '{"Painting"}')
    if mine == lost:
        return True, (f"at 60° {room.room_id}'s views lose {', '.join(sorted(lost)) or 'nothing'}; "
                      f"{len(narrow)} of {len(wide)} classes stay in view")
    return False, f"missing {sorted(lost - mine)}, not lost {sorted(mine - lost)}"


@exercise("00.3", "per-class IoU of the segmenter written out (pred, exact) -> {class name: IoU}",
          "IoU = TP / (TP + FP + FN) per class present in the exact map; pixels whose exact class is Void "
          "(id 0) count nowhere")
def _00_3(answer, predicted, exact):
    kit = metrics_from_confusion(confusion_matrix(predicted, exact))["per_class_IoU"]
    mine = {str(k): float(v) for k, v in dict(answer(predicted, exact)).items()}
    if set(mine) != set(kit):
        return False, f"classes differ: missing {sorted(set(kit) - set(mine))}, extra {sorted(set(mine) - set(kit))}"
    bad = [k for k in kit if abs(mine[k] - kit[k]) > 1e-6]
    if bad:
        return False, f"IoU differs from esd_lib.perception.segmentation for {bad[:5]}"
    worst = min(kit, key=kit.get)
    return True, f"same as the library for all {len(kit)} classes; the hardest here is {worst} ({kit[worst]:.2f})"
