"""Evaluation: the paper's Table I for any set of policies.

episodes -> **metrics** -> table. For each method and each start point of the val and test
splits, the agent's final caption is compared with its room's ground-truth annotation (the
captions of all viewpoints scoring in [gamma * s_max, s_max]). A row holds

- NoS: steps before STOP (test starts), SoL: score at the stopping viewpoint (test starts),
- SoL* and NoS*: the same on the validation starts, SoL/s_max: SoL relative to the room's best (comparable
  across rooms; the paper reports raw SoL),
- BLEU-1..4, METEOR, ROUGE_L, CIDEr of the final captions (pycocoevalcap, one corpus per split).
"""
from __future__ import annotations

import csv
import json
import zlib
from pathlib import Path

import numpy as np

from esd_lib.agent.episodes import OraclePolicy, RandomPolicy, run_episodes
from esd_lib.agent.splits import start_split
from esd_lib.agent.world import RoomWorld
from esd_lib.evaluation.caption_metrics import ALL_METRICS, caption_metrics
from esd_lib.paper import GAMMA
from esd_lib.paper import T as HORIZON

PAPER_METHODS = ("Random", "IL (RGB)", "IL (Segm.)", "IL (RGB+Segm.)", "RL (RGB+Segm.)", "IL+RL (RGB+Segm.)")
METHODS = PAPER_METHODS + ("Oracle",)
COLUMNS = ("NoS", "NoS*", "SoL*", "SoL", "SoL/s_max") + ALL_METRICS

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

    The paper's start points are grid points; each gets one heading, drawn once from a generator
    seeded by the room id, so every method and every run starts from the same viewpoints.
    """
    if which not in ("val", "test"):
        raise ValueError(f"which must be 'val' or 'test', got {which!r}")
    out = []
    for i, w in enumerate(worlds):
        val, test = start_split(w.room)
        positions = val if which == "val" else test
        rng = np.random.default_rng(zlib.crc32(f"{w.room_id}/starts".encode()))
        headings = rng.integers(0, 8, size=len(positions))
        out.append(np.stack([np.full(len(positions), i), positions * 8 + headings], axis=1))
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 2), np.int64)


def final_captions(worlds, episodes) -> tuple[dict[str, list[str]], dict[str, str]]:
    """(references, candidates) keyed per episode: the room's annotation and the last caption."""
    refs, cands = {}, {}
    gts = {}
    for i in range(len(episodes)):
        w = worlds[int(episodes.world_index[i])]
        if w.room_id not in gts:
            gts[w.room_id] = ground_truth(w)
        last = episodes.trajectory(i)[-1]
        key = f"{w.room_id}/{int(episodes.start[i])}/{i}"
        refs[key] = gts[w.room_id]
        cands[key] = str(w.scores.captions[last])
    return refs, cands


def evaluate_policy(policy, worlds: list[RoomWorld], greedy: bool = True, seed: int = 0, T: int = HORIZON,
                    metrics=ALL_METRICS, starts: dict | None = None) -> dict[str, float]:
    """One table row for ``policy`` (a NavPolicy, RandomPolicy or OraclePolicy) on val/test worlds."""
    starts = starts or {k: evaluation_starts(worlds, k) for k in ("val", "test")}
    test = run_episodes(policy, worlds, starts["test"], T=T, greedy=greedy, seed=seed)
    val = run_episodes(policy, worlds, starts["val"], T=T, greedy=greedy, seed=seed + 1)
    summary = test.summary()
    val_summary = val.summary()
    row = {"NoS": summary["NoS"], "NoS*": val_summary["NoS"], "SoL*": val_summary["SoL"], "SoL": summary["SoL"],
           "SoL/s_max": summary["SoL/s_max"]}
    if metrics:
        refs, cands = final_captions(worlds, test)
        row.update(caption_metrics(refs, cands, metrics=metrics))
    return row


def baseline_rows(worlds: list[RoomWorld], seeds=(0,), metrics=ALL_METRICS) -> dict[str, dict]:
    """Rows for Random (sampled, one run per seed) and Oracle (shortest path to the best viewpoint)."""
    starts = {k: evaluation_starts(worlds, k) for k in ("val", "test")}
    random_runs = [evaluate_policy(RandomPolicy(), worlds, greedy=False, seed=s, metrics=metrics, starts=starts)
                   for s in seeds]
    return {"Random": aggregate(random_runs),
            "Oracle": evaluate_policy(OraclePolicy(), worlds, greedy=True, metrics=metrics, starts=starts)}


def aggregate(rows: list[dict]) -> dict[str, float]:
    """Mean of each column over seeds, plus ``<column>_std`` (population std) when there are several."""
    out = {}
    for k in rows[0]:
        vals = np.array([r[k] for r in rows], dtype=np.float64)
        out[k] = float(vals.mean())
        if len(rows) > 1:
            out[f"{k}_std"] = float(vals.std())
    if len(rows) > 1:
        out["seeds"] = len(rows)
    return out


# ----------------------------------------------------------------------------- the table
def _fmt(row: dict, k: str) -> str:
    if k not in row or row[k] is None:
        return "–"
    digits = 2 if k.startswith("NoS") else 4
    s = f"{row[k]:.{digits}f}"
    if f"{k}_std" in row:
        s += f" ± {row[f'{k}_std']:.{digits}f}"
    return s


def results_markdown(results: dict[str, dict], with_paper: bool = True) -> str:
    """The kit's table (and the paper's beside it) as Markdown."""
    head = "| method | " + " | ".join(COLUMNS) + " |\n|" + "---|" * (len(COLUMNS) + 1) + "\n"
    body = "".join(f"| {m} | " + " | ".join(_fmt(results[m], k) for k in COLUMNS) + " |\n"
                   for m in METHODS if m in results)
    text = "**This kit**\n\n" + head + body
    if with_paper:
        text += "\n**The paper (Table I)**\n\n" + head + "".join(
            f"| {m} | " + " | ".join(_fmt(PAPER_ROWS[m], k) for k in COLUMNS) + " |\n" for m in PAPER_METHODS)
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
    keys = list(COLUMNS) + sorted({k for r in ordered.values() for k in r if k not in COLUMNS})
    with open(paths["csv"], "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["method"] + keys)
        for m, r in ordered.items():
            writer.writerow([m] + [r.get(k, "") for k in keys])
    note = ""
    if extra:
        note = "\n" + "\n".join(f"- {k}: {v}" for k, v in extra.items()) + "\n"
    paths["md"].write_text(results_markdown(ordered) + note)
    return paths


def check_paper_order(results: dict[str, dict], key: str = "SoL") -> list[str]:
    """The orderings of the paper's table that the kit's table breaks (empty when all hold)."""
    r = {m: results[m][key] for m in METHODS}
    checks = [
        ("Random lowest", r["Random"] < min(v for m, v in r.items() if m != "Random")),
        ("RL-only below every IL row", r["RL (RGB+Segm.)"] < min(r["IL (RGB)"], r["IL (Segm.)"], r["IL (RGB+Segm.)"])),
        ("IL (RGB+Segm.) at least the single-input rows", r["IL (RGB+Segm.)"] >= max(r["IL (RGB)"], r["IL (Segm.)"])),
        ("IL+RL at least IL (RGB+Segm.)", r["IL+RL (RGB+Segm.)"] >= r["IL (RGB+Segm.)"]),
        ("Oracle on top", r["Oracle"] >= max(v for m, v in r.items() if m != "Oracle")),
    ]
    return [name for name, ok in checks if not ok]
