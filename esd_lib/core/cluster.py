"""The kit's work on a dask.distributed cluster: the view cache and the training jobs.

::

    with dask_executor() as executor:                          # a local cluster: 2 worker processes
        build_views(config.all_rooms(), config.render, executor=executor)
    with dask_client("tcp://HOST:8786") as client:             # a running scheduler and its workers
        client.map(run_training_job, jobs)                     # (esd_lib.pipeline.run_training_jobs)

The workers write the cache files and checkpoints themselves, so every worker must have the kit
installed (it imports :mod:`esd_lib`) and see the cache and run folders under the same paths as the
client (``ESD_CACHE`` on a shared filesystem). dask is an optional extra (``pip install -e .[dask]``,
also in requirements.txt): it is imported inside the functions here, and a missing one is a
one-line :class:`DaskMissing`.
"""
from __future__ import annotations

import asyncio
import os
from collections.abc import Iterator
from concurrent.futures import Executor, ThreadPoolExecutor
from contextlib import contextmanager

import torch

INSTALL_HINT = "pip install -e .[dask]"


class DaskMissing(ImportError, RuntimeError):
    """dask.distributed is not installed (an ImportError; also a RuntimeError, so the CLI prints one line)."""


def require_distributed():
    """The ``distributed`` module; :class:`DaskMissing` naming the install command when it is missing."""
    try:
        import distributed
    except ImportError as err:
        raise DaskMissing(f"the distributed build needs dask.distributed, which is not installed "
                          f"({err}): {INSTALL_HINT}") from None
    return distributed


def set_torch_threads(n: int) -> int:
    """Run on each worker: torch uses ``n`` CPU threads there (returns ``n``)."""
    torch.set_num_threads(n)
    return n


def probe_scheduler(scheduler: str, timeout: float) -> None:
    """RuntimeError unless a dask scheduler answers dask's handshake at ``scheduler`` within ``timeout`` s.

    ``distributed.Client(timeout=...)`` bounds the TCP connect but then waits for the handshake
    with no limit, so a server that is not dask (a web server on that port) hung it forever. The
    probe runs on its own thread and event loop: a notebook's kernel already runs one."""
    distributed = require_distributed()

    async def handshake():
        comm = await distributed.comm.connect(scheduler, timeout=timeout)
        await comm.close()

    def probe():
        asyncio.run(asyncio.wait_for(handshake(), timeout))

    with ThreadPoolExecutor(1) as pool:
        try:
            pool.submit(probe).result()
        except (OSError, asyncio.TimeoutError, TimeoutError) as err:
            reason = (f"no dask handshake within {timeout:g} s: is that a `dask scheduler`, not another server?"
                      if isinstance(err, TimeoutError) else str(err))
            raise RuntimeError(f"cannot reach the dask scheduler at {scheduler!r} ({reason})") from None
        except ValueError as err:  # a malformed address
            raise RuntimeError(f"{scheduler!r} is not a dask scheduler address ({err}); give tcp://HOST:PORT") from None


def worker_environ() -> dict:
    """The environment dask's nanny sets before it starts a local worker process, so that a job
    costs on a worker what it costs in the notebook's kernel (issue 32). From dask's own: one
    OpenMP/MKL/OpenBLAS thread, kept; ``MALLOC_TRIM_THRESHOLD_`` dropped: dask sets it to 64 KiB to
    hand memory back sooner, but glibc then also stops raising its mmap threshold, so every large
    tensor of a training step is a fresh mmap. Added: ``MALLOC_ARENA_MAX=1``, as the job runs in a
    worker thread, whose own malloc arena is slower than the main thread's. Measured on one quick
    IL job (2-core machine, idle): 25.9 s in a plain process, 47.1 s with dask's threshold, 30.6 s in
    a thread, 25.2 s in a thread with one arena (benchmarks/bench_worker_env.py)."""
    import dask  # an optional extra, as distributed

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ["MALLOC_TRIM_THRESHOLD_"] = None  # None: not set at all (distributed.nanny._get_env_variables)
    environ["MALLOC_ARENA_MAX"] = 1
    return environ


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int = 2, threads_per_worker: int = 1,
                connect_timeout: float = 30.0, torch_threads: int | None = None):
    """A dask.distributed ``Client``; a local cluster it started is closed on exit (its workers end).

    Args:
        scheduler: address of a running scheduler ("tcp://HOST:8786"); None starts a
            ``LocalCluster`` of ``n_workers`` processes with ``threads_per_worker`` threads each
            on this machine (localhost only, no dashboard).
        connect_timeout: seconds to wait for the scheduler; a RuntimeError names it after that.
        torch_threads: torch CPU threads on each local worker (None: an equal share of the cores).
    """
    distributed = require_distributed()
    import dask

    cluster = None
    if scheduler is None:
        if n_workers < 1 or threads_per_worker < 1:
            raise ValueError(f"n_workers and threads_per_worker must be >= 1, got {n_workers}, {threads_per_worker}")
        # dashboard_address=None drops the dashboard, but the scheduler still serves its HTTP routes
        # on port 8787, and a second run at once warned "Port 8787 is already in use" into the output:
        # any free local port instead
        with dask.config.set({"distributed.nanny.pre-spawn-environ": worker_environ()}):
            cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                                               processes=True, dashboard_address=None, host="127.0.0.1",
                                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        client = distributed.Client(cluster)
        share = max(1, (os.cpu_count() or 1) // (n_workers * threads_per_worker))
        client.run(set_torch_threads, torch_threads or share)
    else:
        probe_scheduler(scheduler, connect_timeout)
        try:
            client = distributed.Client(scheduler, timeout=connect_timeout)
        except OSError as err:
            raise RuntimeError(f"cannot reach the dask scheduler at {scheduler!r}: {err}") from None
        try:
            client.wait_for_workers(1, timeout=connect_timeout)
        except TimeoutError:
            client.close()
            raise RuntimeError(f"the dask scheduler at {scheduler!r} has no workers after {connect_timeout:g} s: "
                               f"start some with `dask worker {scheduler} --nthreads 1`") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


@contextmanager
def dask_executor(scheduler: str | None = None, n_workers: int = 2, threads_per_worker: int = 1,
                  connect_timeout: float = 30.0) -> Iterator[Executor]:
    """A ``concurrent.futures.Executor`` on :func:`dask_client`'s cluster (the view cache's build)."""
    with dask_client(scheduler, n_workers, threads_per_worker, connect_timeout) as client:
        yield client.get_executor(pure=False)  # rendering writes files: never deduplicate calls
