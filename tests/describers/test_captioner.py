"""Show-and-Tell captioner: vocabulary, training, decoding, files, determinism (CPU, a few seconds)."""
import json

import numpy as np
import pytest
import torch

from esd_lib.core.cache import file_sha256 as weights_sha256
from esd_lib.describers.decoder import BOS_ID, EOS_ID, PAD_ID, SPECIALS, UNK_ID, Vocabulary
from esd_lib.describers.show_and_tell import (
    CaptionerConfig,
    CaptionerFileError,
    ShowAndTell,
    beam_search,
    caption_images,
    greedy_decode,
    load_captioner,
    save_captioner,
)
from esd_lib.describers.show_and_tell_training import assert_loss_fell, encode_references, train_captioner

COLOURS = {"red": (220, 30, 30), "green": (30, 200, 40), "blue": (30, 40, 220)}
TINY = CaptionerConfig(image_size=32, cnn_widths=(8, 16, 32), embed_size=32, hidden_size=64, dropout=0.0,
                       min_word_count=1, max_len=8, lr=1e-2, batch_size=32, epochs=20, seed=0)


def colour_data(n: int = 96, size: int = 32, seed: int = 0):
    """Noisy single-colour images and their one reference caption "a <colour> wall"."""
    rng = np.random.default_rng(seed)
    names = list(COLOURS)
    labels = rng.integers(0, len(names), n)
    base = np.array([COLOURS[names[i]] for i in labels], dtype=np.float32)[:, None, None, :]
    noise = rng.normal(0, 20, (n, size, size, 3))
    images = np.clip(base + noise, 0, 255).astype(np.uint8)
    return images, [[f"a {names[i]} wall"] for i in labels]


@pytest.fixture(scope="module")
def trained():
    images, refs = colour_data()
    model, history = train_captioner(images, refs, TINY, val=colour_data(30, seed=1), progress=False)
    return model, history, images, refs


# ----------------------------------------------------------------------------- vocabulary
def test_vocabulary_round_trip():
    vocab = Vocabulary.build(["a red wall", "a blue wall", "a red chair", "one rare word"], min_count=2)
    assert tuple(vocab.words[:4]) == SPECIALS
    assert vocab.words[4:] == ["a", "red", "wall"]  # most frequent first, ties alphabetical
    ids = vocab.encode("A red wall")
    assert ids == [4, 5, 6]
    assert vocab.decode(ids) == "a red wall"
    assert vocab.encode("a blue wall")[1] == UNK_ID
    # decode stops at <eos> and skips <bos>/<pad>
    assert vocab.decode([BOS_ID, 4, 6, EOS_ID, 5, PAD_ID]) == "a wall"
    again = Vocabulary.from_json(json.loads(json.dumps(vocab.to_json())))
    assert again == vocab
    with pytest.raises(ValueError):
        Vocabulary(["a", "b"])


def test_encode_references_pads_and_cuts():
    vocab = Vocabulary.build(["a b c d e"])
    table, counts = encode_references([["a b c d e"], ["a", "b c"]], vocab, max_len=3)
    assert table.shape == (2, 2, 5) and counts.tolist() == [1, 2]
    assert table[0, 0].tolist() == [BOS_ID, 4, 5, 6, EOS_ID]  # cut to 3 words, then <eos>
    assert table[0, 1].tolist() == [PAD_ID] * 5
    assert table[1, 0].tolist() == [BOS_ID, 4, EOS_ID, PAD_ID, PAD_ID]


# ----------------------------------------------------------------------------- training + decoding
def test_training_learns_colours(trained):
    model, history, images, refs = trained
    assert len(history["train_loss"]) == TINY.epochs and len(history["val_loss"]) == TINY.epochs
    assert_loss_fell(history)
    assert_loss_fell(history, key="val_loss")
    assert history["train_loss"][-1] < 0.3 * history["train_loss"][0]
    captions = greedy_decode(model, images)
    correct = np.mean([c == r[0] for c, r in zip(captions, refs)])
    assert correct >= 0.9, list(zip(captions, refs))[:6]
    val_images, val_refs = colour_data(30, seed=1)
    assert np.mean([c == r[0] for c, r in zip(caption_images(model, val_images, "beam"), val_refs)]) >= 0.9


def test_assert_loss_fell_raises():
    with pytest.raises(AssertionError):
        assert_loss_fell({"train_loss": [2.0, 1.95]})
    with pytest.raises(AssertionError):
        assert_loss_fell({"train_loss": [2.0]})
    assert_loss_fell({"train_loss": [2.0, 1.0]})


def test_beam_one_equals_greedy(trained):
    model, _, images, _ = trained
    assert beam_search(model, images, beam_size=1) == greedy_decode(model, images)
    # An untrained model babbles up to max_len: a harder case for the equality.
    torch.manual_seed(3)
    raw = ShowAndTell(model.vocab, TINY).eval()
    noise = np.random.default_rng(0).integers(0, 256, (20, 32, 32, 3), dtype=np.uint8)
    assert beam_search(raw, noise, beam_size=1, batch=7) == greedy_decode(raw, noise, batch=6)


def test_decoding_shapes_and_options(trained):
    model, _, images, _ = trained
    assert len(beam_search(model, images[:5], beam_size=4, batch=2)) == 5
    assert caption_images(model, images[:0]) == []
    assert all(len(c.split()) <= 2 for c in greedy_decode(model, images[:5], max_len=2))
    # other image sizes are resized to config.image_size inside the model
    big = np.repeat(np.repeat(images[:4], 2, axis=1), 2, axis=2)
    assert greedy_decode(model, big) == greedy_decode(model, images[:4])
    with pytest.raises(ValueError):
        caption_images(model, images, method="sample")
    with pytest.raises(ValueError):
        greedy_decode(model, images.astype(np.float32))


def test_training_is_deterministic():
    images, refs = colour_data(48)
    cfg = CaptionerConfig(**{**TINY.to_json(), "epochs": 3, "dropout": 0.2, "batch_size": 16})
    m1, h1 = train_captioner(images, refs, cfg, progress=False)
    m2, h2 = train_captioner(images, refs, cfg, progress=False)
    assert h1["train_loss"] == h2["train_loss"]
    for (k, a), b in zip(m1.state_dict().items(), m2.state_dict().values()):
        assert torch.equal(a, b), k
    _, h3 = train_captioner(images, refs, CaptionerConfig(**{**cfg.to_json(), "seed": 1}), progress=False)
    assert h3["train_loss"] != h1["train_loss"]


def test_reference_sampling_uses_all_references():
    # Two references per image: with random picks per epoch both words get learned into the vocab and loss.
    images, _ = colour_data(32)
    refs = [["a wall", "a painted wall"] for _ in range(32)]
    model, history = train_captioner(images, refs, CaptionerConfig(**{**TINY.to_json(), "epochs": 2}),
                                     progress=False)
    assert "painted" in model.vocab.index and len(history["train_loss"]) == 2


# ----------------------------------------------------------------------------- files
def test_save_load_round_trip(trained, tmp_path):
    model, history, images, _ = trained
    report = {"history": history, "bleu": np.float64(0.5), "counts": np.arange(3), "where": tmp_path}
    path = save_captioner(tmp_path / "cap.pt", model, report=report)
    assert not list(tmp_path.glob("*.tmp"))
    raw = torch.load(path, weights_only=True)  # no pickle needed
    assert all(torch.is_tensor(v) for v in raw["model"].values()) and raw["meta"].dtype == torch.uint8
    assert raw["model"]["out.weight"].dtype == torch.float16
    loaded, meta = load_captioner(path)
    assert loaded.vocab == model.vocab and loaded.config == model.config
    assert meta["report"]["history"]["train_loss"] == history["train_loss"]
    assert meta["report"]["bleu"] == 0.5 and meta["report"]["counts"] == [0, 1, 2]
    assert greedy_decode(loaded, images) == greedy_decode(model, images)
    assert beam_search(loaded, images, 3) == beam_search(model, images, 3)
    for k, v in model.state_dict().items():
        if v.is_floating_point():
            assert torch.equal(loaded.state_dict()[k], v.half().float()), k
    # full precision when asked; the hash changes with the content
    full = save_captioner(tmp_path / "full.pt", model, half=False)
    assert weights_sha256(full) != weights_sha256(path) and len(weights_sha256(path)) == 64
    again = save_captioner(tmp_path / "again.pt", model, report=report)
    assert weights_sha256(again) == weights_sha256(path)  # same content, same bytes: a stable cache key
    assert torch.load(full, weights_only=True)["model"]["out.weight"].dtype == torch.float32


def test_load_errors(trained, tmp_path):
    model, *_ = trained
    with pytest.raises(CaptionerFileError, match="not found"):
        load_captioner(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a torch file")
    with pytest.raises(CaptionerFileError, match="garbage.pt is not a torch checkpoint"):
        load_captioner(garbage)
    good = save_captioner(tmp_path / "good.pt", model)
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(CaptionerFileError):
        load_captioner(truncated)
    foreign = tmp_path / "foreign.pt"
    torch.save({"w": torch.zeros(3)}, foreign)  # a valid torch file without metadata
    with pytest.raises(CaptionerFileError):
        load_captioner(foreign)


class Payload:  # a pickled object in a weight file: torch.load(weights_only=True) refuses it
    def __reduce__(self):
        return (print, ("this ran on load",))


def test_weight_files_with_pickles_nan_or_replaced_weights_are_refused_naming_the_file(trained, tmp_path):
    from esd_lib.core.checkpoints import load_checkpoint, save_checkpoint

    model, *_ = trained
    good = save_captioner(tmp_path / "good.pt", model)
    raw = torch.load(good, weights_only=True)
    meta = json.loads(bytes(raw["meta"].tolist()).decode())
    pickled = tmp_path / "pickled.pt"
    torch.save({**raw, "extra": Payload()}, pickled)
    with pytest.raises(CaptionerFileError, match="pickled.pt is refused: it holds pickled Python objects") as err:
        load_captioner(pickled)
    assert "weights_only" not in str(err.value) and "\n" not in str(err.value)
    weights = dict(raw["model"])
    weights["out.weight"] = weights["out.weight"].clone()
    weights["out.weight"][0, 0] = float("nan")
    save_checkpoint(tmp_path / "nan.pt", {"model": weights}, meta)
    with pytest.raises(CaptionerFileError, match="nan.pt is damaged: model.out.weight holds NaN or infinite"):
        load_captioner(tmp_path / "nan.pt")
    torch.manual_seed(0)
    random = {k: torch.randn_like(v.float()).to(v.dtype) if v.is_floating_point() else v
              for k, v in raw["model"].items()}
    torch.save({"model": random, "meta": raw["meta"]}, tmp_path / "random.pt")  # new weights under the old metadata
    with pytest.raises(CaptionerFileError, match="random.pt is damaged: its weights are not the ones saved"):
        load_captioner(tmp_path / "random.pt")
    wrong = {**raw["model"], "out.weight": raw["model"]["out.weight"][:, :3]}
    save_checkpoint(tmp_path / "shape.pt", {"model": wrong}, meta)
    with pytest.raises(CaptionerFileError,
                       match=r"shape.pt does not match its metadata: out.weight has shape \(9, 3\), the model needs"):
        load_captioner(tmp_path / "shape.pt")
    assert load_checkpoint(good)[1]["format"] == "esd-show-and-tell"
