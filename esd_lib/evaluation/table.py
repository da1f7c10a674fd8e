"""Evaluation: the paper's Table I for any set of policies, beside the yardsticks and the oracle.

episodes -> **metrics** -> table. For each method and each start point of the val and test
splits (one heading per start position, fixed by the room), the agent runs for at most T
steps; its final caption is compared with its room's ground-truth annotation (the captions of
all viewpoints scoring in [gamma * s_max, s_max]). A row holds

- NoS (steps before STOP, test starts), SoL (score where it stopped, test starts), SoL* and NoS*
  (the same on the validation starts) and SoL/s_max (relative to the room's best, comparable
  across rooms; the paper reports raw SoL);
- ``stop_rate`` (share of test episodes that called STOP within T; the others are scored where
  they were after T steps) and ``SoL/s_max stopped`` (SoL/s_max over the stopped episodes only);
- behaviour: ``stopped_at_start`` (share that STOP at t = 0), ``in_band`` (share ending in
  [0.95 s_max, s_max]), ``NoS_median`` and ``NoS_p90``, and ``contrast`` = (SoL - room mean
  score) / (s_max - room mean score), whose 0 is an average view of the room (SoL/s_max's floor is
  about 0.65, which hides differences);
- ``SoL_se`` and ``SoL/s_max_se``: standard errors over the test starts; ``SoL/s_max_se_rooms``:
  clustered by room (:func:`esd_lib.evaluation.statistics.clustered_se`, the CR1 formula);
- BLEU-1..4, METEOR, ROUGE_L, CIDEr of the final captions (pycocoevalcap; one corpus per row).

Learned rows trained with several seeds report the mean over seeds and ``<column>_std`` (the
sample std over seeds, ddof = 1); their ``*_se`` pool the starts (the seed-mean of each start).
The rows come from :mod:`esd_lib.evaluation.methods`; "A over B" claims are judged by paired
differences on the same starts with a room-clustered 95 % interval (:func:`compare`).
"""
from __future__ import annotations

import csv
import io
import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from esd_lib.agent.episodes import Episodes, run_episodes
from esd_lib.agent.navigation import start_split, start_viewpoints
from esd_lib.agent.world import RoomWorld
from esd_lib.core.cache import atomic_write_text
from esd_lib.evaluation.caption_metrics import ALL_METRICS, caption_metrics_many
from esd_lib.evaluation.methods import PAPER_METHODS, REGISTRY, TABLE_METHODS, UNTRAINED_METHODS
from esd_lib.evaluation.statistics import PairedDifference, clustered_se, paired_difference
from esd_lib.paper import GAMMA
from esd_lib.paper import T as HORIZON

#: Rows of the kit's table, in order (see :data:`esd_lib.evaluation.methods.REGISTRY`).
METHODS = TABLE_METHODS
EPISODE_COLUMNS = ("NoS", "NoS*", "SoL*", "SoL", "SoL/s_max", "stop_rate", "SoL/s_max stopped")
BEHAVIOUR_COLUMNS = ("stopped_at_start", "in_band", "NoS_median", "NoS_p90", "contrast")
ERROR_COLUMNS = ("SoL_se", "SoL/s_max_se", "SoL/s_max_se_rooms")
COLUMNS = EPISODE_COLUMNS + BEHAVIOUR_COLUMNS + ALL_METRICS
#: Per-start values kept (under a row's ``_starts``) for paired comparisons.
PAIRED_KEYS = ("SoL/s_max", "contrast")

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


def baseline_runs(worlds: list[RoomWorld], seeds=(0,), methods=UNTRAINED_METHODS) -> list[Run]:
    """Runs of the methods that need no training (Stay, Random, the yardsticks, Oracle): one run
    each, and one per seed for a sampled one (Random)."""
    runs = []
    for name in methods:
        m = REGISTRY[name]
        for s in (seeds if m.sampled else (0,)):
            runs.append(Run(name, m.policy(), worlds, seed=s, greedy=not m.sampled))
    return runs


def episode_figures(test: Episodes, val: Episodes, worlds: list[RoomWorld], gamma: float = GAMMA) -> dict:
    """The episode and behaviour columns of one run, and (under ``_per_start``) its per-start
    SoL, SoL/s_max and contrast with each start's room, for pooled errors and paired comparisons."""
    rel = test.sol / np.maximum(test.s_max, 1e-8)
    room_mean = np.array([w.score.mean() for w in worlds], dtype=np.float64)[test.world_index]
    contrast = (test.sol - room_mean) / np.maximum(test.s_max - room_mean, 1e-8)
    stopped = test.stopped
    rooms = np.array([worlds[i].room_id for i in test.world_index])
    return {"NoS": float(test.nos.mean()), "NoS*": float(val.nos.mean()), "SoL*": float(val.sol.mean()),
            "SoL": float(test.sol.mean()), "SoL/s_max": float(rel.mean()), "stop_rate": float(stopped.mean()),
            "SoL/s_max stopped": float(rel[stopped].mean()) if stopped.any() else float("nan"),
            "stopped_at_start": float((stopped & (test.nos == 0)).mean()),
            "in_band": float((test.sol >= gamma * test.s_max - 1e-7).mean()),
            "NoS_median": float(np.median(test.nos)), "NoS_p90": float(np.percentile(test.nos, 90)),
            "contrast": float(contrast.mean()),
            "_per_start": {"SoL": test.sol.astype(np.float64), "SoL/s_max": rel.astype(np.float64),
                           "contrast": contrast.astype(np.float64), "room": rooms}}


def evaluate_runs(runs: list[Run], starts: dict | None = None, metrics=ALL_METRICS, T: int = HORIZON) -> dict:
    """Table rows ``{method: row}`` of the runs (several runs of a method: its seeds).

    Each row keeps ``_starts`` (per-start seed means and rooms, see :func:`aggregate`) for
    :func:`compare`; :func:`write_results` leaves it out of the files. All runs' caption metrics
    are computed in one call (one Java start for METEOR, not one per row).
    """
    per_run, corpora = [], {}
    for k, run in enumerate(runs):
        st = starts or {s: evaluation_starts(run.worlds, s) for s in ("val", "test")}
        test = run_episodes(run.policy, run.worlds, st["test"], T=T, greedy=run.greedy, seed=run.seed)
        val = run_episodes(run.policy, run.worlds, st["val"], T=T, greedy=run.greedy, seed=run.seed + 1)
        per_run.append(episode_figures(test, val, run.worlds))
        if metrics:
            corpora[k] = final_captions(run.worlds, test)
    scores = caption_metrics_many(corpora, metrics=metrics) if metrics else {}
    rows = {}
    for method in dict.fromkeys(r.method for r in runs):
        members = [k for k, r in enumerate(runs) if r.method == method]
        rows[method] = aggregate([{**per_run[k], **scores.get(k, {})} for k in members])
    return rows


def aggregate(rows: list[dict]) -> dict:
    """Mean of each column over seeds and ``<column>_std`` (sample std, ddof = 1) when there are
    several; with per-start values, the standard errors of the seed-mean of each start over starts
    (``*_se``) and clustered by room (``SoL/s_max_se_rooms``), and ``_starts`` holding those
    seed-means (PAIRED_KEYS) and the rooms."""
    out = {}
    for k in rows[0]:
        if k.startswith("_"):
            continue
        vals = np.array([r[k] for r in rows], dtype=np.float64)
        ok = not np.all(np.isnan(vals))
        out[k] = float(np.nanmean(vals)) if ok else float("nan")
        if len(rows) > 1:
            out[f"{k}_std"] = float(np.nanstd(vals, ddof=1)) if ok else float("nan")
    if "_per_start" in rows[0]:
        pooled = {k: np.mean([r["_per_start"][k] for r in rows], axis=0) for k in ("SoL", *PAIRED_KEYS)}
        rooms = rows[0]["_per_start"]["room"]
        n = len(rooms)
        for name, k in (("SoL_se", "SoL"), ("SoL/s_max_se", "SoL/s_max")):
            out[name] = float(pooled[k].std(ddof=1) / np.sqrt(n)) if n > 1 else 0.0
        out["SoL/s_max_se_rooms"] = clustered_se(pooled["SoL/s_max"], rooms)
        out["_starts"] = {"room": rooms, **{k: pooled[k] for k in PAIRED_KEYS}}
    if len(rows) > 1:
        out["seeds"] = len(rows)
    return out


def compare(results: dict[str, dict], better: str, worse: str, key: str = "SoL/s_max") -> PairedDifference:
    """``better`` over ``worse`` on the same starts: the paired difference of ``key`` with its
    room-clustered 95 % interval and verdict ("holds", "tie", "broken")."""
    for m in (better, worse):
        if "_starts" not in results.get(m, {}):
            raise ValueError(f"row {m!r} has no per-start values: compare rows of evaluate_runs, "
                             "not rows read back from results.json")
    a, b = results[better]["_starts"], results[worse]["_starts"]
    if not np.array_equal(a["room"], b["room"]):
        raise ValueError(f"{better!r} and {worse!r} were not run on the same starts")
    return paired_difference(a[key], b[key], a["room"], better, worse)


# ----------------------------------------------------------------------------- the table
def _fmt(row: dict, k: str) -> str:
    if k not in row or row[k] is None or (isinstance(row[k], float) and np.isnan(row[k])):
        return "–"
    if isinstance(row[k], str):  # the seeds a pooled row rests on, "0,1,2"
        return row[k]
    digits = 2 if k.startswith("NoS") else 4
    s = f"{row[k]:.{digits}f}"
    if f"{k}_std" in row:
        s += f" ± {row[f'{k}_std']:.{digits}f}"
    elif f"{k}_se_rooms" in row:
        s += f" (se {row[f'{k}_se_rooms']:.{digits}f})"
    elif f"{k}_se" in row:
        s += f" (se {row[f'{k}_se']:.{digits}f})"
    return s


def row_label(method: str) -> str:
    """The method's name in a table, with † when it reads scores of views the agent has not seen."""
    return method + " †" if method in REGISTRY and REGISTRY[method].privileged else method


def results_markdown(results: dict[str, dict], with_paper: bool = True) -> str:
    """The kit's table (and the paper's beside it) as Markdown; ± is the seeds' std (ddof = 1),
    (se ...) the room-clustered standard error of a single run; † marks privileged rows. A table
    pooled from seed folders (:mod:`esd_lib.evaluation.seeds`) adds the seeds each row rests on."""
    names = [m for m in METHODS if m in results] + [m for m in results if m not in METHODS]
    columns = COLUMNS + (("seeds",) if any(isinstance(results[m].get("seeds"), str) for m in names) else ())
    head = "| method | " + " | ".join(columns) + " |\n|" + "---|" * (len(columns) + 1) + "\n"
    body = "".join(f"| {row_label(m)} | " + " | ".join(_fmt(results[m], k) for k in columns) + " |\n"
                   for m in names)
    text = ("**This kit**\n\n" + head + body + "\n† privileged: reads the scores of views the agent has not "
            "seen (a yardstick, not an agent).\n")
    if with_paper:
        phead = "| method | " + " | ".join(PAPER_COLUMNS) + " |\n|" + "---|" * (len(PAPER_COLUMNS) + 1) + "\n"
        text += "\n**The paper (Table I)**\n\n" + phead + "".join(
            f"| {m} | " + " | ".join(_fmt(PAPER_ROWS[m], k) for k in PAPER_COLUMNS) + " |\n" for m in PAPER_METHODS)
    return text


#: The columns of the compact table (notebook 06, the README): what a reader compares first.
COMPACT_COLUMNS = ("SoL/s_max", "contrast", "in_band", "stopped_at_start", "NoS", "NoS_median", "NoS_p90", "METEOR",
                   "CIDEr")


def compact_markdown(results: dict[str, dict], columns=COMPACT_COLUMNS) -> str:
    """The main rows and a few columns as Markdown: SoL/s_max with the seeds' std (ddof = 1) or,
    for a single run, its room-clustered standard error; † marks privileged rows."""
    head = "| method | " + " | ".join(columns) + " |\n|" + "---|" * (len(columns) + 1) + "\n"
    names = [m for m in METHODS if m in results]
    return head + "".join(f"| {row_label(m)} | " + " | ".join(_fmt(results[m], k) for k in columns) + " |\n"
                          for m in names)


def public(row: dict) -> dict:
    """A row without its per-start values (what the results files hold)."""
    return {k: v for k, v in row.items() if not k.startswith("_")}


def write_results(results: dict[str, dict], out_dir: Path | str, meta: dict | None = None) -> dict[str, Path]:
    """Write ``results.json`` (the rows), ``results.csv``, ``results.md`` and, with ``meta``,
    ``results_meta.json`` (how the table was made: preset, seeds, starts, selections,
    comparisons) into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    missing = [m for m in METHODS if m not in results]
    if missing:
        raise ValueError(f"results lack the rows {missing}")
    paths = {"json": out_dir / "results.json", "csv": out_dir / "results.csv", "md": out_dir / "results.md"}
    ordered = {m: public(results[m]) for m in METHODS}
    # atomically, as every cache file: a run killed while writing never leaves half a table
    atomic_write_text(paths["json"], json.dumps(ordered, indent=1) + "\n")
    keys = list(COLUMNS) + list(ERROR_COLUMNS) + sorted({k for r in ordered.values() for k in r
                                                          if k not in COLUMNS and k not in ERROR_COLUMNS})
    rows = io.StringIO(newline="")
    writer = csv.writer(rows)
    writer.writerow(["method"] + keys)
    for m, r in ordered.items():
        writer.writerow([m] + [r.get(k, "") for k in keys])
    atomic_write_text(paths["csv"], rows.getvalue())
    note = ""
    if meta:
        paths["meta"] = out_dir / "results_meta.json"
        atomic_write_text(paths["meta"], json.dumps(meta, indent=1) + "\n")
        note = "\n" + "\n".join(f"- {k}: {v}" for k, v in meta.items() if not isinstance(v, (dict, list))
                                 or k in ("seeds", "metrics")) + "\n"
    atomic_write_text(paths["md"], results_markdown(ordered) + note)
    return paths


# ----------------------------------------------------------------------------- claims
_IL_ROWS = ("IL (RGB)", "IL (Segm.)", "IL (RGB+Segm.)")
#: The paper's orderings, each as the (better, worse) pairs that must all hold.
ORDERINGS: dict[str, tuple[tuple[str, str], ...]] = {
    "Random lowest": tuple((m, "Random") for m in PAPER_METHODS if m != "Random"),
    "RL-only below every IL row": tuple((m, "RL (RGB+Segm.)") for m in _IL_ROWS),
    "IL (RGB+Segm.) above the single-input rows": (("IL (RGB+Segm.)", "IL (RGB)"), ("IL (RGB+Segm.)", "IL (Segm.)")),
    "IL+RL above IL (RGB+Segm.)": (("IL+RL (RGB+Segm.)", "IL (RGB+Segm.)"),),
    "Oracle on top": tuple(("Oracle", m) for m in PAPER_METHODS),
}


@dataclass(frozen=True)
class Ordering:
    """A claim of the paper's table judged on this table: every pair's paired difference, and the
    claim's verdict ("broken" if a pair is broken, "holds" if all hold, else "tie")."""

    name: str
    pairs: tuple[PairedDifference, ...]

    @property
    def verdict(self) -> str:
        verdicts = {p.verdict for p in self.pairs}
        return "broken" if "broken" in verdicts else "holds" if verdicts == {"holds"} else "tie"


def judge_orderings(results: dict[str, dict], key: str = "SoL/s_max") -> list[Ordering]:
    """Each of the paper's :data:`ORDERINGS`, judged by paired room-clustered intervals."""
    return [Ordering(name, tuple(compare(results, a, b, key) for a, b in pairs)) for name, pairs in ORDERINGS.items()]


def check_paper_order(results: dict[str, dict], key: str = "SoL/s_max") -> list[str]:
    """The paper's orderings that do not hold on this table (broken or tied), by paired intervals."""
    return [o.name for o in judge_orderings(results, key) if o.verdict != "holds"]


def paper_targets(results: dict[str, dict], key: str = "SoL/s_max") -> list[tuple[str, str, bool]]:
    """The paper preset's targets on a results table: ``(target, reached, ok)``.

    IL (RGB+Segm.) >= 0.85; IL+RL (RGB+Segm.) >= 0.88; IL+RL's gain over IL >= +0.02 with its
    paired room-clustered interval above 0; RL from scratch >= Random + 0.05; IL+RL NoS <= 1.5 x
    Oracle's; the paper's five orderings hold (by paired intervals, :func:`judge_orderings`).
    """
    il, both, rl = results["IL (RGB+Segm.)"], results["IL+RL (RGB+Segm.)"], results["RL (RGB+Segm.)"]
    gain = compare(results, "IL+RL (RGB+Segm.)", "IL (RGB+Segm.)", key)
    rl_gain = rl[key] - results["Random"][key]
    nos_cap = 1.5 * results["Oracle"]["NoS"]
    orderings = judge_orderings(results, key)
    not_holding = [f"{o.name} ({o.verdict})" for o in orderings if o.verdict != "holds"]
    return [
        ("IL (RGB+Segm.) >= 0.85", f"{il[key]:.3f}", il[key] >= 0.85),
        ("IL+RL (RGB+Segm.) >= 0.88", f"{both[key]:.3f}", both[key] >= 0.88),
        ("IL+RL gain over IL >= +0.02, interval above 0", f"{gain.diff:+.4f} [{gain.low:+.4f}, {gain.high:+.4f}]",
         gain.diff >= 0.02 and gain.verdict == "holds"),
        ("RL from scratch >= Random + 0.05", f"{rl_gain:+.3f}", rl_gain >= 0.05),
        ("IL+RL NoS <= 1.5 x Oracle's", f"{both['NoS']:.2f} <= {nos_cap:.2f}", both["NoS"] <= nos_cap),
        ("the paper's five orderings hold", "all hold" if not not_holding else "; ".join(not_holding),
         not not_holding),
    ]
