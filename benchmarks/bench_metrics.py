"""METEOR and the full caption metrics: one batch run per corpus against pycocoevalcap's process.

    .venv/bin/python benchmarks/bench_metrics.py [--candidates 600]

Scores a deterministic corpus of templated room captions (5 references per candidate)
three ways and prints one JSON line of seconds:

* ``meteor_new_s``: ``caption_metrics.meteor_score`` -- one ``java -jar meteor-1.5.jar``
  batch run, JVM start-up and table loading included;
* ``meteor_pycocoevalcap_s``: pycocoevalcap's ``Meteor()`` -- starting its persistent
  ``-stdio`` process plus one ``compute_score``; ``meteor_pycocoevalcap_warm_s`` is a second
  ``compute_score`` on the same, already started process (what a long-lived process buys);
* ``all_metrics_new_s``: ``caption_metrics`` with all seven metrics, PTB tokenisation included.

Both METEOR runs score the same PTB tokens (tokenised untimed beforehand); ``meteor_abs_diff``
is how far their corpus scores differ.

measured 2026-12-15 (2 vCPUs shared with other work, load ~2.7, OpenJDK 17.0.15, first run):
{"candidates": 600, "meteor_new_s": 13.96, "meteor_pycocoevalcap_s": 13.49, "meteor_pycocoevalcap_warm_s": 0.51,
"all_metrics_new_s": 11.53, "meteor_abs_diff": 0.0}
JVM start-up and METEOR's tables dominate both cold runs (a second run gave 8.35 s and 8.47 s), so a
persistent process only pays off when one process scores many corpora.
"""
from __future__ import annotations

import argparse
import itertools
import json
import time

from pycocoevalcap.meteor.meteor import Meteor

from esd_lib.evaluation.caption_metrics import caption_metrics, meteor_score, ptb_tokenize

ROOMS = ("kitchen", "bedroom", "living room", "bathroom", "office", "hallway")
OBJECTS = ("couch", "tv", "bed", "lamp", "table", "chair", "sink", "toilet", "fridge", "stove", "desk", "mirror")
ADJECTIVES = ("small", "large", "bright", "cozy", "white", "wooden")
TEMPLATES = (
    "a {adj} {room} with a {a} and a {b}",
    "a {a} next to a {b} in a {room}",
    "the {room} has a {adj} {a}",
    "a {adj} {a} beside the {b}, near a window.",
    "There is a {a} and a {b} in this {room}",
    "a {room} with {adj} walls and a {a}",
)


def corpus(n: int) -> tuple[dict[str, list[str]], dict[str, str]]:
    """``n`` candidates with 5 references each, filled in from the templates in a fixed order."""
    fills = itertools.cycle(itertools.product(ROOMS, itertools.permutations(OBJECTS, 2), ADJECTIVES))
    refs, cands = {}, {}
    for i in range(n):
        captions = []
        for k in range(6):
            room, (a, b), adj = next(fills)
            captions.append(TEMPLATES[(i + k) % len(TEMPLATES)].format(room=room, a=a, b=b, adj=adj))
        refs[f"view_{i:04d}"], cands[f"view_{i:04d}"] = captions[:5], captions[5]
    return refs, cands


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=600)
    n = parser.parse_args().candidates
    refs, cands = corpus(n)
    tokens = ptb_tokenize({**{("ref", i): refs[i] for i in refs}, **{("cand", i): [cands[i]] for i in refs}})
    gts = {i: tokens[("ref", i)] for i in refs}
    res = {i: tokens[("cand", i)] for i in refs}

    start = time.perf_counter()
    new, _ = meteor_score(gts, res)
    meteor_new_s = time.perf_counter() - start

    start = time.perf_counter()
    meteor = Meteor()
    old, _ = meteor.compute_score(gts, res)
    meteor_old_s = time.perf_counter() - start
    start = time.perf_counter()
    meteor.compute_score(gts, res)
    meteor_old_warm_s = time.perf_counter() - start
    del meteor  # its __del__ kills the Java process

    start = time.perf_counter()
    caption_metrics(refs, cands)
    all_new_s = time.perf_counter() - start

    print(json.dumps({"candidates": n, "meteor_new_s": round(meteor_new_s, 2),
                      "meteor_pycocoevalcap_s": round(meteor_old_s, 2),
                      "meteor_pycocoevalcap_warm_s": round(meteor_old_warm_s, 2),
                      "all_metrics_new_s": round(all_new_s, 2), "meteor_abs_diff": abs(new - old)}))


if __name__ == "__main__":
    main()
