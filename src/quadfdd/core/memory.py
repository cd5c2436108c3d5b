"""How much memory reading an input will take, estimated before reading, and the limit it must fit.

The limit is `DEFAULT_LIMIT_BYTES` (4 GB), or the environment variable ``QUADFDD_MEMORY_LIMIT``
(bytes, or a number with K, M, G or T, powers of 1000: ``QUADFDD_MEMORY_LIMIT=12G``), or the ``max_memory`` a
reader is given (the command line's ``--max-memory``). An input whose estimate exceeds it is refused
with the estimate in the message, before any work; and the command line holds the whole command to
the limit (`bounded`), so that what no estimate foresaw ends in one line too, not in swap.

Flight logs: the peak of `quadfdd.logs.read.read_log` grows linearly with the file; `LOG_PEAK_PER_BYTE`
holds, per format, the peak resident memory per byte of file measured on generated logs ten times
the size of the shared real ones (``benchmarks/log_memory.py`` prints it; the slow test
``tests/test_log_scale.py`` asserts it), rounded up.
"""

from __future__ import annotations

import contextlib
import os
import re

from quadfdd.core.errors import QuadfddError, UsageError

DEFAULT_LIMIT_BYTES = 4 * 10**9
ENV = "QUADFDD_MEMORY_LIMIT"
#: peak memory of reading a log, per byte of the file (see the module docstring)
LOG_PEAK_PER_BYTE = {"tlog": 10.0, "ulog": 4.0, "dataflash": 8.0}
_UNITS = {"": 1, "K": 10**3, "M": 10**6, "G": 10**9, "T": 10**12}
#: the data segment a command may reserve, in times its limit (see `bounded`); and how often (s) its
#: resident memory is looked at
DATA_SLACK, WATCH_S = 2, 0.1


def parse_size(text, what: str = ENV) -> int:
    """Bytes from ``12G``, ``500M``, ``1.5T`` or a plain number."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)B?\s*", str(text), flags=re.I)
    if not m or float(m.group(1)) <= 0:
        raise UsageError(f"{what} must be a size such as 8G, 500M or a number of bytes, got {text!r}")
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def memory_limit(max_memory=None) -> int:
    """The limit in bytes: `max_memory` (bytes or a size text), else ``$QUADFDD_MEMORY_LIMIT``, else the default."""
    if max_memory is not None:
        return parse_size(max_memory, "max_memory") if isinstance(max_memory, str) else int(max_memory)
    if os.environ.get(ENV):
        return parse_size(os.environ[ENV])
    return DEFAULT_LIMIT_BYTES


def size_text(n: float) -> str:
    """1.5 GB, 300 MB, ..."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{int(n)} bytes"


def check_memory(what: str, estimate: float, max_memory=None, option: str = "--max-memory") -> None:
    """Refuse `what` when its `estimate` (bytes) exceeds the limit, saying both and how to raise it
    (`option`, the command-line option that sets the limit, if there is one, and the environment)."""
    limit = memory_limit(max_memory)
    if estimate > limit:
        how = f"{option} or {ENV}" if option else ENV
        raise QuadfddError(
            f"{what} would need about {size_text(estimate)} of memory, more than the limit of {size_text(limit)}; "
            f"raise the limit with {how} (e.g. {ENV}=16G) if the machine has it")


@contextlib.contextmanager
def bounded(max_memory=None):
    """Hold this process to the limit (`memory_limit`) while the block runs, whatever it allocates.

    The estimates refuse an input before reading it; this bounds what no estimate foresaw (a fit on
    many rows, an option that sizes a buffer), in two ways. The resident memory is watched (every
    `WATCH_S`): past the limit, MemoryError is raised in the main thread. And the data segment (heap and
    anonymous mappings, ``RLIMIT_DATA``) is limited to `DATA_SLACK` times the limit, so that one
    allocation far past it fails where it is made, before the watcher could see it; the slack is what
    allocators reserve without using (a fit on 2 M rows: 2.1 GB resident, over 4 GB reserved). The
    command line turns either MemoryError into one line. Worker processes inherit the data limit, each
    its own. Restored after the block; nothing where the system has no such limits.
    """
    try:
        import resource
    except ImportError:  # not a POSIX system
        yield
        return
    limit = memory_limit(max_memory)
    import numpy as np

    np.ones((2, 2)) @ np.ones((2, 2))  # OpenBLAS takes its buffers at its first call: take them before the bound
    before = resource.getrlimit(resource.RLIMIT_DATA)
    hard = before[1]
    soft = DATA_SLACK * limit if hard == resource.RLIM_INFINITY else min(DATA_SLACK * limit, hard)
    try:
        resource.setrlimit(resource.RLIMIT_DATA, (soft, hard))
    except (ValueError, OSError):  # below what the process already uses, or refused: the watcher alone
        before = None
    with _watched(limit):
        try:
            yield
        finally:
            if before is not None:
                resource.setrlimit(resource.RLIMIT_DATA, before)


@contextlib.contextmanager
def _watched(limit: int):
    """Raise MemoryError in the main thread once this process's resident memory exceeds `limit` (Linux:
    /proc/self/statm; elsewhere, or off the main thread, nothing)."""
    import signal
    import threading

    if not os.path.exists("/proc/self/statm") or threading.current_thread() is not threading.main_thread():
        yield
        return
    page = os.sysconf("SC_PAGE_SIZE")
    done, over = threading.Event(), threading.Event()

    def watch():
        while not done.wait(WATCH_S):
            try:
                with open("/proc/self/statm") as f:
                    resident = int(f.read().split()[1]) * page
            except (OSError, ValueError, IndexError):
                return
            if resident > limit:
                over.set()
                os.kill(os.getpid(), signal.SIGUSR1)
                return

    def raise_memory_error(signum, frame):
        if over.is_set():
            raise MemoryError(f"resident memory over the limit of {size_text(limit)}")

    previous = signal.signal(signal.SIGUSR1, raise_memory_error)
    watcher = threading.Thread(target=watch, name="quadfdd-memory", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        done.set()
        watcher.join()
        signal.signal(signal.SIGUSR1, previous)


def out_of_memory(max_memory=None) -> str:
    """What to say when the bound of `bounded` was reached."""
    return (f"the command needed more memory than the limit of {size_text(memory_limit(max_memory))}; raise it "
            f"with {ENV} (e.g. {ENV}=16G) if the machine has it, or give it less data")


def log_estimate(path, fmt: str) -> float:
    """Estimated peak memory (bytes) of reading the flight log at `path` of format `fmt`."""
    return os.path.getsize(path) * LOG_PEAK_PER_BYTE[fmt]
