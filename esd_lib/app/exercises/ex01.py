"""The exercises of notebook 01, the captioner: each a judge registered with its hints."""
from __future__ import annotations

import numpy as np

from esd_lib.app.exercises_registry import as_float, exercise
from esd_lib.config import ScoreConfig
from esd_lib.core.runtime import seed_everything
from esd_lib.describers.show_and_tell import caption_images
from esd_lib.scoring.matching import noun_terms


@exercise("01.1", "the small run's CIDEr as a fraction of the shipped weights'",
          "table[name]['CIDEr'] for both rows of the table printed above")
def _01_1(answer, table):
    small = table["small run (this notebook)"]["CIDEr"]
    shipped = table["shipped weights"]["CIDEr"]
    ratio = small / shipped
    if abs(as_float(answer) - ratio) < 0.01:
        return True, f"{small:.3f} / {shipped:.3f} = {ratio:.2f} of the shipped CIDEr after this many epochs"
    return False, f"{as_float(answer):.3f} is not small / shipped CIDEr"


@exercise("01.2", "the beam-search captions of the given views",
          "caption_images(model, images, method='beam'); then count the object nouns (noun_terms) of each")
def _01_2(answer, model, images):
    beam = caption_images(model, images, method="beam")
    if list(answer) != beam:
        return False, "these are not the beam captions of the views (greedy ones?)"
    greedy = caption_images(model, images)
    nb = sum(len(noun_terms(c, ScoreConfig())) for c in beam)
    ng = sum(len(noun_terms(c, ScoreConfig())) for c in greedy)
    return True, (f"beam names {nb} object nouns over {len(beam)} views, greedy {ng}; "
                  f"{sum(b != g for b, g in zip(beam, greedy))} captions differ")


@exercise("01.3", "a sampling decoder sample_caption(model, image, temperature) (torch.multinomial)",
          "greedy_caption with word = torch.multinomial(F.softmax(logits / temperature, -1), 1); near temperature "
          "0 it must give the greedy caption")
def _01_3(answer, model, images, bare=None):
    greedy = caption_images(model, images)
    seed_everything(0)
    cold = [answer(model, im, 1e-4) for im in images]
    if cold != greedy:
        return False, "at temperature 1e-4 your sampler should give the greedy captions"
    bare = images if bare is None else bare
    seed_everything(0)
    hot = [answer(model, im, 1.0) for im in bare for _ in range(5)]
    if not all(isinstance(c, str) for c in hot):
        return False, "captions must be strings"
    named = np.mean([bool(noun_terms(c, ScoreConfig())) for c in hot])
    return True, f"near 0 it is greedy; at temperature 1, {named:.0%} of {len(hot)} sampled captions name an object"
