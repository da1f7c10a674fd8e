"""The describers' one text decoder: the vocabulary, the word-decoding step and greedy loop, and the
word decoder conditioned on one vector that the phrase and sentence decoders of the other describers use.

:class:`Vocabulary` maps words (:func:`esd_lib.lexicon.tokenize`) to ids; :func:`word_step` is one step
of an embedding + LSTM + output decoder and :func:`greedy_ids` its greedy loop, shared by every model.
Show and Tell (:mod:`esd_lib.describers.show_and_tell`) feeds the image embedding to its LSTM as the first
input; the dense captioner feeds a **region** embedding the same way (DenseCap's recognition
network, Johnson et al. 2016) and the paragraph describer a **topic** vector of its sentence RNN
(Krause et al. 2017). :class:`WordDecoder` is that LSTM with its word embedding and output layer;
it decodes with the captioner's own greedy loop (:func:`greedy_ids`).
Also here: the token tables of short texts (phrases, sentences) and their masked cross-entropy::

    dec = WordDecoder(len(vocab), embed=128, hidden=256)
    logits = dec(first, tokens)                 # teacher forcing, first (B, E), tokens (B, T)
    texts = decode_texts(dec, vocab, first, max_len=8)
"""
from __future__ import annotations

from collections import Counter
from typing import Iterable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.lexicon import tokenize

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(4)


# ----------------------------------------------------------------------------- vocabulary
class Vocabulary:
    """Word <-> id table; ids 0..3 are ``<pad>``, ``<bos>``, ``<eos>``, ``<unk>``."""

    def __init__(self, words: Sequence[str]):
        words = list(words)
        if tuple(words[:4]) != SPECIALS:
            raise ValueError(f"a vocabulary must start with {SPECIALS}, got {words[:4]}")
        if len(set(words)) != len(words):
            raise ValueError("duplicate words in vocabulary")
        self.words = words
        self.index = {w: i for i, w in enumerate(words)}

    @classmethod
    def build(cls, captions: Iterable[str], min_count: int = 1) -> "Vocabulary":
        """Words seen at least ``min_count`` times, most frequent first (ties alphabetical)."""
        counts = Counter(w for c in captions for w in tokenize(c))
        kept = sorted((w for w, n in counts.items() if n >= min_count), key=lambda w: (-counts[w], w))
        return cls([*SPECIALS, *kept])

    def __len__(self) -> int:
        return len(self.words)

    def __eq__(self, other) -> bool:
        return isinstance(other, Vocabulary) and self.words == other.words

    def encode(self, caption: str) -> list[int]:
        """Word ids of ``caption`` (no ``<bos>``/``<eos>``); unknown words -> ``<unk>``."""
        return [self.index.get(w, UNK_ID) for w in tokenize(caption)]

    def decode(self, ids: Iterable[int]) -> str:
        """The words of ``ids`` up to the first ``<eos>``, ``<pad>``/``<bos>`` skipped."""
        out = []
        for i in ids:
            i = int(i)
            if i == EOS_ID:
                break
            if i not in (PAD_ID, BOS_ID):
                out.append(self.words[i])
        return " ".join(out)

    def to_json(self) -> list[str]:
        return list(self.words)

    @classmethod
    def from_json(cls, words: list[str]) -> "Vocabulary":
        return cls(words)


# ----------------------------------------------------------------------------- decoding
def word_step(embed: nn.Embedding, lstm: nn.LSTM, out: nn.Linear, tokens: torch.Tensor, state):
    """One step of an embedding + LSTM + output word decoder (the captioner's and
    :class:`WordDecoder`'s): tokens (B,) -> (log-probabilities (B, V), state)."""
    h, state = lstm(embed(tokens).unsqueeze(1), state)
    logp = F.log_softmax(out(h[:, 0]), dim=-1)
    # Never emit <pad> or <bos>: they are not words.
    logp[:, PAD_ID] = -float("inf")
    logp[:, BOS_ID] = -float("inf")
    return logp, state


@torch.no_grad()
def greedy_ids(model, images: torch.Tensor, max_len: int) -> torch.Tensor:
    """Greedy word ids (B, <= max_len); after <eos> a row holds <pad>.

    ``model`` is any decoder with ``start(inputs) -> state``, ``step(tokens, state)`` and
    ``device`` (the captioner, or the :class:`WordDecoder` below).
    """
    state = model.start(images)
    b = len(images)
    tokens = torch.full((b,), BOS_ID, dtype=torch.long, device=model.device)
    done = torch.zeros(b, dtype=torch.bool, device=model.device)
    out = []
    for _ in range(max_len):
        logp, state = model.step(tokens, state)
        tokens = logp.argmax(dim=-1).masked_fill(done, PAD_ID)
        out.append(tokens)
        done |= tokens == EOS_ID
        if done.all():
            break
    return torch.stack(out, dim=1)


# ----------------------------------------------------------------------------- word decoder
class WordDecoder(nn.Module):
    """Embedding + LSTM + output layer; the conditioning vector is the LSTM's first input."""

    def __init__(self, vocab_size: int, embed: int, hidden: int, dropout: float = 0.2):
        super().__init__()
        self.embed = nn.Embedding(vocab_size, embed, padding_idx=PAD_ID)
        self.lstm = nn.LSTM(embed, hidden, batch_first=True)
        self.drop = nn.Dropout(dropout)
        self.out = nn.Linear(hidden, vocab_size)

    @property
    def device(self) -> torch.device:
        return self.out.weight.device

    def forward(self, first: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Teacher-forced logits (B, T-1, V): inputs [first, <bos>, w1, ..], targets tokens[:, 1:]."""
        words = self.embed(tokens[:, :-1])
        h, _ = self.lstm(self.drop(torch.cat([first.unsqueeze(1), words], dim=1)))
        return self.out(self.drop(h[:, 1:]))

    def start(self, first: torch.Tensor):
        """LSTM state after reading the conditioning vectors (B, E)."""
        _, state = self.lstm(first.unsqueeze(1))
        return state

    def step(self, tokens: torch.Tensor, state):
        """One greedy step: tokens (B,) -> (log-probabilities (B, V), state); never <pad>/<bos>."""
        return word_step(self.embed, self.lstm, self.out, tokens, state)


def token_table(texts: Sequence[str], vocab: Vocabulary, max_len: int) -> np.ndarray:
    """int64 (N, max_len + 2): rows <bos> w1..wn <eos> <pad>.., words cut to ``max_len``."""
    table = np.full((len(texts), max_len + 2), PAD_ID, dtype=np.int64)
    for i, text in enumerate(texts):
        ids = [BOS_ID, *vocab.encode(text)[:max_len], EOS_ID]
        table[i, :len(ids)] = ids
    return table


def words_loss(decoder: WordDecoder, first: torch.Tensor, tokens: np.ndarray | torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over the non-pad target words (trailing all-pad columns dropped)."""
    tokens = torch.as_tensor(tokens, device=decoder.device)
    used = int((tokens != PAD_ID).sum(dim=1).max())
    tokens = tokens[:, :used]
    logits = decoder(first, tokens)
    return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), tokens[:, 1:].reshape(-1), ignore_index=PAD_ID)


@torch.no_grad()
def decode_texts(decoder: WordDecoder, vocab: Vocabulary, first: torch.Tensor, max_len: int) -> list[str]:
    """Greedy texts of the conditioning vectors ``first`` (B, E)."""
    if len(first) == 0:
        return []
    return [vocab.decode(row) for row in greedy_ids(decoder, first, max_len).tolist()]
