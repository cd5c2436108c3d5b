"""Charts drawn by this process and, where it pays, one forked helper process beside it.

A report's charts are independent: each is a function of one run's diagnosis and writes one file.
`ChartQueue` holds them as jobs; this process and the helper claim the next job from a shared
counter until none is left, so the two stay busy whatever each chart costs. matplotlib draws on one
core (its text and tick layout is most of a chart's time), so a second process is the only way to
use a second core.

The helper is forked (it inherits the imports, no start-up cost) and only while this process runs one
thread: a lock another thread held at the fork would stay locked in the child. Without fork (Windows,
macOS), with one usable core, or with other threads running, this process draws every chart itself.
The files are the same either way.
"""

from __future__ import annotations

import multiprocessing
import sys
import threading

from quadfdd.report import charts

#: the chart of each job kind: a function of one diagnosis returning a figure
KINDS = {"statistics": "stage_charts", "coarse": "coarse_contribution_chart", "fine": "fine_contribution_chart"}

_COUNTER = None  # the helper's view of the shared job counter (set by its initializer)


def draw(job) -> str:
    """Draw one job (kind, diagnosis, path) into its file; returns the path."""
    kind, diag, path = job
    return charts.save(getattr(charts, KINDS[kind])(diag), path)


def _claim(counter, n: int) -> int | None:
    """The next unclaimed job index below `n`, or None when every job is taken."""
    with counter.get_lock():
        i = counter.value
        if i >= n:
            return None
        counter.value = i + 1
    return i


def _init(counter) -> None:
    from quadfdd.parallel import die_with_parent

    global _COUNTER
    _COUNTER = counter
    die_with_parent()


def _drain(jobs) -> list[int]:
    """In the helper: draw jobs until none is left; returns the indices it drew."""
    done = []
    while (i := _claim(_COUNTER, len(jobs))) is not None:
        draw(jobs[i])
        done.append(i)
    return done


def _warm() -> None:
    """Import matplotlib's drawing machinery in the helper while it waits for jobs."""
    import matplotlib.backends.backend_agg  # noqa: F401


def helper_possible() -> bool:
    """Whether a forked helper may run: fork exists and is safe here, and there is a second core."""
    from quadfdd.threads import usable_cores

    return (sys.platform.startswith("linux") and "fork" in multiprocessing.get_all_start_methods()
            and usable_cores() > 1 and threading.active_count() == 1)


class ChartQueue:
    """Chart jobs drawn by this process and (when `helper` and `helper_possible()`) one forked helper.

    Create it before starting threads (the helper forks at construction); `add(jobs)` queues jobs,
    `start()` hands them over, `draw_next()` draws one here, `finish()` draws what is left and waits
    for the helper.
    Use it as a context manager: leaving it stops the helper, also on an error.
    """

    def __init__(self, helper: bool = True):
        self.jobs: list = []
        self.drawn_by_helper: list[int] = []  # the job indices the helper drew (after `finish`)
        self._started = False
        self._future = None
        self._pool = None
        ctx = multiprocessing.get_context("fork") if helper and helper_possible() else None
        self._counter = ctx.Value("i", 0) if ctx else None
        self._next = 0  # without a helper: the next job index
        if ctx is not None:
            from concurrent.futures import ProcessPoolExecutor

            # with fork, the executor forks its worker here, before it starts its own thread
            self._pool = ProcessPoolExecutor(1, mp_context=ctx, initializer=_init, initargs=(self._counter,))
            self._pool.submit(_warm)

    @property
    def helped(self) -> bool:
        return self._pool is not None

    def add(self, jobs) -> None:
        """Queue jobs (kind, diagnosis, path), before `start`."""
        if self._started:
            raise RuntimeError("ChartQueue.add after start")
        self.jobs.extend(jobs)

    def start(self) -> None:
        """Hand the queued jobs over: the helper starts on them at once."""
        self._started = True
        if self._pool is not None and self.jobs:
            self._future = self._pool.submit(_drain, self.jobs)

    def draw_next(self) -> bool:
        """Draw the next unclaimed job here; False when none is left."""
        if self._counter is not None:
            i = _claim(self._counter, len(self.jobs))
        else:
            i, self._next = (self._next, self._next + 1) if self._next < len(self.jobs) else (None, self._next)
        if i is None:
            return False
        draw(self.jobs[i])
        return True

    def finish(self) -> None:
        """Draw every job left and wait for the helper's (its error, if any, is raised here)."""
        self._started = True
        while self.draw_next():
            pass
        if self._future is not None:
            self.drawn_by_helper = self._future.result()
            self._future = None

    def close(self) -> None:
        """Stop the helper: no job is claimed any more (after an error, the rest is not drawn)."""
        if self._counter is not None:
            with self._counter.get_lock():
                self._counter.value = max(self._counter.value, len(self.jobs))
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> ChartQueue:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
