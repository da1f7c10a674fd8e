"""The dense captioner and the paragraph describer: training, files, descriptions, their score and errors."""
import numpy as np
import pytest
import torch

from esd_lib.annotations.regions import TrueRegion
from esd_lib.config import ConfigError, DetectorConfig, RenderSpec, ScoreConfig, load_config
from esd_lib.describers.decoder import SPECIALS, Vocabulary
from esd_lib.describers.dense import (
    DenseConfig,
    DenseDescriber,
    dense_regions,
    load_dense,
    nms,
    save_dense,
    train_dense,
)
from esd_lib.describers.interface import Describer, Description, Region
from esd_lib.describers.paragraph import (
    ParagraphConfig,
    ParagraphDescriber,
    ParagraphModel,
    load_paragraph,
    paragraph_texts,
    save_paragraph,
    train_paragraph,
)
from esd_lib.describers.registry import describer_by_name
from esd_lib.evaluation.dense_metrics import dense_ap, whole_view_baseline
from esd_lib.perception.detector import Detection
from esd_lib.renders.views import views_file
from esd_lib.reproduce import run_dir_of
from esd_lib.scoring import vectors
from esd_lib.scoring.scored_views import MissingBoxesError, score_description, score_views, scores_key
from esd_lib.sim import CLASS_ID

V = vectors.load_default()
DENSE = DenseConfig(cnn_widths=(8, 16, 16), feature_size=16, embed_size=16, hidden_size=24, dropout=0.0,
                    min_word_count=1, epochs=3, batch_size=16, lr=5e-3)
PARAGRAPH = ParagraphConfig(image_size=32, cnn_widths=(8, 16), embed_size=16, hidden_size=24, dropout=0.0,
                            min_word_count=1, max_sentences=3, max_words=6, epochs=3, batch_size=16, lr=5e-3)


def _squares(n=32, seed=0):
    """Dark 64 px images, each with a red or a blue square: its box and phrase are the true region."""
    rng = np.random.default_rng(seed)
    images = np.full((n, 64, 64, 3), 30, dtype=np.uint8)
    regions, paragraphs = [], []
    for i in range(n):
        x, y, s = int(rng.integers(0, 40)), int(rng.integers(0, 40)), int(rng.integers(12, 24))
        red = i % 2 == 0
        images[i, y:y + s, x:x + s] = (220, 30, 30) if red else (30, 30, 220)
        name = "a red bed" if red else "a blue chair"
        regions.append([TrueRegion((x, y, x + s, y + s), "Bed" if red else "Chair", [name], s * s)])
        paragraphs.append([[name.replace("a ", "a room with a "), "the wall is dark"]])
    return images, regions, paragraphs


@pytest.fixture(scope="module")
def dense_file(tmp_path_factory):
    images, regions, _ = _squares()
    model, history = train_dense(images, regions, DENSE, progress=False)
    assert history["train_loss"][-1] < history["train_loss"][0]
    path = tmp_path_factory.mktemp("dense") / "dense.pt"
    save_dense(path, model)
    return path, model


@pytest.fixture(scope="module")
def paragraph_file(tmp_path_factory):
    images, _, paragraphs = _squares()
    torch.manual_seed(1)
    given = {k: v.clone() for k, v in ParagraphModel(Vocabulary([*SPECIALS]), PARAGRAPH).cnn.state_dict().items()}
    model, history = train_paragraph(images, paragraphs, PARAGRAPH, progress=False, cnn_state=given)
    assert history["train_loss"][-1] < history["train_loss"][0]
    for k, v in model.cnn.state_dict().items():  # frozen: the given CNN, batch-norm statistics included
        torch.testing.assert_close(v, given[k])
    path = tmp_path_factory.mktemp("paragraph") / "paragraph.pt"
    save_paragraph(path, model)
    return path, model


def test_weights_round_trip(dense_file, paragraph_file):
    images = _squares(6, seed=3)[0]
    for (path, model), load in ((dense_file, load_dense), (paragraph_file, load_paragraph)):
        loaded, meta = load(path)
        assert meta["config"]["embed_size"] == 16 and loaded.vocab == model.vocab
        for k, v in model.state_dict().items():  # float16 on disk
            torch.testing.assert_close(loaded.state_dict()[k], v.half().to(v.dtype), rtol=0, atol=0)
    again = load_dense(dense_file[0])[0]
    assert dense_regions(again, images, 0.1) == dense_regions(load_dense(dense_file[0])[0], images, 0.1)
    with pytest.raises(Exception, match="esd-dense-captioner"):
        load_dense(paragraph_file[0])


def test_describers_return_well_formed_descriptions(dense_file, paragraph_file):
    images = _squares(5, seed=4)[0]
    dense = DenseDescriber(dense_file[0], min_confidence=0.05)
    para = ParagraphDescriber(paragraph_file[0])
    for d in (dense, para):
        assert isinstance(d, Describer) and d.key.startswith(d.name)
    out = dense.describe(images)
    assert len(out) == 5 and any(d.regions for d in out)
    for d in out:
        assert d.caption == ", ".join(r.text for r in d.regions)
        for r in d.regions:
            x0, y0, x1, y1 = r.box
            assert 0 <= x0 <= x1 <= 64 and 0 <= y0 <= y1 <= 64 and 0.05 <= r.confidence <= 1 and r.text
    texts = [d.caption for d in para.describe(images)]
    assert all(t.endswith(".") and len(t) > 2 for t in texts)
    assert paragraph_texts(para.model, images) == texts
    with pytest.raises(ValueError, match="uint8"):
        dense.describe(images.astype(np.float32))
    assert DenseDescriber(dense_file[0], min_confidence=0.5).key != dense.key  # settings key the caches


def test_dense_output_without_boxes_is_refused(tmp_path):
    det = Detection("Sofa", CLASS_ID["Sofa"], 1, (0.0, 0.0, 10.0, 10.0), 1.0, 100)
    with pytest.raises(MissingBoxesError, match="needs a box"):
        score_description([det], Description("a sofa"), ScoreConfig(), V, dense=True)
    with pytest.raises(MissingBoxesError, match="no valid box"):
        score_description([det], Description("a sofa", [Region((0, 0, 5), "a sofa", 0.5)]), ScoreConfig(), V)
    # a dense description that says nothing has nothing to weigh: sim 0
    terms, _, _ = score_description([det], Description(""), ScoreConfig(), V, dense=True)
    assert terms.sim == 0.0

    class Boxless:
        name, key, dense = "boxless", "boxless-v1", True

        def describe(self, images):
            return [Description("a bathroom with a toilet") for _ in images]

    from esd_lib.renders.views import load_views

    views = load_views("FloorPlan401", RenderSpec(size=16), root=tmp_path)
    with pytest.raises(MissingBoxesError):
        score_views(views, Boxless())


def test_dense_score_is_iou_times_confidence_by_hand():
    """One sofa detected at [0, 10] x [0, 10]; the region "a sofa" at [5, 15] x [0, 10] with C = 0.8:
    IoU = 50 / 150 = 1/3, cos(sofa, sofa) = 1, so R = 0.8 / 3 and sim = R / m with m = 1 noun."""
    det = Detection("Sofa", CLASS_ID["Sofa"], 1, (0.0, 0.0, 10.0, 10.0), 1.0, 100)
    region = Region((5.0, 0.0, 15.0, 10.0), "a sofa", 0.8)
    terms, objs, nouns = score_description([det], Description("a sofa", [region]), ScoreConfig(), V)
    assert objs == ["sofa"] and nouns == ["sofa"]
    assert terms.sim == pytest.approx(0.8 / 3)
    plain, _, _ = score_description([det], Description("a sofa"), ScoreConfig(), V)
    assert plain.sim == pytest.approx(1.0)  # k = 1 for a caption or a paragraph
    assert terms.richness == plain.richness  # the richness term does not change


def test_unknown_describer_name_is_one_line_error():
    with pytest.raises(ConfigError, match=r"describer must be one of \['captioner', 'dense', 'paragraph'\]") as err:
        load_config("quick", ["describer=densecap"])
    assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="unknown describer 'densecap'; expected one of"):
        describer_by_name("densecap")


def test_runs_and_caches_are_keyed_by_describer(dense_file, paragraph_file):
    quick = load_config("quick")
    names = ("captioner", "dense", "paragraph")
    folders = {run_dir_of(load_config("quick", [f"describer={d}"]), None).name for d in names}
    assert folders == {"quick", "quick-dense", "quick-paragraph"}
    assert run_dir_of(quick, "/tmp/x").name == "x"
    keys = {scores_key(views_file("FloorPlan401", RenderSpec()), d, DetectorConfig(), ScoreConfig())
            for d in (DenseDescriber(dense_file[0]), ParagraphDescriber(paragraph_file[0]))}
    assert len(keys) == 2


def test_dense_ap_by_hand():
    _, regions, _ = _squares(4)
    perfect = [[(r.box, r.phrases[0], 0.9) for r in regs] for regs in regions]
    assert dense_ap(perfect, regions)["mAP"] == pytest.approx(1.0)
    wrong_words = [[(r.box, "a lamp", 0.9) for r in regs] for regs in regions]
    result = dense_ap(wrong_words, regions)
    assert result["per_criterion"]["any"] == pytest.approx(1.0) and result["per_criterion"]["noun"] == 0.0
    baseline = dense_ap(whole_view_baseline(4, "a red bed"), regions)
    assert baseline["mAP"] < 0.2
    # a duplicate of a matched box is a false positive: precision 1/2 at the second rank
    twice = [[(regions[0][0].box, "a red bed", 0.9), (regions[0][0].box, "a red bed", 0.8)]]
    assert dense_ap(twice, regions[:1])["mAP"] == pytest.approx(1.0)  # all-point AP: recall 1 reached at rank 1
    assert nms(np.array([[0, 0, 10, 10], [1, 1, 10, 10], [20, 20, 30, 30]], float), np.array([0.9, 0.8, 0.7])) == [0, 2]
