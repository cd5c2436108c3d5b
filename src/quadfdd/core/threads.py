"""Threads and cores: the BLAS context every step may use (the batch kernels, reproduce beside its
pool) and the number of cores this process may run on."""

from __future__ import annotations

import contextlib
import os


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform tells it, else all)."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def one_blas_thread():
    """A context holding BLAS at one thread (threadpoolctl, when installed; else nothing): for small
    products, and beside pool workers that use the other cores, BLAS threads spinning on a shared
    machine cost more than they give (`reproduce`'s summary is the same either way)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # threadpoolctl is optional (it comes with scikit-learn and the bench extra)
        return contextlib.nullcontext()
    return threadpool_limits(1, user_api="blas")
