"""Describer interface: the kit's Show-and-Tell wrapper and the optional Hugging Face adapter."""
import numpy as np
import pytest

from esd_lib.describers.hf import HFDescriber
from esd_lib.describers.interface import Describer, Description, Region
from esd_lib.describers.show_and_tell import CaptionerConfig, ShowAndTellDescriber, greedy_decode, save_captioner
from esd_lib.describers.show_and_tell_training import train_captioner

CFG = CaptionerConfig(image_size=32, cnn_widths=(8, 16), embed_size=16, hidden_size=32, dropout=0.0,
                      min_word_count=1, max_len=6, lr=1e-2, batch_size=16, epochs=2, seed=0)


def _data(n=24, seed=0):
    rng = np.random.default_rng(seed)
    images = rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)
    return images, [["a wall with a door"] if i % 2 else ["a bed"] for i in range(n)]


@pytest.fixture(scope="module")
def model():
    images, refs = _data()
    return train_captioner(images, refs, CFG, progress=False)[0]


def test_description_regions():
    d = Description("a bed")
    assert d.regions == [] and Description("x").regions is not d.regions  # no shared default list
    r = Region((0, 0, 10, 20), "a bed", 0.9)
    box, text, conf = r  # regions are plain (box, text, confidence) tuples too
    assert box == (0, 0, 10, 20) and text == "a bed" and conf == 0.9
    assert Description("a room", [r]).regions[0].confidence == 0.9


def test_show_and_tell_describer(model, tmp_path):
    images, _ = _data(5, seed=1)
    path = save_captioner(tmp_path / "cap.pt", model)
    from_file = ShowAndTellDescriber(path)
    from_model = ShowAndTellDescriber(model)
    for d in (from_file, from_model):
        assert isinstance(d, Describer)
        out = d.describe(images)
        assert len(out) == 5 and all(isinstance(x, Description) and x.regions == [] for x in out)
    assert [x.caption for x in from_file.describe(images)] == greedy_decode(model, images)
    beam = ShowAndTellDescriber(path, method="beam", beam_size=2)
    assert len({from_file.key, beam.key, from_model.key}) == 3
    assert ShowAndTellDescriber(path).key == from_file.key  # stable
    assert beam.name == "show-and-tell-beam2"


def test_key_changes_with_model(model, tmp_path):
    images, refs = _data()
    other = train_captioner(images, refs, CaptionerConfig(**{**CFG.to_json(), "seed": 1}), progress=False)[0]
    assert ShowAndTellDescriber(other).key != ShowAndTellDescriber(model).key
    a = save_captioner(tmp_path / "a.pt", model)
    b = save_captioner(tmp_path / "b.pt", other)
    assert ShowAndTellDescriber(a).key != ShowAndTellDescriber(b).key


def test_describer_rejects_bad_input(model):
    with pytest.raises(ValueError):
        ShowAndTellDescriber(model, method="sample")
    with pytest.raises(ValueError):
        ShowAndTellDescriber(model).describe(np.zeros((2, 32, 32), np.uint8))


def test_hf_describer_local_only(tmp_path):
    pytest.importorskip("transformers")
    with pytest.raises(FileNotFoundError):
        HFDescriber(tmp_path / "no-such-model")


def test_hf_describer_tiny_vision_encoder_decoder(tmp_path):
    transformers = pytest.importorskip("transformers")
    tokenizers = pytest.importorskip("tokenizers")
    from tokenizers.models import WordLevel
    from tokenizers.pre_tokenizers import Whitespace

    words = ["<pad>", "<s>", "</s>", "[UNK]", "a", "room", "with", "bed", "chair", "table"]
    vocab = {w: i for i, w in enumerate(words)}
    tok = tokenizers.Tokenizer(WordLevel(vocab, unk_token="[UNK]"))
    tok.pre_tokenizer = Whitespace()
    tokenizer = transformers.PreTrainedTokenizerFast(tokenizer_object=tok, pad_token="<pad>", bos_token="<s>",
                                                     eos_token="</s>", unk_token="[UNK]")
    encoder = transformers.ViTConfig(image_size=32, patch_size=8, num_channels=3, hidden_size=32,
                                     num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)
    decoder = transformers.GPT2Config(vocab_size=len(words), n_positions=32, n_embd=32, n_layer=1, n_head=2,
                                      bos_token_id=1, eos_token_id=2, pad_token_id=0)
    config = transformers.VisionEncoderDecoderConfig.from_encoder_decoder_configs(encoder, decoder)
    config.decoder_start_token_id, config.pad_token_id, config.eos_token_id = 1, 0, 2
    model = transformers.VisionEncoderDecoderModel(config=config)  # random weights: nothing downloaded
    folder = tmp_path / "tiny-vit-gpt2"
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    transformers.ViTImageProcessor(size={"height": 32, "width": 32}).save_pretrained(folder)

    d = HFDescriber(folder, device="cpu", max_new_tokens=5)
    assert isinstance(d, Describer)
    images = np.random.default_rng(0).integers(0, 256, (3, 48, 40, 3), dtype=np.uint8)
    out = d.describe(images)
    assert len(out) == 3 and all(isinstance(x.caption, str) for x in out)
    assert all(len(x.caption.split()) <= 5 for x in out)
    assert d.key == HFDescriber(folder, device="cpu", max_new_tokens=5).key
    assert d.key != HFDescriber(folder, device="cpu", max_new_tokens=6).key


def test_hf_describer_tiny_blip(tmp_path):
    transformers = pytest.importorskip("transformers")
    words = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "[DEC]", "a", "room", "with", "bed"]
    (tmp_path / "vocab.txt").write_text("\n".join(words) + "\n")
    tokenizer = transformers.BertTokenizerFast(vocab_file=str(tmp_path / "vocab.txt"))
    tokenizer.add_special_tokens({"bos_token": "[DEC]"})
    processor = transformers.BlipProcessor(image_processor=transformers.BlipImageProcessor(
        size={"height": 32, "width": 32}), tokenizer=tokenizer)
    tiny = dict(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64)
    config = transformers.BlipConfig(
        text_config=dict(vocab_size=len(words), encoder_hidden_size=32, max_position_embeddings=32,
                         bos_token_id=5, sep_token_id=3, eos_token_id=3, pad_token_id=0, **tiny),
        vision_config=dict(image_size=32, patch_size=8, **tiny), projection_dim=32)
    folder = tmp_path / "tiny-blip"
    transformers.BlipForConditionalGeneration(config).save_pretrained(folder)
    processor.save_pretrained(folder)

    d = HFDescriber(folder, device="cpu", max_new_tokens=4)
    assert d.name == "hf-blip-tiny-blip"
    images = np.random.default_rng(0).integers(0, 256, (2, 40, 48, 3), dtype=np.uint8)
    out = d.describe(images)
    assert len(out) == 2 and all(isinstance(x.caption, str) and len(x.caption.split()) <= 4 for x in out)
