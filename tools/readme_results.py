"""Rewrite the README's quick-preset results and the look-ahead and timings sections of docs/results.md
from the files a run wrote.

    .venv/bin/python tools/readme_results.py [--run runs/quick]

Reads ``<run>/results.json`` and ``results_meta.json`` (notebook 06) and
``benchmarks/results/agent_study_{quick,paper}.json`` (benchmarks/bench_agent_study.py) and
``<run>/timings.json`` (every reproduce), and replaces the section "### Results table, quick
preset" of README.md and the sections "### Learned look-ahead ..." and "### Measured times, quick
preset" of docs/results.md (``SECTIONS`` says which file holds which), so every number there is one
the kit printed. Prints the sections it rewrote.
"""
from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

from esd_lib.config import load_config
from esd_lib.core.cache import REPO
from esd_lib.core.timings import TIMINGS, slowest_cells
from esd_lib.evaluation.methods import LEARNED_METHODS, REGISTRY, YARDSTICKS
from esd_lib.evaluation.table import COMPACT_COLUMNS, METHODS, compact_markdown
from esd_lib.reproduce import notebook_series

#: Each generated section's heading (the start of its line) and the file that holds it, from the repository root.
SECTIONS = {"### Results table, quick preset": "README.md",
            "### Results table, paper preset": "README.md",
            "### Learned look-ahead": "docs/results.md",
            "### The score field": "docs/results.md",
            "### Measured times, quick preset": "docs/results.md"}
KIT = "Learned (kit recipe)"
PROBE = "Look around, then probe"


def interval(c: dict) -> str:
    return f"{c['diff']:+.4f} [{c['low']:+.4f}, {c['high']:+.4f}]"


def standing(results: dict, meta: dict) -> list[str]:
    """One line per yardstick: which learned rows hold over it, tie with it, or are below it."""
    learned = [m for m in LEARNED_METHODS if m in results and REGISTRY[m].in_table]
    pairs = {(c["better"], c["worse"]): c for c in meta["comparisons"]}
    lines = []
    for y in YARDSTICKS:
        groups = {v: [m for m in learned if pairs[(m, y)]["verdict"] == v] for v in ("holds", "tie", "broken")}
        said = [f"{v} for {', '.join(ms)}" for v, ms in groups.items() if ms]
        lines.append(f"- over {y}: " + "; ".join(said) + ".")
    return lines


def check_results(path: Path, results: dict, meta: dict) -> None:
    """SystemExit (one line naming the row) unless every row of the table is in ``results`` with
    finite numbers in the columns the README shows, and ``meta`` holds the comparisons and the
    IL+RL selection the text quotes: a missing row or a NaN never reaches the README."""
    for m in METHODS:
        row = results.get(m)
        if not isinstance(row, dict):
            raise SystemExit(f"{path} has no row {m!r}: rerun notebook 06 (--only 06) to remake the table")
        bad = [k for k in COMPACT_COLUMNS if k in row and not _finite(row[k])]
        if bad:
            raise SystemExit(f"{path}: row {m!r} holds NaN, infinite or non-numbers in {bad}; the README "
                             "is not rewritten from it")
    pairs = {(c.get("better"), c.get("worse")) for c in meta.get("comparisons", [])}
    wanted = [(m, y) for m in LEARNED_METHODS if REGISTRY[m].in_table for y in YARDSTICKS]
    missing = [p for p in wanted if p not in pairs]
    if missing:
        raise SystemExit(f"{path.parent / 'results_meta.json'} has no comparison of {missing[0][0]!r} with "
                         f"{missing[0][1]!r}: rerun notebook 06 (--only 06)")
    if not any(s.get("method") == "IL+RL (RGB+Segm.)" for s in meta.get("rl_selection", [])):
        raise SystemExit(f"{path.parent / 'results_meta.json'} has no rl_selection of 'IL+RL (RGB+Segm.)': "
                         "rerun notebook 06 (--only 06)")


def read_json(path: Path) -> dict:
    """A JSON object file of the run; SystemExit naming it when it is missing or not one."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SystemExit(f"{path} is missing: run notebook 06 (reproduce --only 06) for that run first") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise SystemExit(f"{path} is not valid JSON ({err}): rerun notebook 06 (--only 06)") from None
    if not isinstance(data, dict):
        raise SystemExit(f"{path} holds a {type(data).__name__}, not a JSON object: rerun notebook 06 (--only 06)")
    return data


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def quick_section(run: Path) -> str:
    results, meta = read_json(run / "results.json"), read_json(run / "results_meta.json")
    check_results(run / "results.json", results, meta)
    config = load_config(meta["preset"])
    pairs = {(c["better"], c["worse"]): c for c in meta["comparisons"]}
    kit, around = results[KIT], pairs[(KIT, "Look around")]
    reached = around["diff"] >= 0.02 and around["low"] > 0 and kit["NoS"] <= 10
    il, rl = results["IL (RGB+Segm.)"], next(s for s in meta["rl_selection"] if s["method"] == "IL+RL (RGB+Segm.)")
    il_rl = pairs.get(("IL+RL (RGB+Segm.)", "IL (RGB+Segm.)"))
    orderings = [f"    {o['verdict'].upper():6s} {name}" for name, o in meta["orderings"].items()]
    best_other = max((m for m in LEARNED_METHODS if m in results and m != KIT and REGISTRY[m].in_table),
                     key=lambda m: results[m]["SoL/s_max"])
    text = [
        "### Results table, quick preset",
        "",
        f"`python -m esd_lib reproduce --preset quick --out runs/quick` (what `make reproduce` runs), seed "
        f"{', '.join(map(str, meta['seeds']))}, {len(config.rooms('train'))} train and {meta['rooms']} val/test rooms "
        f"({meta['test starts']} test starts), protocol `{meta['protocol']}` (chosen on the train rooms' selection "
        "starts, see \"What limits imitation learning\" in docs/results.md); checkpoints chosen on the train "
        "rooms' held-out starts. The numbers are the same on every "
        "run (deterministic on CPU, and the same with `--workers 1` or `--workers 2`: the checkpoints are bitwise "
        "equal). The compact table notebook 06 prints; `runs/quick/results.md` has every column. (se ...) is the "
        "standard error clustered by room, † marks the privileged rows. This section is written by "
        "`python tools/readme_results.py` from the run's `results.json` and `results_meta.json`:",
        "",
        compact_markdown(results).strip(),
        "",
        f"Where the learned rows stand, by paired differences on the same {meta['test starts']} starts with "
        f"room-clustered 95 % intervals ({meta['rooms']} rooms; notebook 06 prints every pair):",
        *standing(results, meta),
        "",
        f"**{KIT}** (the kit's own agent, beyond the paper; \"Learned look-ahead\" in docs/results.md) over "
        f"Look around: {interval(around)} "
        f"({around['verdict']}) at NoS {kit['NoS']:.2f}; the target of +0.02 with the interval above 0 at NoS <= 10 "
        f"is {'reached' if reached else 'missed'} on this preset. The best of the paper's recipe rows, {best_other}, "
        f"reaches {results[best_other]['SoL/s_max']:.4f} against Look around's "
        f"{results['Look around']['SoL/s_max']:.4f}. Look around, then probe, which learns nothing (it visits the "
        "views one step away in the order the seen headings predict; docs/results.md), reaches "
        f"{results[PROBE]['SoL/s_max']:.4f} at NoS {results[PROBE]['NoS']:.2f}.",
        "",
        f"What IL (RGB+Segm.) does: it stops at once in {il['stopped_at_start']:.0%} of the episodes, takes a median "
        f"of {il['NoS_median']:.0f} step(s) (90th percentile {il['NoS_p90']:.0f}) and ends in the band in "
        f"{il['in_band']:.1%} of them, against {results['Look around']['in_band']:.1%} for Look around and "
        f"{results['Best within one move (privileged)']['in_band']:.1%} for the best view within one move. "
        f"REINFORCE with the paper's recipe: IL+RL's best.pt is update {rl['chosen_update']} (selection "
        f"{rl['selection_SoL/s_max']:.4f}; update 0, the IL policy itself, {rl['update_0_selection_SoL/s_max']:.4f})"
        + (f", and IL+RL over IL is {interval(il_rl)} ({il_rl['verdict']})." if il_rl else "."),
        "",
        "The paper's orderings, judged by their intervals (notebook 06):",
        "",
        *orderings,
        "",
        "Notebook 06 asserts only what holds on every quick run: the oracle on top, IL (RGB+Segm.) and IL+RL at "
        "least 0.05 above both Stay and Random, Look around equal to its direct computation from the scores, and "
        f"{KIT} never below Look around on any start (it only ever ends at a view it has seen).",
        "",
    ]
    return "\n".join(text)


def study_rows(study: dict) -> list[str]:
    out = ["| row | SoL/s_max (test) | NoS | in_band | over Look around [95 %] | selection SoL/s_max "
           "| margin or budget | train s |",
           "|---|---|---|---|---|---|---|---|"]
    for name, row in study["rows"].items():
        t = row["test"]
        over = "—" if name == "Look around" else (f"{t['over_look_around']:+.4f} [{t['interval'][0]:+.4f}, "
                                                  f"{t['interval'][1]:+.4f}] {t['verdict']}")
        sel = row.get("selection")
        out.append(f"| {name}{' (chosen)' if name == study['chosen'] else ''} | {t['SoL/s_max']:.4f} | {t['NoS']:.2f} "
                   f"| {t['in_band']:.3f} | {over} | {sel['SoL/s_max']:.4f} | "
                   f"{row['margin'] if 'margin' in row else 'budget ' + str(row['budget'])} | "
                   f"{row['train_seconds']:.0f} |" if sel and "train_seconds" in row else
                   f"| {name} | {t['SoL/s_max']:.4f} | {t['NoS']:.2f} | {t['in_band']:.3f} | {over} "
                   f"| {sel['SoL/s_max']:.4f} | budget {row.get('budget', '—')} | — |" if sel else
                   f"| {name} | {t['SoL/s_max']:.4f} | {t['NoS']:.2f} | {t['in_band']:.3f} | {over} | — | — | — |")
    return out


def lookahead_section() -> str:
    results = REPO / "benchmarks" / "results"
    quick = json.loads((results / "agent_study_quick.json").read_text())
    rows, chosen = quick["rows"], quick["rows"][quick["chosen"]]
    truth = rows["look-ahead with the true scores ahead (privileged)"]["test"]
    guess = rows["look-ahead stepping to a random neighbour"]["test"]
    learned = [r["test"]["over_look_around"] for r in rows.values() if "selection" in r]
    best_variant = max((n for n in rows if "selection" in rows[n]), key=lambda n: rows[n]["test"]["over_look_around"])
    diag = quick.get("diagnostics", {})
    text = [
        "### Learned look-ahead: what learning adds beyond looking around (quick preset)",
        "",
        "The kit's own agent, the row `Learned (kit recipe)` (`esd_lib.agent.lookahead`, settings "
        "`RunConfig.lookahead`, trained by notebook 04 as one more training job): it looks around (7 turns), then a "
        "network predicts, from each of the 8 views it saw, the scores of the 8 headings one step ahead; it makes that "
        "one step (a move and a turn) to the best predicted view when the prediction beats the best view seen by the "
        "margin (-1: always), goes back if the view reached is worse, and STOPs: at most 9 actions, never below Look "
        "around on the same start. The network is the policy's encoder (ResNet on the 32 px view, bag of caption "
        "words) with a regression head, trained on the train rooms' score tables. "
        "`python benchmarks/bench_agent_study.py --preset quick` (`benchmarks/results/agent_study_quick.json`) trains "
        "one network per variant (seed 0), chooses the acting margin and the variant on the train rooms' selection "
        f"starts, and reports the {quick['test_starts']} test starts, each row paired with Look around (room-clustered "
        "95 % interval); the quick preset's `lookahead` settings are the chosen ones:",
        "",
        *study_rows(quick),
        "",
        f"Chosen on selection: **{quick['chosen']}** (margin {chosen['margin']}), {chosen['test']['SoL/s_max']:.4f} on "
        f"the test starts, {chosen['test']['over_look_around']:+.4f} over Look around at NoS "
        f"{chosen['test']['NoS']:.2f}. "
        f"That is far from the target of +0.02, and the study says why. The design itself allows "
        f"{truth['over_look_around']:+.4f} (the same plan with the true scores ahead, privileged), but a step to a "
        f"random free neighbour already gives {guess['over_look_around']:+.4f}, so the variants add "
        f"{min(learned) - guess['over_look_around']:+.4f} to {max(learned) - guess['over_look_around']:+.4f} over "
        f"guessing; the best variant on the test starts, {best_variant}, is "
        f"{rows[best_variant]['test']['over_look_around']:+.4f} over Look around, "
        f"{0.02 - rows[best_variant]['test']['over_look_around']:.4f} short of the target.",
    ]
    if diag:
        train, test = diag["train rooms"], diag["test rooms"]
        forward = {k: d["neighbour_corr"]["move forward"] for k, d in diag.items()}
        turn = {k: d["neighbour_corr"]["turn 45"] for k, d in diag.items()}
        text += ["",
                 "What limits the network is its input, not the score field: the score of a view and that of the "
                 f"same heading one step forward correlate by {forward['train rooms']:.3f} on the train rooms and "
                 f"{forward['test rooms']:.3f} on the test rooms (a 45° turn: {turn['train rooms']:.3f} and "
                 f"{turn['test rooms']:.3f}), so copying the score already seen at the same absolute heading "
                 f"predicts the scores ahead with R² {train['copy_seen_heading_R2']:.3f} (train) and "
                 f"{test['copy_seen_heading_R2']:.3f} (test), where the chosen network, which sees one view, "
                 f"reaches R² {test['prediction_R2']:.3f} (correlation {test['prediction_corr']:.3f}) on the test "
                 "rooms (`benchmarks/bench_score_field.py` compares more predictors)."]
    paper_path = results / "agent_study_paper.json"
    if paper_path.exists():
        paper = json.loads(paper_path.read_text())
        p = paper["rows"][paper["chosen"]]["test"]
        pr = paper["rows"]
        text += ["",
                 f"On the paper preset (100 train rooms, the default variant only, seed 0, its margin "
                 f"{pr[paper['chosen']]['margin']:g} chosen on the selection starts among "
                 f"{', '.join(pr[paper['chosen']]['selection_by_margin'])}: "
                 f"`python benchmarks/bench_agent_study.py --preset paper --only \"{paper['chosen']}\"`, "
                 f"`benchmarks/results/agent_study_paper.json`) the same agent reaches {p['SoL/s_max']:.4f} on the "
                 f"{paper['test_starts']:,} test starts, {p['over_look_around']:+.4f} [{p['interval'][0]:+.4f}, "
                 f"{p['interval'][1]:+.4f}] over Look around at NoS {p['NoS']:.2f}; the random neighbour gives "
                 f"{pr['look-ahead stepping to a random neighbour']['test']['over_look_around']:+.4f} and the true "
                 "scores ahead "
                 f"{pr['look-ahead with the true scores ahead (privileged)']['test']['over_look_around']:+.4f}. "
                 + probe_rows_sentence(pr) + paper_rows_note()]
    return "\n".join(text) + "\n"


def probe_rows_sentence(rows: dict) -> str:
    """The study's two *Look around, then probe* rows (test figures, budget chosen on selection)."""
    probes = {k: r for k, r in rows.items() if k.startswith("look around, then probe")}
    if not probes:
        return ""
    parts = [f"{k.split('(')[-1].rstrip(')')} {r['test']['SoL/s_max']:.4f}, {r['test']['over_look_around']:+.4f} "
             f"[{r['test']['interval'][0]:+.4f}, {r['test']['interval'][1]:+.4f}] (budget {r['budget']}, selection "
             f"{r['selection']['SoL/s_max']:.4f})" for k, r in probes.items()]
    return "Look around, then probe: " + "; ".join(parts) + ". "


def paper_predictors_sentence(paper: dict | None) -> list[str]:
    """The paper preset's predictor R² on its test rooms, as one sentence (none without the study)."""
    if paper is None:
        return []
    r2 = paper["test rooms"]["predictors_R2"]
    net = next((k for k in r2 if k.startswith("network")), None)
    return [f"On the paper preset's test rooms: copying {r2['copy the seen heading']:.3f}, the linear model "
            f"{r2['linear on the seen eight']:.3f}" + (f", the kit recipe's network {r2[net]:.3f} (`{net}`)." if net
                                                       else ".")]


def score_field_section() -> str:
    """The section "### The score field ..." from ``benchmarks/results/score_field_quick.json``
    (``benchmarks/bench_score_field.py``, with ``--variant`` runs for the other describers)."""
    results = REPO / "benchmarks" / "results"
    study = json.loads((results / "score_field_quick.json").read_text())
    variants = {"captioner, greedy (the kit's default)": study, **{
        {"beam": "captioner, beam", "dense": "dense captions", "paragraph": "paragraphs"}.get(k, k): v
        for k, v in study.get("variants", {}).items()}}
    if (results / "score_field_paper.json").is_file():  # the paper preset's 120 rooms, default describer
        variants["captioner, greedy, **paper preset**"] = json.loads((results / "score_field_paper.json").read_text())
    rows = ["| describer | rooms | move forward | move right | turn 45 | turn 90 | copy the seen heading R² "
            "| linear on the seen eight R² |", "|---|---|---|---|---|---|---|---|"]
    for name, v in variants.items():
        for rooms in ("train rooms", "test rooms"):
            c, r = v[rooms]["neighbour_corr"], v[rooms]["predictors_R2"]
            rows.append(f"| {name} | {rooms.split()[0]} | {c['move forward']:.3f} | {c['move right']:.3f} | "
                        f"{c['turn 45']:.3f} | {c['turn 90']:.3f} | {r['copy the seen heading']:.3f} | "
                        f"{r['linear on the seen eight']:.3f} |")
    test = study["test rooms"]
    terms = test["terms"]
    moves = [v[r]["neighbour_corr"][k] for v in variants.values() for r in ("train rooms", "test rooms")
             for k in ("move forward", "move right")]
    turns = [v[r]["neighbour_corr"]["turn 90"] for v in variants.values() for r in ("train rooms", "test rooms")]
    r2 = test["predictors_R2"]
    net = next((k for k in test["predictors_R2"] if k.startswith("network")), None)
    within = test["within_k"]
    text = ["### The score field (quick preset; the paper preset's rooms in its own rows)", "",
            "How a view's score relates to its neighbours' decides what walking can gain (issue 34). "
            "`python benchmarks/bench_score_field.py` (and `--variant NAME --set describer=...` for the other "
            "describers; `benchmarks/results/score_field_quick.json`, and `--preset paper` for "
            "`score_field_paper.json`) correlates each view's score with the "
            "score after one action, taken from the transition table (so \"one step forward\" is the agent's own "
            "move; `tests/agent/test_score_field.py` pins the geometry on hand-computed pairs), in units of each "
            "room's s_max, and measures how well simple predictors of the 8 views one step forward do (R²):", "",
            *rows, "",
            f"The same structure for every describer: smooth along positions (a view and the view one move away "
            f"correlate by {min(moves):.2f} to {max(moves):.2f}), rough along headings (a 90° turn: {min(turns):.2f} "
            f"to {max(turns):.2f}). Of the score's two terms on "
            f"the test rooms, the caption match correlates {terms['caption match (sim)']['move forward']:.3f} one "
            f"step forward and the detector's richness alone {terms['detector richness |O|/N']['move forward']:.3f}. "
            f"Over coarser scales, the best view within k moves beats the best of the 8 the agent sees by looking "
            f"around at {within['1']['anywhere_beats_seen']:.0%} / {within['2']['anywhere_beats_seen']:.0%} / "
            f"{within['3']['anywhere_beats_seen']:.0%} of the positions for k = 1 / 2 / 3, by "
            f"{within['1']['anywhere_gain']:+.4f} / {within['2']['anywhere_gain']:+.4f} / "
            f"{within['3']['anywhere_gain']:+.4f} s_max on average.",
            "",
            "The predictors, on the test rooms: copying the score seen at the same absolute heading reaches R² "
            f"{r2['copy the seen heading']:.3f}; a linear model on the seen eight, fitted on the train rooms, "
            f"{r2['linear on the seen eight']:.3f}, so a learned predictor "
            + ("does" if r2["linear on the seen eight"] > r2["copy the seen heading"] else "does not")
            + " beat copying"
            + (f"; the kit recipe's network, which sees one view at a time, {r2[net]:.3f} (`{net}`): it reads the "
               "image, not the scores the agent has already computed." if net else "."),
            *paper_predictors_sentence(variants.get("captioner, greedy, **paper preset**")),
            "The table's row *Look around, then probe* acts on this: after looking around it visits the views one "
            "step away in the order the seen headings predict (copying, chosen over the linear model on the "
            "selection starts, \"Learned look-ahead\" above), within 10 actions.", ""]
    return "\n".join(text)


def paper_rows_note() -> str:
    """Which seeds of the committed paper table hold the kit's rows (README, "Results table, paper preset")."""
    path = REPO / "data" / "results" / "paper" / "results.json"
    rows = json.loads(path.read_text()) if path.exists() else {}
    if KIT in rows and isinstance(rows[KIT].get("seeds"), str):
        return (f"The committed paper table (README, \"Results table, paper preset\") has `{KIT}` and `{PROBE}` "
                f"from seeds {rows[KIT]['seeds']}, run by the current training code.")
    return f"The committed paper table (`data/results/paper/`) has no `{KIT}` row yet."


def timings_section(run: Path) -> str:
    """The section "### Measured times, quick preset" from ``<run>/timings.json`` (every reproduce
    writes it, :mod:`esd_lib.core.timings`): the date and machine, each notebook's seconds, the five
    slowest cells and the training jobs."""
    timings = read_json(run / TIMINGS)
    notebooks = timings.get("notebooks", {})
    if len(notebooks) < len(notebook_series()):
        raise SystemExit(f"{run / TIMINGS} holds {len(notebooks)} notebooks, not the series' "
                         f"{len(notebook_series())}: run the whole series first")
    for name, entry in notebooks.items():
        if not _finite(entry.get("seconds")):
            raise SystemExit(f"{run / TIMINGS}: notebook {name} has no finite seconds")
    m = timings["machine"]
    per_notebook = ", ".join(f"{name[:2]} {e['seconds']:.0f} s" for name, e in notebooks.items())
    lines = ["### Measured times, quick preset", "",
             f"From `{run.parent.name}/{run.name}/timings.json`, written by the run of {timings['written'][:10]} on "
             f"{m['cores']} cores ({m['cpu']}): the series took {timings['series_seconds'] / 60:.1f} min "
             f"({per_notebook}). The five slowest cells:", ""]
    lines += [f"    {c['seconds']:7.1f} s  {c['notebook']} cell {c['cell']}: {c['source']}"
              for c in slowest_cells(timings)]
    jobs = timings.get("training_jobs", {})
    if jobs:
        lines += ["", "Training jobs (seconds, where they ran): " + "; ".join(
            f"{k.removesuffix(' / seed 0')} {j['seconds']:.0f} s ({j['where']})" for k, j in jobs.items()) + "."]
    return "\n".join(lines) + "\n"


def paper_section(folder: Path) -> str:
    """The section "### Results table, paper preset" from the table ``python -m esd_lib table``
    pooled from the committed seed folders (``folder``: data/results/paper)."""
    results, meta = read_json(folder / "results.json"), read_json(folder / "results_meta.json")
    check_results(folder / "results.json", results, {**meta, "rl_selection": [{"method": "IL+RL (RGB+Segm.)"}]})
    if "pairs" not in meta:
        raise SystemExit(f"{folder / 'results_meta.json'} is not a table pooled from seed folders: run "
                         f"`python -m esd_lib table {folder}`")
    pairs = {(c["better"], c["worse"]): c for c in meta["comparisons"]}
    seeds = ", ".join(map(str, meta["seeds"]))
    commits = sorted({str(c)[:10] for c in meta["commits"].values()})
    kit, probe = results[KIT], results[PROBE]
    around = pairs[(KIT, "Look around")]
    orderings = [f"    {o['verdict'].upper():6s} {name}" for name, o in meta["orderings"].items()]
    protocol = next(iter(meta["table_of_each_seed"].values()))["protocol"]
    text = [
        "### Results table, paper preset",
        "",
        f"All 120 rooms (100 train, {meta['rooms']} val/test), {meta['test starts']:,} test starts, protocol "
        f"`{protocol}` (the paper's), seeds {seeds} (made by commit {', '.join(commits)}), each run on its own "
        "with `python -m esd_lib reproduce --preset paper --seeds N --out runs/paper` into `runs/paper/seeds/N/` "
        "and pooled by `python -m esd_lib table runs/paper`; committed as `data/results/paper/` (the seed "
        "folders and the pooled table). ± is the std over seeds (ddof = 1) where a row has several, else "
        "(se ...) the standard error clustered by room; the seeds column says which seeds a row rests on. Paired "
        f"intervals below use the {meta['pairs']:,} (start, seed) pairs clustered by room. Written by "
        "`python tools/readme_results.py`:",
        "",
        compact_markdown(results, (*COMPACT_COLUMNS, "seeds")).strip(),
        "",
        f"Where the learned rows stand ({meta['rooms']} rooms; `results_meta.json` holds every pair):",
        *standing(results, meta),
        "",
        f"{KIT} over Look around: {interval(around)} ({around['verdict']}) at NoS {kit['NoS']:.2f}. Look around, "
        f"then probe (no learning): {probe['SoL/s_max']:.4f} at NoS {probe['NoS']:.2f}, against Look around's "
        f"{results['Look around']['SoL/s_max']:.4f}.",
        "",
        "The paper's orderings, judged by their intervals:",
        "",
        *orderings,
        "",
    ]
    return "\n".join(text)


def replace_section(readme: str, heading: str, text: str, name: str = "README.md") -> str:
    """``readme`` (the text of the file ``name``) with the section starting at the line ``heading...``
    (up to the next ### or ##, or the end of the file) replaced."""
    m = re.search(rf"^{re.escape(heading)}.*?(?=^##|\Z)", readme, flags=re.M | re.S)
    if m is None:
        raise SystemExit(f"{name} has no section starting with {heading!r}")
    return readme[:m.start()] + text + ("\n" if m.end() < len(readme) else "") + readme[m.end():]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run", default=str(REPO / "runs" / "quick"))
    parser.add_argument("--paper", default=str(REPO / "data" / "results" / "paper"),
                        help="the pooled paper table (python -m esd_lib table)")
    parser.add_argument("--keep-times", action="store_true",
                        help="leave \"Measured times\" as it is (the run's timings.json holds partial or loaded runs)")
    args = parser.parse_args()
    sections = {"### Results table, quick preset": lambda: quick_section(Path(args.run)),
                "### Results table, paper preset": lambda: paper_section(Path(args.paper)),
                "### Learned look-ahead": lookahead_section, "### The score field": score_field_section,
                "### Measured times, quick preset": lambda: timings_section(Path(args.run))}
    assert set(sections) == set(SECTIONS)
    if args.keep_times:
        del sections["### Measured times, quick preset"]
    texts = {heading: make() for heading, make in sections.items()}
    files = {name: (REPO / name).read_text() for name in dict.fromkeys(SECTIONS[h] for h in texts)}
    for heading, name in ((h, SECTIONS[h]) for h in texts):  # every file checked before any is written
        files[name] = replace_section(files[name], heading, texts[heading], name)
    for name, text in files.items():
        (REPO / name).write_text(text)
    print("\n".join(texts.values()))


if __name__ == "__main__":
    main()
