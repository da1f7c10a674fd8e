"""Which learned agent beats looking around? One training per variant, judged on the train rooms'
selection starts and reported on the test starts. Writes a JSON file and prints one line per variant.

    .venv/bin/python benchmarks/bench_agent_study.py [--preset quick] [--out benchmarks/results/agent_study_quick.json]

The agent is *Learned look-ahead* (:mod:`esd_lib.agent.lookahead`): look around, then one step to the
neighbouring view its network predicts best, back if it is worse, STOP. Variants change one ingredient
of the run configuration's ``lookahead`` settings (input, epochs) or the training rooms (rooms the
generator makes beyond the paper's ids, never val/test ones); the acting margin is chosen per variant
on the selection starts among ``--margins``, and every variant is judged on the preset's own train
rooms' selection starts. Two rows bound the design: the plan with the true scores ahead (privileged:
what a perfect network would reach) and stepping to a random neighbour (a network that learned nothing).
A margin of -1 means "always make the step" (the agent comes back when the view reached is worse).
What limits the design is measured too (``diagnostics``): how well the score of a view predicts the
score one step forward (the correlation of neighbouring views' scores), and how well the chosen
variant's network predicts the scores ahead on the test rooms (correlation and R^2).
Every variant stands beside *Look around* on the same starts: the paired room-clustered difference
with its 95 % interval (``esd_lib.evaluation.statistics``). The row called "Learned (kit recipe)" is
the variant with the best selection SoL/s_max. Beside the network's variants stand two rows of
*Look around, then probe* (:mod:`esd_lib.agent.lookahead`): look around, then visit the views one step
away best predicted first within a budget of actions (chosen on the selection starts among
``--budgets``), the predictions copied from the seen heading or made by a linear model on the seen
eight (fitted on the train rooms, their selection positions left out).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from esd_lib.agent.episodes import run_episodes
from esd_lib.agent.lookahead import (
    LookaheadPolicy,
    ProbePolicy,
    SeenLinear,
    copy_seen_heading,
    look_ahead,
    lookahead_targets,
    neighbour_correlations,
    predict_lookahead,
    r_squared,
)
from esd_lib.agent.yardsticks import LookAroundClimbPolicy, LookAroundPolicy, PlannedPolicy
from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.evaluation.statistics import paired_difference
from esd_lib.evaluation.table import evaluation_starts
from esd_lib.paper import GAMMA
from esd_lib.pipeline import load_worlds
from esd_lib.train.lookahead import train_lookahead

VARIANTS = {  # name -> overrides of the run configuration
    "look-ahead, RGB+Segm.": ["lookahead.variant=rgb+segm"],
    "look-ahead, RGB": ["lookahead.variant=rgb"],
    "look-ahead, Segm.": ["lookahead.variant=segm"],
    "look-ahead, half the epochs": ["lookahead.epochs=4"],
    "look-ahead, +2 generated train rooms per category": ["extra_train_per_category=2"],
}


def figures(episodes, reference) -> dict:
    """SoL/s_max, NoS, in_band and the paired difference against ``reference`` (same starts)."""
    ratio, ref = episodes.sol / episodes.s_max, reference.sol / reference.s_max
    d = paired_difference(ratio, ref, episodes.world_index, "variant", "Look around")
    if ratio is ref or np.array_equal(ratio, ref):  # the reference itself: no interval to give
        d = dataclasses.replace(d, low=0.0, high=0.0)
    return {"SoL/s_max": round(float(ratio.mean()), 4), "NoS": round(float(episodes.nos.mean()), 2),
            "in_band": round(float((episodes.sol >= GAMMA * episodes.s_max - 1e-7).mean()), 4),
            "over_look_around": round(d.diff, 4), "interval": [round(d.low, 4), round(d.high, 4)],
            "verdict": d.verdict}


def score_field(worlds, net=None) -> dict:
    """How predictable the scores one step ahead are in ``worlds``, in units of each room's s_max:
    the correlation of a view's score with each neighbour's (every move, every turn, forward then
    each turn; :func:`esd_lib.agent.lookahead.neighbour_correlations`), the R^2 on the look-ahead's
    targets of copying the score already seen at the same absolute heading, and (with ``net``) the
    correlation and R^2 of the network's predictions."""
    pred, copy, true = [], [], []
    for w in worlds:
        target, valid = lookahead_targets(w)
        guess, _ = copy_seen_heading(w)
        s_max = float(w.score.max()) or 1.0
        true.append(target[valid] / s_max)
        copy.append(guess[valid] / s_max)
        if net is not None:
            pred.append(predict_lookahead(net, w)[valid] / s_max)
    t = np.concatenate(true)
    out = {"neighbour_corr": {k: round(c, 3) for k, c in neighbour_correlations(worlds).items()},
           "copy_seen_heading_R2": round(r_squared(np.concatenate(copy), t), 3)}
    if net is not None:
        p = np.concatenate(pred)
        out.update({"prediction_corr": round(float(np.corrcoef(p, t)[0, 1]), 3),
                    "prediction_R2": round(r_squared(p, t), 3)})
    return out


def probe_rows(train_worlds, select, look, test_worlds, test, reference, budgets) -> dict:
    """The rows of *Look around, then probe* with two predictors, each budget chosen on ``select``
    (fewest actions on ties) and reported on ``test``."""
    predictors = {"look around, then probe (copy the seen heading)": lambda w: copy_seen_heading(w)[0],
                  "look around, then probe (linear on the seen eight)": SeenLinear.fit(train_worlds)}
    rows = {}
    for name, predictor in predictors.items():
        by_budget = {b: figures(run_episodes(ProbePolicy(predictor, b), train_worlds, select), look) for b in budgets}
        budget = max(budgets, key=lambda b: (by_budget[b]["SoL/s_max"], -b))
        rows[name] = {"budget": budget, "selection": by_budget[budget],
                      "selection_by_budget": {str(b): f for b, f in by_budget.items()},
                      "test": figures(run_episodes(ProbePolicy(predictor, budget), test_worlds, test), reference)}
        print(json.dumps({"variant": name, **{k: rows[name][k] for k in ("budget", "selection", "test")}}), flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--only", nargs="+", default=None, help="variant names to run")
    parser.add_argument("--margins", type=float, nargs="+", default=[-1.0, 0.0, 0.05],
                        help="acting margins to choose from on the selection starts (-1: always step)")
    parser.add_argument("--budgets", type=int, nargs="+", default=[9, 10],
                        help="action budgets of the probing agent to choose from on the selection starts")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = Path(args.out or REPO / "benchmarks" / "results" / f"agent_study_{args.preset}.json")
    base = load_config(args.preset)
    test_worlds = load_worlds(base, "valtest")
    test = evaluation_starts(test_worlds, "test")
    reference = {"test": run_episodes(LookAroundPolicy(), test_worlds, test)}
    base_train = load_worlds(base, "train")
    select = evaluation_starts(base_train, "select")  # every variant is judged on the same selection starts
    look = run_episodes(LookAroundPolicy(), base_train, select)
    rows = {"Look around": {"test": figures(reference["test"], reference["test"])},
            "Look around + climb": {"test": figures(run_episodes(LookAroundClimbPolicy(), test_worlds, test),
                                                    reference["test"])}}
    # what the look-ahead design can reach: the true scores ahead (privileged), and random guesses
    truth = {id(w): lookahead_targets(w)[0] for w in test_worlds}
    rng = np.random.default_rng(0)
    # random predictions above every score: the agent always steps, to a neighbour drawn at random
    guess = {id(w): 10 + rng.random((w.num_viewpoints, 8)).astype(np.float32) for w in test_worlds}
    for name, table in (("look-ahead with the true scores ahead (privileged)", truth),
                        ("look-ahead stepping to a random neighbour", guess)):
        policy = PlannedPolicy(lambda w, v, t=table: look_ahead(w, v, t[id(w)]), name)
        rows[name] = {"test": figures(run_episodes(policy, test_worlds, test), reference["test"])}
    nets = {}
    for name, overrides in VARIANTS.items():
        if args.only and name not in args.only:
            continue
        config = load_config(args.preset, overrides + ["lookahead.progress=false"])
        train_worlds = load_worlds(config, "train")
        t0 = time.perf_counter()
        folder = REPO / "runs" / f"agent_study_{args.preset}" / name.replace(" ", "_").replace(",", "")
        net, history = train_lookahead(train_worlds, train_worlds, evaluation_starts(train_worlds, "select"),
                                       config.lookahead, run_dir=folder, policy=config.policy)
        seconds = time.perf_counter() - t0
        by_margin = {m: figures(run_episodes(LookaheadPolicy(net, m), base_train, select), look)
                     for m in args.margins}
        margin = max(args.margins, key=lambda m: (by_margin[m]["SoL/s_max"], -by_margin[m]["NoS"]))
        row = {"overrides": overrides, "train_rooms": len(train_worlds), "margin": margin,
               "selection": by_margin[margin], "selection_by_margin": {str(m): f for m, f in by_margin.items()},
               "test": figures(run_episodes(LookaheadPolicy(net, margin), test_worlds, test), reference["test"]),
               "train_seconds": round(sum(history["seconds"]), 1), "seconds_this_run": round(seconds, 1),
               "epochs": history["epoch"][-1] if history["epoch"] else None}
        rows[name], nets[name] = row, net
        print(json.dumps({"variant": name, **{k: row[k] for k in ("margin", "selection", "test", "train_seconds")}}),
              flush=True)
    rows |= probe_rows(base_train, select, look, test_worlds, test, reference["test"], args.budgets)
    learned = [n for n in rows if "selection" in rows[n] and "budget" not in rows[n]]
    chosen = max(learned, key=lambda n: rows[n]["selection"]["SoL/s_max"]) if learned else None
    diagnostics = {"train rooms": score_field(base_train),
                   "test rooms": score_field(test_worlds, nets.get(chosen))}  # the chosen network's predictions
    best = max((n for n in rows if "selection" in rows[n]), key=lambda n: rows[n]["selection"]["SoL/s_max"])
    result = {"preset": args.preset, "test_starts": int(len(test)), "chosen": chosen, "best_on_selection": best,
              "Learned (kit recipe)": rows[chosen] if chosen else None, "rows": rows, "diagnostics": diagnostics}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({"chosen": chosen, "diagnostics": diagnostics, "out": str(out)}))


if __name__ == "__main__":
    main()
