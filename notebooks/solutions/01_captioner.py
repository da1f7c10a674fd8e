"""Solutions of notebook 01's exercises (the captioner)."""
import torch
import torch.nn.functional as F

from esd_lib.describers.decoder import BOS_ID, EOS_ID, PAD_ID
from esd_lib.describers.show_and_tell import caption_images


def ex_01_1(table):
    return table["small run (this notebook)"]["CIDEr"] / table["shipped weights"]["CIDEr"]


def ex_01_2(model, images):
    return caption_images(model, images, method="beam")


@torch.no_grad()
def sample_caption(model, image, temperature=1.0, max_len=16):
    """notebook 01's greedy_caption, sampling each word from softmax(logits / temperature)."""
    _, state = model.lstm(model.encode_images(torch.as_tensor(image)[None]).unsqueeze(1))
    word, words = BOS_ID, []
    for _ in range(max_len):
        h, state = model.lstm(model.embed(torch.tensor([[word]])), state)
        logits = model.out(h[0, 0])
        logits[[PAD_ID, BOS_ID]] = -float("inf")
        word = int(torch.multinomial(F.softmax(logits / temperature, dim=-1), 1))
        if word == EOS_ID:
            break
        words.append(model.vocab.words[word])
    return " ".join(words)


def ex_01_3(model, images, bare=None):
    return sample_caption
