"""The segmenter (the kit's PSPNet stand-in): training, metrics, files, the prediction cache."""
import warnings

import numpy as np
import pytest
import torch

import esd_lib.perception.segmentation as seg
from esd_lib.config import RenderSpec
from esd_lib.core.checkpoints import save_checkpoint
from esd_lib.perception.segmentation import (
    Segmenter,
    SegmenterConfig,
    SegmenterFileError,
    ensure_predicted_classes,
    load_predicted_classes,
    load_segmenter,
    predict_classes,
    predictions_path,
    save_segmenter,
    segmentation_metrics,
    segmenter_sha256,
)
from esd_lib.perception.segmentation_training import class_weights, train_segmenter
from esd_lib.renders.views import load_views, views_file
from esd_lib.sim import CLASS_NAMES

ROOM = "FloorPlan401"  # a small bathroom, a train room of every preset
SPEC = RenderSpec(size=16)
TINY = SegmenterConfig(widths=(8, 12, 16, 16), context_blocks=1, ppm_channels=4, decoder_widths=(16, 12, 12), epochs=8,
                       batch_size=16, lr=1e-2, dropout=0.0)


@pytest.fixture(scope="module")
def room_views(tmp_path_factory):
    root = tmp_path_factory.mktemp("seg_views")
    return root, load_views(ROOM, SPEC, root=root)


@pytest.fixture(scope="module")
def trained(room_views):
    _, views = room_views
    return train_segmenter(views.rgb[::4], views.class_ids[::4], TINY, progress=False)


def test_training_lowers_the_loss_and_beats_a_constant_predictor(room_views, trained):
    _, views = room_views
    model, history = trained
    loss = history["train_loss"]
    assert len(loss) == TINY.epochs and loss[-1] < 0.6 * loss[0]
    held_out = slice(2, None, 4)  # views of the room that training did not see
    pred = predict_classes(model, views.rgb[held_out])
    true = views.class_ids[held_out]
    assert pred.dtype == np.uint8 and pred.shape == true.shape
    constant = np.full_like(true, np.bincount(views.class_ids[::4].ravel()).argmax())
    ours = segmentation_metrics(pred, true)
    baseline = segmentation_metrics(constant, true)
    assert ours["pixel_accuracy"] > baseline["pixel_accuracy"] + 0.1
    assert ours["mIoU"] > baseline["mIoU"]


def test_training_is_deterministic_for_a_seed(room_views):
    _, views = room_views
    config = SegmenterConfig(**{**TINY.to_json(), "epochs": 1})
    a, ha = train_segmenter(views.rgb[:64], views.class_ids[:64], config, progress=False)
    b, hb = train_segmenter(views.rgb[:64], views.class_ids[:64], config, progress=False)
    assert ha["train_loss"] == hb["train_loss"]
    for (name, x), y in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y), name


def test_history_has_val_scores(room_views):
    _, views = room_views
    config = SegmenterConfig(**{**TINY.to_json(), "epochs": 2})
    _, history = train_segmenter(views.rgb[:32], views.class_ids[:32], config,
                                 val=(views.rgb[32:48], views.class_ids[32:48]), progress=False)
    assert len(history["val_mIoU"]) == 2 and 0 <= history["val_mIoU"][-1] <= 1
    assert len(history["val_pixel_accuracy"]) == 2


def test_any_size_gives_full_resolution_logits():
    model = Segmenter(TINY).eval()
    for size in (16, 20, 64):
        out = model(torch.zeros(2, size, size, 3, dtype=torch.uint8))
        assert out.shape == (2, len(CLASS_NAMES), size, size) and out.dtype == torch.float32
    with pytest.raises(ValueError, match="uint8"):
        predict_classes(model, np.zeros((1, 16, 16, 3), dtype=np.float32))


def test_class_weights_favour_rare_classes():
    labels = np.array([1] * 90 + [2] * 9 + [3])
    w = class_weights(labels, SegmenterConfig())
    assert w[0] == 0 and w[4] == 0  # never seen
    assert w[1] < w[2] < w[3]
    np.testing.assert_allclose(w[2] / w[1], np.sqrt(10), rtol=1e-5)  # inverse square root of frequency


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="widths"):
        SegmenterConfig(widths=(8, 8))
    with pytest.raises(ValueError, match="lr"):
        SegmenterConfig(lr=0)
    assert SegmenterConfig.from_json(TINY.to_json()) == TINY


def test_metrics_on_a_hand_checked_example():
    true = np.array([[1, 1, 2], [1, 2, 2], [0, 3, 3]])
    pred = np.array([[1, 2, 2], [1, 2, 1], [3, 3, 3]])
    # Void (0) ignored: Floor TP 2, FP 1, FN 1 -> 1/2; Wall TP 2, FP 1, FN 1 -> 1/2;
    # Ceiling TP 2, FP 0 (its third pixel is Void), FN 0 -> 1. Right: 6 of 8 counted pixels.
    m = segmentation_metrics(pred, true)
    assert m["per_class_IoU"] == {"Floor": 0.5, "Wall": 0.5, "Ceiling": 1.0}
    assert m["mIoU"] == pytest.approx(2 / 3)
    assert m["pixel_accuracy"] == 0.75
    # Nothing ignored: Void is present (IoU 0) and Ceiling has a false positive (2/3).
    m = segmentation_metrics(pred, true, ignore=())
    assert m["per_class_IoU"] == pytest.approx({"Void": 0.0, "Floor": 0.5, "Wall": 0.5, "Ceiling": 2 / 3})
    assert m["mIoU"] == pytest.approx((0 + 0.5 + 0.5 + 2 / 3) / 4)
    assert m["pixel_accuracy"] == pytest.approx(6 / 9)
    # A class only predicted, never true, is not averaged in.
    assert "Window" not in segmentation_metrics(np.full((2, 2), 4), np.ones((2, 2), int))["per_class_IoU"]


def test_save_load_round_trip(tmp_path):
    model = Segmenter(TINY).eval()
    path = save_segmenter(tmp_path / "seg.pt", model, report={"note": "tiny"})
    raw = torch.load(path, weights_only=True)
    assert set(raw) == {"model", "meta"}
    loaded, meta = load_segmenter(path, device="cpu")
    assert meta["classes"] == list(CLASS_NAMES) and meta["report"] == {"note": "tiny"}
    assert loaded.config == TINY and not loaded.training
    for name, t in model.state_dict().items():
        expected = t.half().float() if t.is_floating_point() else t
        assert torch.equal(loaded.state_dict()[name], expected), name
        if t.is_floating_point():
            assert raw["model"][name].dtype == torch.float16


def test_bad_files_raise_naming_the_file(tmp_path):
    good = save_segmenter(tmp_path / "good.pt", Segmenter(TINY))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all" * 50)
    foreign = save_checkpoint(tmp_path / "foreign.pt", {"model": {}}, {"format": "esd-show-and-tell", "version": 2})
    state = {"model": Segmenter(TINY).state_dict()}
    meta = {"format": "esd-segmenter", "version": 1, "config": TINY.to_json(), "report": {}}
    other_classes = save_checkpoint(tmp_path / "other_classes.pt", state, {**meta, "classes": list(CLASS_NAMES[:-1])})
    for path in (truncated, garbage, foreign, other_classes, tmp_path / "missing.pt"):
        with pytest.raises(SegmenterFileError, match=path.name) as info:
            load_segmenter(path)
        assert "tools/train_segmenter.py" in str(info.value)
    with pytest.raises(SegmenterFileError, match="class table"):
        load_segmenter(other_classes)
    with pytest.raises(SegmenterFileError, match="missing.pt"):
        load_predicted_classes(views_file(ROOM, SPEC, tmp_path), tmp_path / "missing.pt")


def test_prediction_cache_is_reused_and_rebuilt(room_views, trained, tmp_path, monkeypatch):
    root, views = room_views
    weights = save_segmenter(tmp_path / "seg.pt", trained[0])
    first = load_predicted_classes(views_file(ROOM, SPEC, root), weights)
    model, _ = load_segmenter(weights)
    np.testing.assert_array_equal(first, predict_classes(model, views.rgb))
    assert first.dtype == np.uint8 and first.shape == views.class_ids.shape
    path = predictions_path(views_file(ROOM, SPEC, root), segmenter_sha256(weights))
    assert path.parent == root / "segmentation" and path.exists()

    def must_not_predict(*args, **kwargs):
        raise AssertionError("the cached predictions should have been reused")

    monkeypatch.setattr(seg, "predict_classes", must_not_predict)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_array_equal(load_predicted_classes(views_file(ROOM, SPEC, root), weights), first)
    monkeypatch.undo()

    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # a damaged cache file
    with pytest.warns(UserWarning, match="rebuilding"):
        again = load_predicted_classes(views_file(ROOM, SPEC, root), weights)
    np.testing.assert_array_equal(again, first)

    other = save_segmenter(tmp_path / "other.pt", Segmenter(TINY))  # another segmenter: another file
    assert predictions_path(views_file(ROOM, SPEC, root), segmenter_sha256(other)) != path


def test_ensure_builds_a_missing_prediction_file_and_keeps_nothing(room_views, trained, tmp_path, monkeypatch):
    views_root, views = room_views
    root = tmp_path / "root"  # the renders alone: no prediction file of another test
    (root / "views").mkdir(parents=True)
    for f in (views_root / "views").iterdir():
        (root / "views" / f.name).write_bytes(f.read_bytes())
    weights = save_segmenter(tmp_path / "seg.pt", trained[0])
    path = predictions_path(views_file(ROOM, SPEC, root), segmenter_sha256(weights))
    assert not path.exists()
    assert ensure_predicted_classes(views_file(ROOM, SPEC, root), weights) is None and path.exists()
    monkeypatch.setattr(seg, "predict_classes", lambda *a, **k: pytest.fail("an existing file must be reused"))
    ensure_predicted_classes(views_file(ROOM, SPEC, root), weights)
    model, _ = load_segmenter(weights)
    monkeypatch.undo()
    np.testing.assert_array_equal(load_predicted_classes(views_file(ROOM, SPEC, root), weights),
                                  predict_classes(model, views.rgb))
