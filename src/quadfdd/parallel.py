"""Executors for independent work units: in this process, a local process pool, or a Dask cluster.

Used by `quadfdd evaluate` (Monte-Carlo units), `quadfdd fleet` (one job per log) and anything else
whose units depend on themselves alone, so that every executor gives the same results.
"""

from __future__ import annotations

import contextlib

from quadfdd.errors import QuadfddError


def one_blas_thread():
    """A context holding BLAS at one thread (threadpoolctl, when installed; else nothing): for small
    products, and beside pool workers that use the other cores, BLAS threads spinning on a shared
    machine cost more than they give (`reproduce`'s summary is the same either way)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # threadpoolctl is optional (it comes with scikit-learn and the bench extra)
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")


def _one_thread_per_worker() -> None:
    """Pool-worker initializer: one BLAS thread and one simulator thread per worker process, so that
    `workers` processes do not each start a thread per core (2 workers × 2 threads on 2 cores)."""
    from quadfdd.plant import simulate

    simulate.THREADS = 1
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # threadpoolctl is optional (it comes with scikit-learn and the bench extra)
        return
    threadpool_limits(1)


def map_units(fn, units, executor, workers: int = 2, progress=None) -> list:
    """``[fn(u) for u in units]`` in this process, a local process pool or on Dask; results in unit order.

    Parameters
    ----------
    fn : callable
        A module-level function (pickled to the workers).
    units : sequence
        Picklable work units.
    executor : None, "serial", a concurrent.futures.Executor or a dask.distributed.Client
        None: a local pool of `workers` processes.
    progress : callable(n), optional
        Called with 1 after each unit.
    """
    tick = progress or (lambda n: None)
    if executor == "serial":
        out = []
        for u in units:
            out.append(fn(u))
            tick(1)
        return out
    owned = None
    if executor is None or executor == "processes":
        from concurrent.futures import ProcessPoolExecutor

        executor = owned = ProcessPoolExecutor(max_workers=workers, initializer=_one_thread_per_worker)
    elif not hasattr(executor, "submit"):
        raise QuadfddError(f"unknown executor {executor!r}: use None (local processes), 'serial', a "
                           "concurrent.futures executor or a dask.distributed Client")
    try:
        futures = [executor.submit(fn, u) for u in units]
        out = []
        for f in futures:
            out.append(f.result())
            tick(1)
        return out
    finally:
        if owned is not None:
            owned.shutdown(cancel_futures=True)


def dask_client(address: str, workers: int = 2, processes: bool = True, timeout: float = 5.0):
    """A dask.distributed Client: ``local`` starts a LocalCluster; otherwise connect to `address`."""
    from quadfdd.errors import require

    distributed = require("distributed", "fleet")
    if address == "local":
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                                           dashboard_address=None)
        return distributed.Client(cluster)
    try:
        return distributed.Client(address, timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - distributed raises OSError, TimeoutError or ValueError
        raise QuadfddError(f"could not connect to the Dask scheduler at {address!r} ({exc}); start one with "
                           "'dask scheduler' and give its tcp://HOST:PORT address, or use --scheduler local "
                           "or --serial") from None
