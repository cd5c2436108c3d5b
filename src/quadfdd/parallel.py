"""Executors for independent work units: in this process, a local process pool, or a Dask cluster.

Used by `quadfdd evaluate` (Monte-Carlo units), `quadfdd fleet` (one job per log) and anything else
whose units depend on themselves alone, so that every executor gives the same results.

A worker process this package starts ends with the process that started it, also when that one is
killed (`die_with_parent`): a worker left blocked on its task pipe would hold memory and the caller's
output open forever.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading

from quadfdd.core.errors import QuadfddError

#: how often (s) a child without a parent-death signal checks that its parent is still there
PARENT_POLL_S = 0.5


def die_with_parent(parent: int | None = None) -> None:
    """Make this (child) process end when its parent ends, however the parent ends.

    `parent`: the parent's process id as the parent knew it, when it can pass it: a parent killed before
    this child got here is then noticed too (else the parent is whoever this process has now).

    Linux: the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``; the parent is
    the thread that started this process, which is where the pools here are started from). Elsewhere,
    or where prctl is refused: a daemon thread that exits the process once the parent id changes
    (the orphan is adopted by another process).
    """
    parent = os.getppid() if parent is None else parent
    if os.getppid() != parent:  # the parent died before this child got here
        os._exit(1)
    if sys.platform.startswith("linux") and _parent_death_signal():
        if os.getppid() != parent:  # the parent died before the signal was armed
            os._exit(1)
        return
    threading.Thread(target=_watch_parent, args=(parent,), name="quadfdd-parent-watch", daemon=True).start()


def _parent_death_signal() -> bool:
    import ctypes
    import signal

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    pr_set_pdeathsig = 1
    return prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0) == 0


def _watch_parent(parent: int) -> None:
    import time

    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def _one_thread_per_worker(parent: int | None = None) -> None:
    """Pool-worker initializer: the worker ends with its parent (`die_with_parent`); one BLAS thread and
    one simulator thread per worker process, so that `workers` processes do not each start a thread per
    core (2 workers × 2 threads on 2 cores)."""
    die_with_parent(parent)  # the pool's process id: a pool killed while this worker started is noticed
    from quadfdd.plant import simulate

    simulate.THREADS = 1
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # threadpoolctl is optional (it comes with scikit-learn and the bench extra)
        return
    threadpool_limits(1)


def in_worker(fn, *args, **kwargs):
    """The future of ``fn(*args, **kwargs)`` run in one new worker process (set up as `map_units`'
    workers: it ends with this process); the worker exits when it is done.

    Call it from the thread that will outlive the work (the worker's parent-death signal follows the
    thread that started it) and before starting threads of your own: a forked worker copies this
    process as it is, a lock another thread holds included.
    """
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(1, initializer=_one_thread_per_worker, initargs=(os.getpid(),))
    try:
        with _interrupts_held():  # the worker forks now
            return pool.submit(fn, *args, **kwargs)
    finally:
        pool.shutdown(wait=False)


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

        executor = owned = ProcessPoolExecutor(max_workers=workers, initializer=_one_thread_per_worker,
                                               initargs=(os.getpid(),))
    elif not hasattr(executor, "submit"):
        raise QuadfddError(f"unknown executor {executor!r}: use None (local processes), 'serial', a "
                           "concurrent.futures executor or a dask.distributed Client")
    try:
        with _interrupts_held():  # the owned pool forks its workers at the first submit
            futures = [executor.submit(fn, u) for u in units]
        out = []
        for f in futures:
            out.append(f.result())
            tick(1)
        return out
    except BaseException:  # an interrupt or a failed unit: stop at once, not after the running units
        if owned is not None:
            owned.shutdown(wait=False, cancel_futures=True)
            owned = None
        raise
    finally:
        if owned is not None:
            owned.shutdown(cancel_futures=True)


@contextlib.contextmanager
def _interrupts_held():
    """Start processes (and threads) with Ctrl-C blocked, here and in them. Here, an interrupt that
    comes meanwhile is raised once the children exist (arriving during a fork, it would be raised in
    one of Python's at-fork hooks, which swallow it, and the command would run on). In them: a terminal
    sends Ctrl-C to every process of the command, and this one stops the others when it is
    interrupted, instead of each printing its own traceback (the mask is inherited by the threads and
    processes started meanwhile)."""
    import signal

    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker (the process that removes the semaphores a local
    cluster's processes share) with its stderr on the null device. An interrupted command ends at
    once, on purpose without the cluster's slow shutdown; the tracker still removes them then, but
    would print a warning about each "leaked" one after the command's one line."""
    from multiprocessing import resource_tracker

    saved, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 2)
        resource_tracker.ensure_running()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(null)


def dask_client(address: str, workers: int = 2, processes: bool = True, timeout: float = 5.0):
    """A dask.distributed Client: ``local`` starts a LocalCluster; otherwise connect to `address`."""
    from quadfdd.core.errors import require

    distributed = require("distributed", "fleet")
    if address == "local":
        _quiet_resource_tracker()
        with _interrupts_held():
            cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                                               dashboard_address=None)
        return distributed.Client(cluster)
    try:
        return distributed.Client(address, timeout=timeout)
    except Exception as exc:  # noqa: BLE001 - distributed raises OSError, TimeoutError or ValueError
        raise QuadfddError(f"could not connect to the Dask scheduler at {address!r} ({exc}); start one with "
                           "'dask scheduler' and give its tcp://HOST:PORT address, or use --scheduler local "
                           "or --serial") from None
