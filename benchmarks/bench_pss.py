"""Peak memory of a whole process tree (a run, its notebook kernels and dask workers). One JSON line.

    .venv/bin/python benchmarks/bench_pss.py -- .venv/bin/python -m esd_lib reproduce --preset paper --seeds 0
    .venv/bin/python benchmarks/bench_pss.py --pid 12345          # attach to a run already going

What is measured: every ``--every`` seconds, the PSS (proportional set size, from
``/proc/PID/smaps_rollup``) of the root process and all its descendants, summed. PSS splits each
shared page among the processes that map it, so two workers that memory-map one observation bank
count it once between them, where RSS would count it twice and ``/usr/bin/time`` reports only one
process. ``peak_pss_mb`` is the largest sum seen; ``peak_process`` the largest single process
at that moment. Sampling misses spikes shorter than ``--every``.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def children_of() -> dict[int, list[int]]:
    """``{ppid: [pid, ...]}`` of every process this user can see (from /proc/PID/stat)."""
    tree: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            # the command name (field 2) is in parentheses and may hold spaces: split after it
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue  # the process ended while we looked
        tree.setdefault(ppid, []).append(int(stat.parent.name))
    return tree


def descendants(root: int) -> list[int]:
    """``root`` and every process below it."""
    tree, out, todo = children_of(), [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo += tree.get(pid, [])
    return out


def pss_mb(pid: int) -> float:
    """PSS of one process in MiB; 0 if it ended or cannot be read."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def command_name(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")[:120]
    except OSError:
        return "?"


def sample_until_done(root: int, every: float, done) -> dict:
    """Sample the tree under ``root`` until ``done()``; the peak sum, the process then largest, and timing."""
    peak, peak_at, largest, samples, t0 = 0.0, 0.0, ("", 0.0), 0, time.monotonic()
    while not done():
        sizes = {pid: pss_mb(pid) for pid in descendants(root)}
        total = sum(sizes.values())
        samples += 1
        if total > peak:
            pid = max(sizes, key=sizes.get)
            peak, peak_at, largest = total, time.monotonic() - t0, (command_name(pid), sizes[pid])
        time.sleep(every)
    return {"peak_pss_mb": round(peak, 1), "peak_at_s": round(peak_at, 1),
            "peak_process": {"command": largest[0], "pss_mb": round(largest[1], 1)},
            "samples": samples, "seconds": round(time.monotonic() - t0, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--pid", type=int, help="attach to this running process instead of starting a command")
    parser.add_argument("--every", type=float, default=1.0, help="seconds between samples")
    parser.add_argument("command", nargs=argparse.REMAINDER, help="-- the command to run and measure")
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if (args.pid is None) == (not command):
        parser.error("give either --pid PID or -- COMMAND ...")
    if args.pid is not None:
        if not Path(f"/proc/{args.pid}").exists():
            parser.error(f"no process {args.pid}")
        name = command_name(args.pid)
        out = sample_until_done(args.pid, args.every, lambda: not Path(f"/proc/{args.pid}").exists())
        out["command"], out["returncode"] = name, None  # not our child: its exit status is not ours to read
    else:
        child = subprocess.Popen(command)
        out = sample_until_done(child.pid, args.every, lambda: child.poll() is not None)
        out["command"], out["returncode"] = " ".join(command), child.returncode
    print(json.dumps({"bench": "pss", **out}), flush=True)
    if out["returncode"]:
        sys.exit(out["returncode"])


if __name__ == "__main__":
    main()
