"""Progress and verbosity of the command line: one helper every long command calls.

Progress goes to stderr, so that stdout stays the command's result (a table, JSON). It shows only when
stderr is a terminal (a log file or a pipe gets no bars and no step lines) and never with ``-q``;
``-v`` adds the evidence lines behind each verdict. Commands take the two options through
`verbosity_options` and call `step`, `bar` and `detail`; the level lives in a context variable set
for the duration of one command, so library code never sees it.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import sys

import click

QUIET, NORMAL, VERBOSE = -1, 0, 1
_LEVEL: contextvars.ContextVar[int] = contextvars.ContextVar("quadfdd_verbosity", default=NORMAL)
#: when the running command started (`time.perf_counter`), set with its verbosity
_STARTED: contextvars.ContextVar[float | None] = contextvars.ContextVar("quadfdd_started", default=None)


def level() -> int:
    """The verbosity of the running command: `QUIET`, `NORMAL` or `VERBOSE`."""
    return _LEVEL.get()


def elapsed() -> float:
    """Seconds since the running command started: its imports and its work, the time a user waits (a
    library function's own ``elapsed_s`` starts after the imports)."""
    import time

    started = _STARTED.get()
    return 0.0 if started is None else time.perf_counter() - started


def verbose() -> bool:
    """Whether ``-v`` was given (print the evidence lines)."""
    return level() >= VERBOSE


def _interactive() -> bool:
    stream = sys.stderr
    return level() > QUIET and bool(getattr(stream, "isatty", lambda: False)())


def step(message: str) -> None:
    """One progress line on stderr ("simulating 15 runs ..."), when stderr is a terminal and not ``-q``."""
    if _interactive():
        click.echo(f"{message} ...", err=True)


def detail(message: str) -> None:
    """A line of evidence on stdout, only with ``-v``."""
    if verbose():
        click.echo(message)


@contextlib.contextmanager
def bar(length: int, label: str, eta: bool = True):
    """A progress bar on stderr; yields ``update(n)``. A no-op off a terminal or with ``-q``.

    `eta` False shows the position (3/12) instead of a time left: for work whose items differ in cost
    (an evaluation's first unit of a seed carries the seed's fit), where a mean per item misleads.
    """
    if not _interactive() or length <= 0:
        yield lambda n=1: None
        return
    from quadfdd.core.terminal import unescaped

    # the bar draws itself with CR and ESC: it writes past the command line's escaping (its label is ours)
    with click.progressbar(length=length, label=label, file=unescaped(sys.stderr), show_eta=eta,
                           show_pos=not eta) as b:
        yield b.update


def verbosity_options(command):
    """Add ``-v/--verbose`` and ``-q/--quiet`` to a click command; the level holds while it runs."""

    @functools.wraps(command)
    def wrapper(*args, verbose=False, quiet=False, **kwargs):
        if verbose and quiet:
            from quadfdd.core.errors import UsageError

            raise UsageError("give either -v/--verbose or -q/--quiet, not both")
        import time

        token = _LEVEL.set(QUIET if quiet else VERBOSE if verbose else NORMAL)
        clock = _STARTED.set(time.perf_counter())
        try:
            return command(*args, **kwargs)
        finally:
            _STARTED.reset(clock)
            _LEVEL.reset(token)

    wrapper = click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")(wrapper)
    return click.option("-v", "--verbose", is_flag=True,
                        help="More detail: the evidence behind each verdict (where the command gives verdicts).")(wrapper)
