"""The view cache on a dask.distributed cluster: an Executor for :func:`esd_lib.renders.views.build_views`.

::

    with dask_executor() as executor:                          # a local cluster: 2 worker processes
        build_views(config.all_rooms(), config.render, executor=executor)
    with dask_executor("tcp://HOST:8786") as executor:         # a running scheduler and its workers
        ...

The workers render rooms and write the cache files themselves, so every worker must have the kit
installed (it imports :mod:`esd_lib`) and see the cache folder under the same path as the client
(``ESD_CACHE`` on a shared filesystem). dask is an optional extra (``pip install -e .[dask]``): it is
imported inside the functions here, and a missing one is a one-line :class:`DaskMissing`.
"""
from __future__ import annotations

import os
from collections.abc import Iterator
from concurrent.futures import Executor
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


@contextmanager
def dask_executor(scheduler: str | None = None, n_workers: int = 2, threads_per_worker: int = 1,
                  connect_timeout: float = 30.0) -> Iterator[Executor]:
    """A ``concurrent.futures.Executor`` running on dask.distributed; the cluster is closed on exit.

    Args:
        scheduler: address of a running scheduler ("tcp://HOST:8786"); None starts a
            ``LocalCluster`` of ``n_workers`` processes with ``threads_per_worker`` threads each
            on this machine (localhost only, no dashboard), whose workers each get an equal share
            of the CPU cores for torch.
        connect_timeout: seconds to wait for the scheduler; a RuntimeError names it after that.
    """
    distributed = require_distributed()
    cluster = None
    if scheduler is None:
        if n_workers < 1 or threads_per_worker < 1:
            raise ValueError(f"n_workers and threads_per_worker must be >= 1, got {n_workers}, {threads_per_worker}")
        cluster = distributed.LocalCluster(n_workers=n_workers, threads_per_worker=threads_per_worker,
                                           processes=True, dashboard_address=None)
        client = distributed.Client(cluster)
        client.run(set_torch_threads, max(1, (os.cpu_count() or 1) // (n_workers * threads_per_worker)))
    else:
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
        yield client.get_executor(pure=False)  # rendering writes files: never deduplicate calls
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
