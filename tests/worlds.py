"""Test helpers: a stand-in describer, hand-built rooms and worlds that need no captioner."""
import signal

import numpy as np

from esd_lib.agent.navigation import transition_table
from esd_lib.agent.world import RoomWorld, default_bow_vocabulary
from esd_lib.config import RenderSpec
from esd_lib.describers.interface import Description
from esd_lib.lexicon import label_words
from esd_lib.scoring.scored_views import RoomScores
from esd_lib.sim import CLASS_ID, CLASS_NAMES, NUM_CLASSES, STRUCTURAL, Room, load_room, render, room_category

SPEC16 = RenderSpec(size=16)


def class_words(class_id: int) -> str:
    """"DiningTable" -> "dining table"."""
    return " ".join(label_words(CLASS_NAMES[class_id], singular=False))


def stand_in_world(room_id: str, size: int = 16) -> RoomWorld:
    """A :class:`RoomWorld` scored without a captioner, at ``size`` px (no cache files).

    The "caption" names the object classes covering at least 2% of the view, and the score is
    their count / 8 plus half the fraction of object pixels: an object-richness score that the
    images really show, so a policy can learn it. Not the paper's score.
    """
    room = load_room(room_id)
    views = render(room, room.all_viewpoints(), size=size)
    cls = views["class_ids"].astype(np.int64)
    counts = np.stack([(cls == c).mean(axis=(1, 2)) for c in range(NUM_CLASSES)], 1)  # (V, classes)
    counts[:, sorted(STRUCTURAL)] = 0.0
    present = counts >= 0.02
    score = (present.sum(1) / 8.0 + 0.5 * counts.sum(1)).astype(np.float32)
    captions = np.array(["a room with " + " and ".join(class_words(c) for c in np.flatnonzero(p)) if p.any()
                         else "a white wall" for p in present], dtype=str)
    vocab = default_bow_vocabulary()
    zeros = np.zeros(len(score), dtype=np.float32)
    scores = RoomScores(room_id=room_id, captions=captions, object_terms=captions, noun_terms=captions,
                        sim=zeros, richness=score, score=score, detections=[[] for _ in score])
    exact = views["class_ids"].astype(np.uint8)
    return RoomWorld(room=room, rgb=views["rgb"], class_ids=exact, segmentation=exact,
                     bow=np.stack([vocab.encode(c) for c in captions]), score=score,
                     transitions=transition_table(room), scores=scores)


class MeanColourDescriber:
    """A stand-in captioner (no training needed): bright views are 'a bathroom with a toilet and
    a sink', dark ones 'a white wall'. Real enough to give every room a spread of scores."""

    name = "mean-colour"
    dense = False  # regions, when asked for, are optional: scored as dense where a view has them

    def __init__(self, key="mean-colour-v1", regions=False):
        self.key, self.regions, self.calls = key, regions, 0

    def describe(self, images):
        self.calls += 1
        out = []
        for img in images:
            if img.mean() > 120:
                regions = [((0, 0, img.shape[1], img.shape[0]), "a toilet", 0.9)] if self.regions else []
                out.append(Description("a bathroom with a toilet and a sink", regions))
            else:
                out.append(Description("a white wall"))
        return out


def slab_room(width=3.0, depth=2.5, obstacles=(), room_id="FloorPlan201"):
    """A hand-built Room: a floor slab and 1 m tall obstacle boxes given as (x0, z0, x1, z1)
    footprints, for tests of navigation and splits that need exact free areas."""
    boxes = [[[0, -0.05, 0], [width, 0, depth]]]
    classes = [CLASS_ID["Floor"]]
    for x0, z0, x1, z1 in obstacles:
        boxes.append([[x0, 0, z0], [x1, 1.0, z1]])
        classes.append(CLASS_ID["Cabinet"])
    k = len(boxes)
    return Room(
        room_id=room_id, category=room_category(room_id), width=width, depth=depth, height=2.5,
        boxes=np.asarray(boxes, dtype=np.float32), box_class=np.asarray(classes, dtype=np.int64),
        box_instance=np.arange(k, dtype=np.int64), box_color=np.full((k, 3), 0.5, dtype=np.float32),
        box_texture=np.zeros(k, dtype=np.int64), instance_class=np.asarray(classes, dtype=np.int64),
    )


def interruptible() -> None:
    """``preexec_fn`` of a child that a test interrupts: SIGINT back to its default. A command a shell
    starts in the background (``cmd &``, as a CI script may run the suite) inherits SIGINT ignored,
    and Python then never raises KeyboardInterrupt; a terminal's foreground command, the case the
    tests mean, gets it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
