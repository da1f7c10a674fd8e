"""What one training job costs where it runs: the kernel's main thread, a thread, a dask worker. One line.

    .venv/bin/python benchmarks/bench_worker_env.py kernel|thread|worker|dask-default

Trains the quick preset's ``IL (RGB)`` job from scratch into a temporary folder (caches built first,
e.g. by ``make reproduce``) and prints where it ran, its wall seconds and its CPU seconds:

* ``kernel``: in this process's main thread, as the notebook's own loop runs it;
* ``thread``: in a second thread of this process, as a dask worker runs its task;
* ``worker``: on a one-worker local cluster started by :func:`esd_lib.core.cluster.dask_client`;
* ``dask-default``: the same with dask's own worker environment (``MALLOC_TRIM_THRESHOLD_=65536``).

Run with ``MALLOC_TRIM_THRESHOLD_=65536`` or ``MALLOC_ARENA_MAX=1`` in the environment to see what
each costs in a plain process. Measured on the idle 2-core machine (issue 32): kernel 25.9 s,
kernel with the trim threshold 47.1 s, thread 30.6 s, thread with one arena 25.2 s, worker before
``worker_environ`` 48.5 s, worker now 26.1 s.
"""
from __future__ import annotations

import json
import sys
import tempfile
import threading

import torch

from esd_lib.config import load_config
from esd_lib.core import cluster
from esd_lib.pipeline import TrainingJob, run_training_job


def main() -> None:
    where = sys.argv[1] if len(sys.argv) > 1 else "kernel"
    if where not in ("kernel", "thread", "worker", "dask-default"):
        raise SystemExit(f"where must be kernel, thread, worker or dask-default, not {where!r}")
    job = TrainingJob("IL (RGB)", 0, load_config("quick"), tempfile.mkdtemp(prefix="bench-worker-env-"))
    torch.set_num_threads(1)
    if where == "kernel":
        out = run_training_job(job, progress=False)
    elif where == "thread":
        box = {}
        t = threading.Thread(target=lambda: box.update(out=run_training_job(job, progress=False)))
        t.start()
        t.join()
        out = box["out"]
    else:
        if where == "dask-default":  # dask's own environment for the worker it starts
            import dask

            cluster.worker_environ = lambda: dict(dask.config.get("distributed.nanny.pre-spawn-environ"))
        with cluster.dask_client(None, 1) as client:
            out = client.submit(run_training_job, job, progress=False, pure=False).result()
    print(json.dumps({"bench": "worker_env", "where": where, "seconds": round(out["seconds"], 1),
                      "cpu_seconds": round(out["cpu_seconds"], 1)}))


if __name__ == "__main__":
    main()
