"""Image paragraphing (Krause et al. 2017, hierarchical): CNN -> sentence RNN -> word decoder.

The paper's third description task: U(I) is a paragraph of several sentences; the score takes
its nouns exactly as a caption's (k = 1). The kit's paragraph model is small enough for a CPU:

* the captioner's CNN (:func:`esd_lib.describers.show_and_tell.conv_block`, 5 blocks) pools a 64 px view
  to one vector, projected to the sentence RNN's input;
* a **sentence RNN** (an LSTM cell fed that vector at every step) emits, per sentence s, a
  topic vector (the word decoder's first input) and a stop probability p(stop | s);
* a **word decoder** (:class:`esd_lib.describers.decoder.WordDecoder`) writes sentence s from its
  topic vector, greedily.

Trained with teacher forcing on the reference paragraphs of :mod:`esd_lib.annotations.regions`
(one at random per view and epoch): the words' cross-entropy plus ``stop_weight`` times the
binary cross-entropy of the stop flags. Decoding stops after the first sentence whose
p(stop) > 0.5 (or at ``max_sentences``)::

    model, history = train_paragraph(corpus.images, corpus.paragraphs, ParagraphConfig(epochs=6))
    paragraph_texts(model, images[:2])  # ['a kitchen with a counter. there is a lamp on the left.', ...]
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.annotations.regions import join_sentences
from esd_lib.core.cache import REPO
from esd_lib.core.fitting import TrainingRun, fit_epochs, optimizer_step
from esd_lib.core.runtime import default_device, seed_everything
from esd_lib.describers.decoder import PAD_ID, Vocabulary, WordDecoder, decode_texts, token_table
from esd_lib.describers.files import TrainingSettings, describer_key, file_fingerprint, load_model_file, save_model_file
from esd_lib.describers.interface import Description
from esd_lib.describers.show_and_tell import check_images, conv_block, num_parameters

#: The shipped weights (see data/README.md and the REPORT.md beside it).
DEFAULT_PARAGRAPH = REPO / "data" / "paragraph" / "paragraph.pt"
FILE_FORMAT = "esd-paragraph"
FILE_VERSION = 1


@dataclass
class ParagraphConfig(TrainingSettings):
    """Hyperparameters of the paragraph model and its training (the optimisation settings are
    those of :class:`~esd_lib.describers.files.TrainingSettings`)."""

    image_size: int = 64
    """side of the square uint8 RGB images the CNN sees (others are resized)"""
    cnn_widths: tuple[int, ...] = (16, 32, 64, 96, 128)
    """output channels of the stride-2 conv blocks"""
    embed_size: int = 192
    """image embedding, topic vector and word embedding size"""
    hidden_size: int = 256
    """hidden size of the sentence RNN and of the word decoder"""
    dropout: float = 0.2
    max_sentences: int = 4
    """most sentences per paragraph (training references are cut to it)"""
    max_words: int = 12
    """most words per sentence"""
    min_word_count: int = 2
    freeze_cnn: bool = True
    """keep the CNN as given (e.g. the captioner's, see :func:`train_paragraph`) and train the two
    RNNs on its pooled features, computed once (Krause et al. also start from a trained image model)"""
    stop_weight: float = 1.0
    """weight of the stop cross-entropy beside the words' cross-entropy"""
    batch_size: int = 96



class ParagraphModel(nn.Module):
    """CNN + sentence LSTM cell (topic and stop heads) + word decoder; ``vocab``/``config`` attached."""

    def __init__(self, vocab: Vocabulary, config: ParagraphConfig):
        super().__init__()
        self.vocab, self.config = vocab, config
        widths = (3, *config.cnn_widths)
        self.cnn = nn.Sequential(*[conv_block(a, b) for a, b in zip(widths[:-1], widths[1:])])
        self.image_proj = nn.Linear(widths[-1], config.embed_size)
        self.sentence_rnn = nn.LSTMCell(config.embed_size, config.hidden_size)
        self.topic = nn.Linear(config.hidden_size, config.embed_size)
        self.stop = nn.Linear(config.hidden_size, 1)
        self.words = WordDecoder(len(vocab), config.embed_size, config.hidden_size, config.dropout)

    @property
    def device(self) -> torch.device:
        return self.topic.weight.device

    def pooled(self, images: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, 3) -> the CNN's globally pooled features (B, C)."""
        x = images.to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        size = self.config.image_size
        if x.shape[-2:] != (size, size):
            x = F.interpolate(x, size=(size, size), mode="bilinear", antialias=True, align_corners=False)
        return self.cnn((x - 0.5) / 0.25).mean(dim=(2, 3))

    def sentences(self, images: torch.Tensor | None = None, pooled: torch.Tensor | None = None):
        """Topic vectors (B, S, E) and stop logits (B, S) of S = ``max_sentences`` sentences, from
        uint8 images (B, H, W, 3) or from their :meth:`pooled` features (B, C)."""
        v = torch.relu(self.image_proj(self.pooled(images) if pooled is None else pooled))
        h = c = v.new_zeros(len(v), self.config.hidden_size)
        topics, stops = [], []
        for _ in range(self.config.max_sentences):
            h, c = self.sentence_rnn(v, (h, c))
            topics.append(torch.relu(self.topic(h)))
            stops.append(self.stop(h)[:, 0])
        return torch.stack(topics, dim=1), torch.stack(stops, dim=1)


def encode_paragraph(sentences: list[str], vocab: Vocabulary, config: ParagraphConfig) -> tuple[np.ndarray, int]:
    """(int64 (S, max_words + 2) token rows, number of real sentences) of one paragraph."""
    sentences = list(sentences)[: config.max_sentences]
    table = np.full((config.max_sentences, config.max_words + 2), PAD_ID, dtype=np.int64)
    table[: len(sentences)] = token_table(sentences, vocab, config.max_words)
    return table, len(sentences)


def paragraph_loss(model: ParagraphModel, images, tokens: np.ndarray, counts: np.ndarray, pooled=None):
    """(words CE, stop BCE) of a batch: uint8 images (B, H, W, 3) or pooled CNN features (B, C),
    tokens (B, S, T), counts (B,) real sentences per paragraph."""
    topics, stop_logits = model.sentences(images, pooled)
    counts_t = torch.as_tensor(counts, device=model.device)
    s_idx = torch.arange(topics.shape[1], device=model.device)
    real = s_idx[None, :] < counts_t[:, None]                        # (B, S)
    target = (s_idx[None, :] == counts_t[:, None] - 1).float()       # stop after the last sentence
    stop = F.binary_cross_entropy_with_logits(stop_logits[real], target[real])
    tok = torch.as_tensor(tokens, device=model.device)[real]        # (R, T)
    used = int((tok != PAD_ID).sum(dim=1).max())
    tok = tok[:, :used]
    logits = model.words(topics[real], tok)
    words = F.cross_entropy(logits.reshape(-1, logits.shape[-1]), tok[:, 1:].reshape(-1), ignore_index=PAD_ID)
    return words, stop


def train_paragraph(images, paragraphs: list[list[list[str]]], config: ParagraphConfig | None = None,
                    val=None, device=None, progress: bool = True, cnn_state: dict | None = None):
    """Train on uint8 (N, S, S, 3) images, each with a list of reference paragraphs (lists of sentences).

    ``cnn_state``: weights for the CNN to start from (a state dict of the same conv blocks, e.g.
    the shipped captioner's ``model.cnn.state_dict()``); with ``config.freeze_cnn`` the CNN stays
    as given and only the sentence and word RNNs learn. ``val`` = (images, paragraphs) adds a
    validation loss per epoch. Seeded by ``config.seed``.
    Returns the model (eval mode) and a history: per epoch ``train_loss`` (words + stop),
    ``val_loss``, ``epoch_s``; ``num_parameters``, ``vocab_size``.
    """
    config = config or ParagraphConfig()
    images = check_images(images)
    if len(paragraphs) != len(images) or any(len(p) == 0 for p in paragraphs):
        raise ValueError(f"need one non-empty list of paragraphs per image ({len(images)} images, "
                         f"{len(paragraphs)} lists)")
    seed_everything(config.seed)
    rng = np.random.default_rng(config.seed)
    vocab = Vocabulary.build((s for ps in paragraphs for p in ps for s in p), config.min_word_count)
    model = ParagraphModel(vocab, config).to(default_device(device))
    if cnn_state is not None:
        model.cnn.load_state_dict(cnn_state)
    frozen = config.freeze_cnn
    if frozen:
        model.cnn.requires_grad_(False)
        feats = pooled_features(model, images)
    tables = [[encode_paragraph(p, vocab, config) for p in ps] for ps in paragraphs]
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=config.lr,
                           weight_decay=config.weight_decay)
    history = {"train_loss": [], "val_loss": [], "epoch_s": [], "num_parameters": num_parameters(model),
               "vocab_size": len(vocab)}
    n = len(images)
    run = TrainingRun(None, {}, model, opt)  # the shipped file is written by tools/, not resumed

    def one_epoch(epoch: int, tick, history: dict) -> None:
        t0, total = time.perf_counter(), 0.0
        if frozen:
            model.cnn.eval()  # batch-norm statistics stay the given CNN's
        order = rng.permutation(n)
        for s in range(0, n, config.batch_size):
            b = order[s : s + config.batch_size]
            picks = [tables[i][int(rng.integers(len(tables[i])))] for i in b]
            tokens = np.stack([t for t, _ in picks])
            counts = np.array([c for _, c in picks])
            idx = torch.from_numpy(b)
            words, stop = (paragraph_loss(model, None, tokens, counts, pooled=feats[idx]) if frozen
                           else paragraph_loss(model, images[idx], tokens, counts))
            loss = words + config.stop_weight * stop
            total += optimizer_step(model, opt, loss, config.grad_clip) * len(b)
            tick()
        history["train_loss"].append(total / n)
        history["epoch_s"].append(time.perf_counter() - t0)

    held_out = (lambda: {"val_loss": evaluate_paragraph_loss(model, *val)}) if val is not None else None
    fit_epochs(run, config, history, one_epoch, held_out, "paragraphs", -(-n // config.batch_size), progress)
    return model.eval(), history


@torch.no_grad()
def pooled_features(model: ParagraphModel, images, batch: int = 512) -> torch.Tensor:
    """The CNN's pooled features (N, C) of uint8 images (N, H, W, 3), in eval mode."""
    was = model.cnn.training
    model.cnn.eval()
    out = torch.cat([model.pooled(images[s : s + batch]) for s in range(0, len(images), batch)])
    model.cnn.train(was)
    return out


@torch.no_grad()
def evaluate_paragraph_loss(model: ParagraphModel, images, paragraphs, batch: int = 256) -> float:
    """Words CE + stop BCE (weighted as in training) of every view's first reference paragraph."""
    images = check_images(images)
    was = model.training
    model.eval()
    total = 0.0
    for s in range(0, len(images), batch):
        picks = [encode_paragraph(ps[0], model.vocab, model.config) for ps in paragraphs[s : s + batch]]
        words, stop = paragraph_loss(model, images[s : s + batch], np.stack([t for t, _ in picks]),
                                     np.array([c for _, c in picks]))
        total += (words.item() + model.config.stop_weight * stop.item()) * len(picks)
    model.train(was)
    return total / max(len(images), 1)


@torch.no_grad()
def paragraph_sentences(model: ParagraphModel, images, batch: int = 256) -> list[list[str]]:
    """Greedy paragraphs of uint8 (N, H, W, 3) images: N lists of sentences (at least one each).

    Sentences are written until the first with p(stop) > 0.5; a sentence that repeats an earlier
    one of the same paragraph is dropped."""
    images = check_images(images)
    was = model.training
    model.eval()
    out: list[list[str]] = []
    for s in range(0, len(images), batch):
        topics, stop_logits = model.sentences(images[s : s + batch])
        b, n_s = stop_logits.shape
        stops = (torch.sigmoid(stop_logits) > 0.5).cpu().numpy()
        lengths = [next((k + 1 for k in range(n_s) if stops[i, k]), n_s) for i in range(b)]
        texts = decode_texts(model.words, model.vocab, topics.reshape(b * n_s, -1), model.config.max_words)
        for i in range(b):  # an empty or repeated sentence says nothing new: dropped
            said = list(dict.fromkeys(t for t in texts[i * n_s : i * n_s + lengths[i]] if t))
            out.append(said or [texts[i * n_s]])
    model.train(was)
    return out


def paragraph_texts(model: ParagraphModel, images, batch: int = 256) -> list[str]:
    """Greedy paragraphs as text: sentences joined by :func:`esd_lib.annotations.regions.join_sentences`."""
    return [join_sentences(p) for p in paragraph_sentences(model, images, batch)]


# ----------------------------------------------------------------------------- files
def save_paragraph(path, model: ParagraphModel, report: dict | None = None) -> None:
    """float16 weights + vocabulary + settings + ``report``, loadable with ``torch.load(weights_only=True)``."""
    save_model_file(path, model, FILE_FORMAT, FILE_VERSION, report)


def load_paragraph(path, device=None) -> tuple[ParagraphModel, dict]:
    """(model in eval mode, metadata) of a file of :func:`save_paragraph`; CheckpointError otherwise."""
    return load_model_file(path, ParagraphModel, ParagraphConfig, FILE_FORMAT, FILE_VERSION,
                           "python tools/train_paragraph.py", device=device)


# ----------------------------------------------------------------------------- describer
class ParagraphDescriber:
    """Paragraphs of a file written by :func:`save_paragraph`."""

    dense = False

    def __init__(self, path=DEFAULT_PARAGRAPH, batch: int = 256, device=None):
        self.model, _ = load_paragraph(path, device=device)
        self.batch = batch
        self.name = "paragraph"
        settings = {"decoding": "greedy", "max_sentences": self.model.config.max_sentences}
        self.key = describer_key(self.name, file_fingerprint(path), settings)

    def describe(self, images) -> list[Description]:
        """uint8 (N, H, W, 3) -> N paragraph descriptions (no regions)."""
        return [Description(t) for t in paragraph_texts(self.model, check_images(images), self.batch)]

    def __repr__(self) -> str:
        return f"ParagraphDescriber(key={self.key!r})"
