"""How smooth is the score field, and what predicts the views one step ahead? Writes a JSON file.

    .venv/bin/python benchmarks/bench_score_field.py [--preset quick] [--out benchmarks/results/score_field_quick.json]
    .venv/bin/python benchmarks/bench_score_field.py --variant "beam" --set describe.method=beam
    .venv/bin/python benchmarks/bench_score_field.py --references

A ``--variant`` (another describer, decoding or score setting, given by ``--set``) is written into
the preset's file under ``variants`` beside the default's figures: the field of each describer.
``--references`` scores every view with its first reference caption in place of the describer's
(:func:`esd_lib.scoring.scored_views.reference_scores`, the same detections and score): a
**privileged** describer, written from the ground-truth contents of the view, so its field is that
of a perfect captioner of the references' style; it is the variant "reference captions
(privileged)" unless ``--variant`` names it otherwise.

On the preset's train rooms and test rooms (all in units of each room's s_max):

* ``neighbour_corr``: the correlation of a view's score with its neighbour's after each move, each
  turn and each forward move then turn (:func:`esd_lib.agent.lookahead.neighbour_correlations`),
  pooled and per room category;
* ``within_k``: for every position, the best view within k = 1, 2, 3 moves (straight along one
  direction, and anywhere within k moves) against the best of the 8 the agent has seen there by
  looking around: the mean gain and how often it is positive;
* ``terms``: the same correlations of the score's two terms alone, the caption's match (sim)
  and the detector's richness |O|/N (what the field is made of);
* ``predictors``: R^2 on the look-ahead's targets (the 8 views one step forward from each view) of
  copying the seen heading, the neighbours' mean, a linear model on the seen eight, a linear model
  on the view's own score only (all one view holds of the scores), and the kit's trained network
  when a run's checkpoint is there (``--network``). The linear models are fitted on the train rooms
  without their selection positions.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from esd_lib.agent.actions import Move, action_index
from esd_lib.agent.lookahead import (
    SeenLinear,
    copy_seen_heading,
    lookahead_targets,
    neighbour_correlations,
    neighbours_mean,
    r_squared,
)
from esd_lib.agent.navigation import nav_graph
from esd_lib.agent.world import with_scores
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.paper import NUM_HEADINGS
from esd_lib.pipeline import load_worlds
from esd_lib.renders.views import views_file
from esd_lib.scoring.scored_views import reference_scores
from esd_lib.sim import room_category

FORWARD = action_index(Move.FORWARD, 0)
REFERENCES = "reference captions (privileged)"


def reference_worlds(worlds, config) -> list:
    """The worlds judged by their reference captions (privileged: written from the ground-truth
    contents, :func:`esd_lib.scoring.scored_views.reference_scores`), with the run's caption reading
    ``config.score`` and each world's own detections; renders and transitions shared."""
    return [with_scores(w, reference_scores(views_file(w.room_id, config.render, w.cache_dir).load(), w.scores,
                                            config.score)) for w in worlds]


def within_k(world, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per position: (best view along one straight direction within k moves, best view anywhere
    within k moves) minus the best of its own 8 headings, float64 (P,) each, in units of s_max."""
    s_max = float(world.score.max()) or 1.0
    score = world.score.reshape(-1, NUM_HEADINGS) / s_max  # (P, 8)
    seen = score.max(1)
    straight = np.full(len(score), -np.inf)
    for d in range(NUM_HEADINGS):
        view = np.arange(len(score)) * NUM_HEADINGS + d  # facing direction d, moving forward along it
        for _ in range(k):
            view = np.where(view >= 0, world.transitions[np.maximum(view, 0), FORWARD], -1)
            straight = np.maximum(straight, np.where(view >= 0, score.max(1)[np.maximum(view, 0) // 8], -np.inf))
    near = nav_graph(world.room).distances <= k  # (P, P) positions within k moves (itself included)
    anywhere = np.where(near, score.max(1)[None, :], -np.inf).max(1)
    return np.where(np.isfinite(straight), straight, seen) - seen, anywhere - seen


def single_view_linear(train):
    """A linear model of the 8 scores ahead on the view's own score alone (all that one view holds
    of the scores), fitted by least squares per column on ``train``: a (V, 8) predictor."""
    rows = [(np.c_[w.score, np.ones(w.num_viewpoints)], *lookahead_targets(w)) for w in train]
    a, y, ok = (np.concatenate(x) for x in zip(*rows))
    weights = np.stack([np.linalg.lstsq(a[ok[:, j]], y[ok[:, j], j], rcond=None)[0] for j in range(NUM_HEADINGS)], 1)
    return lambda w: (np.c_[w.score, np.ones(w.num_viewpoints)] @ weights).astype(np.float32)


def predictor_r2(worlds, predictors: dict) -> dict[str, float]:
    """R^2 of each predictor (world -> (V, 8)) on the look-ahead's valid targets, pooled, in s_max units."""
    out = {}
    for name, predict in predictors.items():
        pred, true = [], []
        for w in worlds:
            target, valid = lookahead_targets(w)
            s_max = float(w.score.max()) or 1.0
            pred.append(predict(w)[valid] / s_max)
            true.append(target[valid] / s_max)
        out[name] = round(r_squared(np.concatenate(pred), np.concatenate(true)), 3)
    return out


SHOWN = ("move forward", "move right", "move back", "turn 45", "turn 90", "forward, turn 45")


def term_correlations(worlds) -> dict:
    """:func:`neighbour_correlations` (the :data:`SHOWN` ones) of the caption term (sim) and the
    detector term (richness) alone, each in place of the score."""
    out = {}
    for name, term in (("caption match (sim)", "sim"), ("detector richness |O|/N", "richness")):
        proxies = [SimpleNamespace(transitions=w.transitions, score=np.asarray(getattr(w.scores, term), np.float64))
                   for w in worlds]
        corr = neighbour_correlations(proxies)
        out[name] = {k: round(corr[k], 3) for k in SHOWN}
    return out


def field(worlds, predictors) -> dict:
    """The study's figures on one set of rooms."""
    categories = sorted({room_category(w.room_id) for w in worlds})
    out = {"rooms": len(worlds),
           "neighbour_corr": {k: round(v, 3) for k, v in neighbour_correlations(worlds).items()},
           "terms": term_correlations(worlds),
           "neighbour_corr_by_category": {
               c: {k: round(v, 3) for k, v in neighbour_correlations(
                   [w for w in worlds if room_category(w.room_id) == c]).items()
                   if k in SHOWN}
               for c in categories},
           "within_k": {}}
    for k in (1, 2, 3):
        straight, anywhere = (np.concatenate(x) for x in zip(*(within_k(w, k) for w in worlds)))
        out["within_k"][str(k)] = {"straight_gain": round(float(straight.mean()), 4),
                                   "straight_beats_seen": round(float((straight > 1e-7).mean()), 3),
                                   "anywhere_gain": round(float(anywhere.mean()), 4),
                                   "anywhere_beats_seen": round(float((anywhere > 1e-7).mean()), 3)}
    out["predictors_R2"] = predictor_r2(worlds, predictors)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--network", default=None,
                        help="a look-ahead checkpoint to compare "
                             "(default: runs/<preset>/checkpoints/kit_lookahead/seed0/best.pt)")
    parser.add_argument("--out", default=None)
    parser.add_argument("--variant", default=None, help="name of a variant (with --set), kept under 'variants'")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--references", action="store_true",
                        help=f"score each view with its first reference caption (privileged; variant {REFERENCES!r})")
    args = parser.parse_args()
    if args.references and not args.variant:
        args.variant = REFERENCES
    import torch

    torch.set_num_threads(1)
    out = Path(args.out or REPO / "benchmarks" / "results" / f"score_field_{args.preset}.json")
    config = load_config(args.preset, args.overrides)
    train, test = load_worlds(config, "train"), load_worlds(config, "valtest")
    if args.references:
        train, test = reference_worlds(train, config), reference_worlds(test, config)
    predictors = {"copy the seen heading": lambda w: copy_seen_heading(w)[0],
                  "neighbours' mean": neighbours_mean,
                  "linear on the seen eight": SeenLinear.fit(train),
                  "linear on the view's own score": single_view_linear(train)}
    network = Path(args.network or REPO / "runs" / args.preset / "checkpoints" / "kit_lookahead" / "seed0" / "best.pt")
    if network.exists() and not args.variant:  # the network learned the default describer's scores
        from esd_lib.agent.lookahead import predict_lookahead
        from esd_lib.train.lookahead import load_lookahead

        net = load_lookahead(network, "cpu")
        predictors[f"network ({network.relative_to(REPO) if network.is_relative_to(REPO) else network})"] = \
            lambda w: predict_lookahead(net, w)
    result = {"preset": args.preset, "train rooms": field(train, predictors), "test rooms": field(test, predictors)}
    if args.variant:  # kept beside the default's figures, which stay as they are
        base = json.loads(out.read_text()) if out.exists() else {"preset": args.preset}
        described = {"describer": "the first reference caption of each view (privileged)"} if args.references else {}
        base.setdefault("variants", {})[args.variant] = {"overrides": args.overrides, **described, **result}
        result = base
    elif out.exists() and "variants" in json.loads(out.read_text()):  # the default re-run keeps the variants
        result["variants"] = json.loads(out.read_text())["variants"]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    shown = result["variants"][args.variant] if args.variant else result
    print(json.dumps({k: {"forward": v["neighbour_corr"]["move forward"], "R2": v["predictors_R2"]}
                      for k, v in shown.items() if isinstance(v, dict) and "neighbour_corr" in v}, indent=1))


if __name__ == "__main__":
    main()
