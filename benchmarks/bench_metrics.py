"""METEOR and the full caption metrics: our Java runs against pycocoevalcap's process.

    .venv/bin/python benchmarks/bench_metrics.py [--candidates 600] [--corpora 8] [--corpus-candidates 400]

Scores a deterministic corpus of templated room captions (5 references per candidate)
several ways and prints one JSON line of seconds:

* ``meteor_new_s``: ``caption_metrics.meteor_score`` -- one ``java -jar meteor-1.5.jar -stdio``
  process fed every SCORE line, then the EVAL line, then EOF; JVM start-up and table loading
  included;
* ``meteor_pycocoevalcap_s``: pycocoevalcap's ``Meteor()`` -- starting its persistent
  ``-stdio`` process plus one ``compute_score``; ``meteor_pycocoevalcap_warm_s`` is a second
  ``compute_score`` on the same, already started process (what a long-lived process buys);
* ``all_metrics_new_s``: ``caption_metrics`` with all seven metrics, PTB tokenisation included;
* ``many_s``: ``caption_metrics_many`` of ``corpora`` corpora of ``corpus_candidates``
  candidates each (the same references, each corpus its own candidates, like the rows of the
  results table), all seven metrics: one PTB run and one METEOR process in all;
  ``one_by_one_s``: the same corpora in one ``caption_metrics`` call each;
  ``many_equal``: whether both gave exactly the same numbers.

Both METEOR runs score the same PTB tokens (tokenised untimed beforehand); ``meteor_abs_diff``
is how far their corpus scores differ.

measured 2026-12-15 (2 vCPUs shared with other work, load ~5-6, OpenJDK 17.0.15):
{"candidates": 600, "meteor_new_s": 15.87, "meteor_pycocoevalcap_s": 14.68, "meteor_pycocoevalcap_warm_s": 1.06,
"all_metrics_new_s": 18.68, "meteor_abs_diff": 0.0, "corpora": 8, "corpus_candidates": 400, "many_s": 22.88,
"one_by_one_s": 121.59, "many_equal": true}
JVM start-up and METEOR's tables dominate every cold run (the warm compute_score takes ~1 s), so
eight table rows in one ``caption_metrics_many`` call, one METEOR start-up in all, take about a
fifth of eight ``caption_metrics`` calls, with the very same numbers.
"""
from __future__ import annotations

import argparse
import itertools
import json
import time

from pycocoevalcap.meteor.meteor import Meteor

from esd_lib.evaluation.caption_metrics import caption_metrics, caption_metrics_many, meteor_score, ptb_tokenize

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


def table_corpora(k: int, n: int) -> dict[str, tuple[dict[str, list[str]], dict[str, str]]]:
    """``k`` corpora on the references of :func:`corpus` ``(n)``: corpus ``m`` gives view ``i``
    the candidate of view ``i + m``, so that their scores differ like methods' do."""
    refs, cands = corpus(n)
    ids = list(refs)
    return {f"method_{m}": (refs, {i: cands[ids[(j + m) % n]] for j, i in enumerate(ids)}) for m in range(k)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=600)
    parser.add_argument("--corpora", type=int, default=8)
    parser.add_argument("--corpus-candidates", type=int, default=400)
    args = parser.parse_args()
    n = args.candidates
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

    corpora = table_corpora(args.corpora, args.corpus_candidates)
    start = time.perf_counter()
    many = caption_metrics_many(corpora)
    many_s = time.perf_counter() - start
    start = time.perf_counter()
    one_by_one = {name: caption_metrics(refs, cands) for name, (refs, cands) in corpora.items()}
    one_by_one_s = time.perf_counter() - start

    print(json.dumps({"candidates": n, "meteor_new_s": round(meteor_new_s, 2),
                      "meteor_pycocoevalcap_s": round(meteor_old_s, 2),
                      "meteor_pycocoevalcap_warm_s": round(meteor_old_warm_s, 2),
                      "all_metrics_new_s": round(all_new_s, 2), "meteor_abs_diff": abs(new - old),
                      "corpora": args.corpora, "corpus_candidates": args.corpus_candidates,
                      "many_s": round(many_s, 2), "one_by_one_s": round(one_by_one_s, 2),
                      "many_equal": many == one_by_one}))


if __name__ == "__main__":
    main()
