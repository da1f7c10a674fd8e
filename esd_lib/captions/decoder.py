"""A word decoder conditioned on one vector: the phrase and sentence decoders of the other describers.

Show and Tell (:mod:`esd_lib.captions.model`) feeds the image embedding to its LSTM as the first
input; the dense captioner feeds a **region** embedding the same way (DenseCap's recognition
network, Johnson et al. 2016) and the paragraph describer a **topic** vector of its sentence RNN
(Krause et al. 2017). :class:`WordDecoder` is that LSTM with its word embedding and output layer;
it decodes with the captioner's own greedy loop (:func:`esd_lib.captions.model.greedy_ids`).
Also here: the token tables of short texts (phrases, sentences) and their masked cross-entropy::

    dec = WordDecoder(len(vocab), embed=128, hidden=256)
    logits = dec(first, tokens)                 # teacher forcing, first (B, E), tokens (B, T)
    texts = decode_texts(dec, vocab, first, max_len=8)
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from esd_lib.captions.model import BOS_ID, EOS_ID, PAD_ID, Vocabulary, greedy_ids, word_step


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


__all__ = ["EOS_ID", "WordDecoder", "decode_texts", "token_table", "words_loss"]
