"""Evaluation: the paper's Table I for any set of policies, beside the trivial baselines and the oracle.

episodes -> **metrics** -> table. For each method and each start point of the val and test
splits (one heading per start position, fixed by the room), the agent runs for at most T
steps; its final caption is compared with its room's ground-truth annotation (the captions of
all viewpoints scoring in [gamma * s_max, s_max]). A row holds

- NoS (steps before STOP, test starts), SoL (score where it stopped, test starts), SoL* and NoS*
  (the same on the validation starts) and SoL/s_max (relative to the room's best, comparable
  across rooms; the paper reports raw SoL);
- ``stop_rate`` (share of test episodes that called STOP within T; the others are scored where
  they were after T steps) and ``SoL/s_max stopped`` (SoL/s_max over the stopped episodes only);
- ``SoL_se`` and ``SoL/s_max_se``: standard errors of the means over the test starts;
- BLEU-1..4, METEOR, ROUGE_L, CIDEr of the final captions (pycocoevalcap; one corpus per row).

Learned rows trained with several seeds report the mean over seeds and ``<column>_std`` (the
population std over seeds); their ``*_se`` pool the starts (the seed-mean of each start).
Baselines: **Stay** stops at once, **Random** samples uniformly among the available actions
(once per seed), **Oracle** walks the shortest path to the room's best viewpoint.
"""
from __future__ import annotations

import csv
import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esd_lib.agent.episodes import Episodes, OraclePolicy, RandomPolicy, StayPolicy, run_episodes
from esd_lib.agent.splits import start_split, start_viewpoints
from esd_lib.agent.world import RoomWorld
from esd_lib.evaluation.caption_metrics import ALL_METRICS, caption_metrics_many
from esd_lib.paper import GAMMA
from esd_lib.paper import T as HORIZON

PAPER_METHODS = ("Random", "IL (RGB)", "IL (Segm.)", "IL (RGB+Segm.)", "RL (RGB+Segm.)", "IL+RL (RGB+Segm.)")
#: Rows of the kit's table, in order (the paper's, the trivial baselines, the oracle-segmentation row).
METHODS = ("Stay", "Random", "IL (RGB)", "IL (Segm.)", "IL (RGB+Segm.)", "IL (RGB+oracle Segm.)", "RL (RGB+Segm.)",
           "IL+RL (RGB+Segm.)", "Oracle")
EPISODE_COLUMNS = ("NoS", "NoS*", "SoL*", "SoL", "SoL/s_max", "stop_rate", "SoL/s_max stopped")
ERROR_COLUMNS = ("SoL_se", "SoL/s_max_se")
COLUMNS = EPISODE_COLUMNS + ALL_METRICS

#: Table I of the paper (test set; SoL* on validation starts).
PAPER_TABLE = {
    "Random": (26.78, 0.3015, 0.3017, 0.6176, 0.5088, 0.4252, 0.3686, 0.2598, 0.6086, 1.7135),
    "IL (RGB)": (21.38, 0.7398, 0.7430, 0.8471, 0.7997, 0.7537, 0.7144, 0.4633, 0.8293, 4.8382),
    "IL (Segm.)": (19.76, 0.7524, 0.7525, 0.8607, 0.8113, 0.7611, 0.7154, 0.4653, 0.8368, 4.6627),
    "IL (RGB+Segm.)": (15.43, 0.7777, 0.7734, 0.8741, 0.8334, 0.7902, 0.7502, 0.4910, 0.8625, 4.9376),
    "RL (RGB+Segm.)": (18.38, 0.4490, 0.4531, 0.7228, 0.6399, 0.5682, 0.5139, 0.3401, 0.7106, 2.8099),
    "IL+RL (RGB+Segm.)": (15.10, 0.7813, 0.7724, 0.8752, 0.8345, 0.7906, 0.7502, 0.4913, 0.8626, 4.9482),
}
PAPER_COLUMNS = ("NoS", "SoL*", "SoL") + ALL_METRICS
#: The same table as method -> {column: value}.
PAPER_ROWS = {m: dict(zip(PAPER_COLUMNS, v)) for m, v in PAPER_TABLE.items()}


def ground_truth(world: RoomWorld, gamma: float = GAMMA) -> list[str]:
    """The room's annotation: distinct captions of the viewpoints in [gamma * s_max, s_max], best first."""
    band = world.targets(gamma)
    band = band[np.argsort(-world.score[band], kind="stable")]
    return list(dict.fromkeys(str(world.scores.captions[v]) for v in band))


def evaluation_starts(worlds: list[RoomWorld], which: str) -> np.ndarray:
    """(N, 2) (world index, viewpoint): one start per start position of the split.

    ``which`` is "val" or "test" (val/test rooms) or "select" (the held-out positions of train
    rooms, on which checkpoints are selected, so selection never sees the starts a table reports).
    The paper's start points are grid points; each gets one heading, drawn once from a generator
    seeded by the room id, so every method and every run starts from the same viewpoints.
    """
    if which not in ("val", "test", "select"):
        raise ValueError(f"which must be 'val', 'test' or 'select', got {which!r}")
    out = []
    for i, w in enumerate(worlds):
        start_viewpoints(w.room, which)  # ValueError when the room is not of that split
        held_out, rest = start_split(w.room)
        positions = rest if which == "test" else held_out
        rng = np.random.default_rng(zlib.crc32(f"{w.room_id}/starts".encode()))
        headings = rng.integers(0, 8, size=len(positions))
        out.append(np.stack([np.full(len(positions), i), positions * 8 + headings], axis=1))
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 2), np.int64)


def final_captions(worlds, episodes: Episodes) -> tuple[dict[str, list[str]], dict[str, str]]:
    """(references, candidates) keyed per episode: the room's annotation and the last caption."""
    refs, cands, gts = {}, {}, {}
    for i in range(len(episodes)):
        w = worlds[int(episodes.world_index[i])]
        if w.room_id not in gts:
            gts[w.room_id] = ground_truth(w)
        last = episodes.trajectory(i)[-1]
        key = f"{w.room_id}/{int(episodes.start[i])}/{i}"
        refs[key] = gts[w.room_id]
        cands[key] = str(w.scores.captions[last])
    return refs, cands


# ----------------------------------------------------------------------------- rows
@dataclass
class Run:
    """One policy to evaluate: the method (row) it belongs to, its seed, and the worlds it sees
    (the oracle-segmentation row sees worlds whose Segm. input is the exact class map)."""

    method: str
    policy: object
    worlds: list[RoomWorld]
    seed: int = 0
    greedy: bool = True


def baseline_runs(worlds: list[RoomWorld], seeds=(0,)) -> list[Run]:
    """Stay and Oracle (deterministic, one run) and Random (one sampled run per seed)."""
    return ([Run("Stay", StayPolicy(), worlds), Run("Oracle", OraclePolicy(), worlds)]
            + [Run("Random", RandomPolicy(), worlds, seed=s, greedy=False) for s in seeds])


def episode_figures(test: Episodes, val: Episodes) -> dict:
    """The episode columns of one run, and its per-start SoL and SoL/s_max (for pooled errors)."""
    rel = test.sol / np.maximum(test.s_max, 1e-8)
    stopped = test.stopped
    return {"NoS": float(test.nos.mean()), "NoS*": float(val.nos.mean()), "SoL*": float(val.sol.mean()),
            "SoL": float(test.sol.mean()), "SoL/s_max": float(rel.mean()), "stop_rate": float(stopped.mean()),
            "SoL/s_max stopped": float(rel[stopped].mean()) if stopped.any() else float("nan"),
            "_per_start": (test.sol.astype(np.float64), rel.astype(np.float64))}


def evaluate_runs(runs: list[Run], starts: dict | None = None, metrics=ALL_METRICS, T: int = HORIZON) -> dict:
    """Table rows ``{method: row}`` of the runs (several runs of a method: its seeds).

    All runs' caption metrics are computed in one call (one Java start for METEOR, not one per row).
    """
    per_run, corpora = [], {}
    for k, run in enumerate(runs):
        st = starts or {s: evaluation_starts(run.worlds, s) for s in ("val", "test")}
        test = run_episodes(run.policy, run.worlds, st["test"], T=T, greedy=run.greedy, seed=run.seed)
        val = run_episodes(run.policy, run.worlds, st["val"], T=T, greedy=run.greedy, seed=run.seed + 1)
        per_run.append(episode_figures(test, val))
        if metrics:
            corpora[k] = final_captions(run.worlds, test)
    scores = caption_metrics_many(corpora, metrics=metrics) if metrics else {}
    rows = {}
    for method in dict.fromkeys(r.method for r in runs):
        members = [k for k, r in enumerate(runs) if r.method == method]
        rows[method] = aggregate([{**per_run[k], **scores.get(k, {})} for k in members])
    return rows


def aggregate(rows: list[dict]) -> dict[str, float]:
    """Mean of each column over seeds, ``<column>_std`` (population std) when there are several,
    and the standard errors over starts of the seed-mean of each start."""
    out = {}
    for k in rows[0]:
        if k.startswith("_"):
            continue
        vals = np.array([r[k] for r in rows], dtype=np.float64)
        out[k] = float(np.nanmean(vals)) if not np.all(np.isnan(vals)) else float("nan")
        if len(rows) > 1:
            out[f"{k}_std"] = float(np.nanstd(vals)) if not np.all(np.isnan(vals)) else float("nan")
    if "_per_start" in rows[0]:
        for name, i in (("SoL_se", 0), ("SoL/s_max_se", 1)):
            pooled = np.mean([r["_per_start"][i] for r in rows], axis=0)
            out[name] = float(pooled.std(ddof=1) / np.sqrt(len(pooled))) if len(pooled) > 1 else 0.0
    if len(rows) > 1:
        out["seeds"] = len(rows)
    return out


# ----------------------------------------------------------------------------- the table
def _fmt(row: dict, k: str) -> str:
    if k not in row or row[k] is None or (isinstance(row[k], float) and np.isnan(row[k])):
        return "–"
    digits = 2 if k.startswith("NoS") else 4
    s = f"{row[k]:.{digits}f}"
    if f"{k}_std" in row:
        s += f" ± {row[f'{k}_std']:.{digits}f}"
    elif f"{k}_se" in row:
        s += f" (se {row[f'{k}_se']:.{digits}f})"
    return s


def results_markdown(results: dict[str, dict], with_paper: bool = True) -> str:
    """The kit's table (and the paper's beside it) as Markdown; ± is the seeds' std, (se ...)
    the standard error over starts of a single run."""
    head = "| method | " + " | ".join(COLUMNS) + " |\n|" + "---|" * (len(COLUMNS) + 1) + "\n"
    body = "".join(f"| {m} | " + " | ".join(_fmt(results[m], k) for k in COLUMNS) + " |\n"
                   for m in METHODS if m in results)
    text = "**This kit**\n\n" + head + body
    if with_paper:
        phead = "| method | " + " | ".join(PAPER_COLUMNS) + " |\n|" + "---|" * (len(PAPER_COLUMNS) + 1) + "\n"
        text += "\n**The paper (Table I)**\n\n" + phead + "".join(
            f"| {m} | " + " | ".join(_fmt(PAPER_ROWS[m], k) for k in PAPER_COLUMNS) + " |\n" for m in PAPER_METHODS)
    return text


def write_results(results: dict[str, dict], out_dir: Path | str, extra: dict | None = None) -> dict[str, Path]:
    """Write ``results.json``, ``results.csv`` and ``results.md`` into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    missing = [m for m in METHODS if m not in results]
    if missing:
        raise ValueError(f"results lack the rows {missing}")
    paths = {"json": out_dir / "results.json", "csv": out_dir / "results.csv", "md": out_dir / "results.md"}
    ordered = {m: results[m] for m in METHODS}
    paths["json"].write_text(json.dumps(ordered, indent=1) + "\n")
    keys = list(COLUMNS) + list(ERROR_COLUMNS) + sorted({k for r in ordered.values() for k in r
                                                          if k not in COLUMNS and k not in ERROR_COLUMNS})
    with open(paths["csv"], "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method"] + keys)
        for m, r in ordered.items():
            writer.writerow([m] + [r.get(k, "") for k in keys])
    note = "\n" + "\n".join(f"- {k}: {v}" for k, v in extra.items()) + "\n" if extra else ""
    paths["md"].write_text(results_markdown(ordered) + note)
    return paths


def check_paper_order(results: dict[str, dict], key: str = "SoL/s_max") -> list[str]:
    """The orderings of the paper's table that the kit's table breaks (empty when all hold)."""
    r = {m: results[m][key] for m in PAPER_METHODS + ("Oracle",)}
    learned = [m for m in PAPER_METHODS if m != "Random"]
    checks = [
        ("Random lowest", r["Random"] < min(r[m] for m in learned)),
        ("RL-only below every IL row", r["RL (RGB+Segm.)"] < min(r["IL (RGB)"], r["IL (Segm.)"], r["IL (RGB+Segm.)"])),
        ("IL (RGB+Segm.) at least the single-input rows", r["IL (RGB+Segm.)"] >= max(r["IL (RGB)"], r["IL (Segm.)"])),
        ("IL+RL at least IL (RGB+Segm.)", r["IL+RL (RGB+Segm.)"] >= r["IL (RGB+Segm.)"]),
        ("Oracle on top", r["Oracle"] >= max(r[m] for m in PAPER_METHODS)),
    ]
    return [name for name, ok in checks if not ok]


ORDERINGS = ("Random lowest", "RL-only below every IL row", "IL (RGB+Segm.) at least the single-input rows",
             "IL+RL at least IL (RGB+Segm.)", "Oracle on top")


def paper_targets(results: dict[str, dict], key: str = "SoL/s_max") -> list[tuple[str, str, bool]]:
    """The paper preset's targets (issue "3 of 6") on a results table: ``(target, reached, ok)``.

    IL (RGB+Segm.) >= 0.85; IL+RL (RGB+Segm.) >= 0.88; IL+RL's gain over IL >= +0.02 and more
    than twice either row's seed std (the standard error over starts for a single seed); RL from
    scratch >= Random + 0.05; IL+RL NoS <= 1.5 x Oracle's; the paper's five orderings.
    """
    il, both, rl = results["IL (RGB+Segm.)"], results["IL+RL (RGB+Segm.)"], results["RL (RGB+Segm.)"]
    spread = max(r.get(f"{key}_std", r.get(f"{key}_se", 0.0)) for r in (il, both))
    gain = both[key] - il[key]
    rl_gain = rl[key] - results["Random"][key]
    nos_cap = 1.5 * results["Oracle"]["NoS"]
    broken = check_paper_order(results, key)
    return [
        ("IL (RGB+Segm.) >= 0.85", f"{il[key]:.3f}", il[key] >= 0.85),
        ("IL+RL (RGB+Segm.) >= 0.88", f"{both[key]:.3f}", both[key] >= 0.88),
        ("IL+RL gain over IL >= +0.02 and > 2 x seed std", f"{gain:+.4f} (2 x std {2 * spread:.4f})",
         gain >= 0.02 and gain > 2 * spread),
        ("RL from scratch >= Random + 0.05", f"{rl_gain:+.3f}", rl_gain >= 0.05),
        ("IL+RL NoS <= 1.5 x Oracle's", f"{both['NoS']:.2f} <= {nos_cap:.2f}", both["NoS"] <= nos_cap),
        ("the paper's five orderings", "all hold" if not broken else "broken: " + "; ".join(broken), not broken),
    ]
