"""The `quadfdd` command line: one click group; each command group is a module of this package, added here."""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import sys
import warnings

import click

from quadfdd import __version__
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.core.terminal import escaped_output, printable

#: exit statuses: 0 success, 1 a runtime failure (bad file, data or stream; nothing scored), 2 a usage
#: error (a bad option value or combination: click's own and `UsageError`), 130 interrupted
EXIT_RUNTIME, EXIT_USAGE, EXIT_INTERRUPTED = 1, 2, 130


class _Group(click.Group):
    """A click group that turns every error into one line on stderr and a documented exit status.

    A `UsageError` exits 2 like click's own usage errors, any other `QuadfddError` 1. An unexpected
    exception is a bug, but the user still gets one line naming it (set QUADFDD_DEBUG=1 for the
    traceback) rather than a page of library internals.
    """

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        """click's main, with its usage errors as one line too (click prints the usage, a hint and a
        blank line before them)."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except getattr(click.exceptions, "NoArgsIsHelpError", ()) as exc:  # no command: the help page, as click shows it
            exc.show()
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            command = getattr(getattr(exc, "ctx", None), "command_path", None)
            hint = f" (see '{command} --help')" if isinstance(exc, click.UsageError) and command else ""
            click.echo(f"Error: {printable(' '.join(exc.format_message().split()))}{hint}", err=True)
            sys.exit(exc.exit_code)
        except click.exceptions.Abort:  # Ctrl-C or end of input while click itself was asking
            click.echo("Error: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        sys.exit(rv if isinstance(rv, int) else 0)

    def add_command(self, cmd, name=None):
        _one_line_per_echo(cmd)
        super().add_command(cmd, name)

    def format_commands(self, ctx, formatter):
        """The commands under `SECTIONS`, in the order one meets them (click lists them a to z)."""
        width = max(len(name) for name in self.commands)
        limit = formatter.width - 6 - width
        for title, names in SECTIONS:
            rows = [(name.ljust(width), self.commands[name].get_short_help_str(limit))  # one column for all
                    for name in names if name in self.commands]
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)

    def invoke(self, ctx):
        # the command line writes charts to files: it chooses the file backend for itself (the library
        # never changes the backend a user's session has chosen); through matplotlib's own variable
        # when matplotlib is not loaded yet, so that a command that draws nothing (a --help) never loads it
        if "matplotlib" in sys.modules:
            sys.modules["matplotlib"].use("Agg")
        else:
            os.environ["MPLBACKEND"] = "Agg"
        _file_names_as_given(sys.stdout)
        try:
            with escaped_output(), _warnings_unless_failed():
                return super().invoke(ctx)
        except UsageError as exc:
            click.echo(f"Error: {_one_line(exc)}", err=True)
            sys.exit(EXIT_USAGE)
        except QuadfddError as exc:
            click.echo(f"Error: {_one_line(exc)}", err=True)
            sys.exit(EXIT_RUNTIME)
        except (click.exceptions.Exit, click.ClickException, click.exceptions.Abort, SystemExit):
            raise
        except KeyboardInterrupt:
            _SIGINT["handled"] = True
            click.echo("Error: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except MemoryError:  # the command's memory bound (quadfdd.core.memory.bounded), or the machine's
            from quadfdd.core.memory import out_of_memory

            click.echo(f"Error: {out_of_memory(ctx.params.get('max_memory'))}", err=True)
            sys.exit(EXIT_RUNTIME)
        except OSError as exc:
            if exc.errno in _FULL and exc.filename is None:  # the output stream (a file's own write says its name)
                _output_failed(exc)
            if exc.errno != errno.ENAMETOOLONG:
                _unexpected(exc)
            # a path over the system's limit (PATH_MAX), wherever it was first used
            name = printable(exc.filename or "a path")
            click.echo(f"Error: {name if len(name) <= 60 else name[:57] + '...'}: the path is too long for the "
                       f"system ({exc.strerror}); give a shorter path", err=True)
            sys.exit(EXIT_USAGE)
        except Exception as exc:
            if _SIGINT["count"]:  # the interrupt's own consequence (numba's compiler stopped half-way): no bug
                _SIGINT["handled"] = True
                click.echo("Error: interrupted", err=True)
                sys.exit(EXIT_INTERRUPTED)
            _unexpected(exc)


def _one_line_per_echo(cmd) -> None:
    """Run `cmd`'s own code (and its sub-commands') with strictly escaped output: a value it prints (a file
    name, a model's notes, a string from a log) cannot start a line of its own (`quadfdd.core.terminal`); and
    within the memory limit (`quadfdd.core.memory.bounded`, ``--max-memory`` where the command has it)."""
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            _one_line_per_echo(sub)
    if cmd.callback is None or getattr(cmd.callback, "_escaped", False):
        return
    callback = cmd.callback

    @functools.wraps(callback)
    def escaped(*args, **kwargs):
        from quadfdd.core.memory import bounded

        with escaped_output(strict=True), bounded(kwargs.get("max_memory")):
            return callback(*args, **kwargs)

    escaped._escaped = True
    cmd.callback = escaped


#: a write that failed for want of room: the disk or the quota is full, the file too large
_FULL = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _output_failed(exc: OSError):
    """The command's output could not be written (stdout on a full disk): one line on stderr, status 1."""
    try:
        sys.stderr.write(f"Error: cannot write the output: {exc.strerror or exc}; free some space or write elsewhere\n")
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    _exit_now(EXIT_RUNTIME, flush=False)


def _unexpected(exc: Exception):
    if os.environ.get("QUADFDD_DEBUG"):
        raise exc
    click.echo(f"Error: unexpected {type(exc).__name__}: {_one_line(exc)} (a bug in quadfdd: please "
               "report it; set QUADFDD_DEBUG=1 for the traceback)", err=True)
    sys.exit(EXIT_RUNTIME)


def _file_names_as_given(stream) -> None:
    """Let `stream` print a file name that is not UTF-8 with its own bytes (Python holds them as
    surrogates, which a strict UTF-8 stream refuses with an error after the work)."""
    try:
        stream.reconfigure(errors="surrogateescape")
    except (AttributeError, ValueError, OSError):  # not a text stream that can be reconfigured
        pass


@contextlib.contextmanager
def _warnings_unless_failed():
    """Hold the library's warnings (numpy, pandas) back while the command runs: a command that fails
    ends in its one `Error:` line alone; one that succeeds shows each distinct one after its output, as
    one line (``warning: RuntimeWarning: overflow encountered in multiply``), not a location and a line
    of library source."""
    failed = True
    try:
        with warnings.catch_warnings(record=True) as caught:
            try:
                yield
                failed = False
            except SystemExit as exc:
                failed = exc.code not in (0, None)
                raise
    finally:
        shown = dict.fromkeys((w.category.__name__, " ".join(str(w.message).split())) for w in caught) if not failed else {}
        for category, message in shown:
            click.echo(f"warning: {category}: {printable(message)}", err=True)


def _one_line(exc: BaseException) -> str:
    """An error as one line, its control characters escaped (it may name a hostile file)."""
    return printable(" ".join(str(exc).split()) or type(exc).__name__)


def run() -> None:
    """The `quadfdd` program: `main`, then an exit that an interrupt cannot turn into a traceback.

    An interrupted command has printed its one line and cleaned up its outputs on the way out; the
    process then ends at once (`os._exit`) instead of waiting for running workers and background
    threads to finish their task at interpreter exit (seconds); the workers end with it
    (`parallel.die_with_parent`). A Ctrl-C that arrives after the command (while Python shuts down)
    gives the same one line and status 130, not status -2 and a traceback.
    """
    import signal

    signal.signal(signal.SIGINT, _on_sigint)
    sys.unraisablehook = _quiet_dropped_interrupt(sys.unraisablehook)
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = exc.code
    except OSError as exc:  # click writing its own output (--version, --help) to a full disk
        if exc.errno in _FULL:
            _output_failed(exc)
        raise
    except KeyboardInterrupt:  # between the command's own handler and here
        _SIGINT["handled"] = True
        click.echo("Error: interrupted", err=True)
        code = EXIT_INTERRUPTED
    try:  # what is still buffered: a full disk under stdout is said here, not by the interpreter at exit
        sys.stdout.flush()
    except OSError as exc:
        if exc.errno in _FULL:
            _output_failed(exc)
        raise
    if code == EXIT_INTERRUPTED:
        _exit_now(code)
    signal.signal(signal.SIGINT, lambda *_: _interrupted_at_exit())
    sys.exit(code)


#: how the command line's Ctrl-C went: interrupts received, and whether the command has handled one
_SIGINT = {"count": 0, "handled": False}
#: seconds an interrupt may go unhandled before it is raised again, and then before the process ends
SIGINT_GRACE_S = 1.5


def _on_sigint(signum, frame) -> None:
    """Ctrl-C: raise KeyboardInterrupt, as Python does, and make sure it is not lost.

    An interrupt that lands while C code calls back into Python (numba's compiler, through ctypes) is
    printed as "Exception ignored" and dropped, and the command would run on to the end. A watchdog
    therefore raises it again if the command has not handled it within `SIGINT_GRACE_S`, and ends the
    process with the one line and status 130 if that too is lost.
    """
    import threading

    _SIGINT["count"] += 1
    if _SIGINT["count"] == 1:
        threading.Thread(target=_sigint_watchdog, name="quadfdd-sigint", daemon=True).start()
    raise KeyboardInterrupt


def _quiet_dropped_interrupt(hook):
    """An unraisable-exception hook that says nothing of an interrupt C code dropped (the watchdog
    raises it again, and the command then says its one line); anything else goes to `hook`."""

    def quiet(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
        hook(unraisable)

    return quiet


def _sigint_watchdog() -> None:
    import signal
    import time

    time.sleep(SIGINT_GRACE_S)
    if _SIGINT["handled"]:
        return
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(SIGINT_GRACE_S)
    if not _SIGINT["handled"]:
        _interrupted_at_exit()


def _interrupted_at_exit() -> None:
    try:
        sys.stderr.write("Error: interrupted\n")
    finally:
        _exit_now(EXIT_INTERRUPTED)


def _exit_now(code: int, flush: bool = True) -> None:
    """Flush the output, stop the worker processes this process started, end the process."""
    import multiprocessing

    for stream in (sys.stdout, sys.stderr) if flush else ():
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said
            pass
    for child in multiprocessing.active_children():
        child.terminate()
    os._exit(code)


#: the sections of ``quadfdd --help``, each command once (tests/test_front_door.py checks it)
SECTIONS = (("The paper's experiment, on simulated runs", ("reproduce", "simulate", "fit", "diagnose", "evaluate",
                                                            "model")),
            ("Flight logs and live streams", ("log", "fleet", "logs-info", "live", "replay", "export")),
            ("Measured and benchmark data", ("rig", "tep")))
#: each command's line in ``quadfdd --help`` (its --help has the whole description)
SHORT_HELP = {
    "reproduce": "The paper's experiment end to end, with a report.",
    "simulate": "Simulate the hover stand: a dataset of runs.",
    "fit": "Fit the four stage monitors on healthy data.",
    "diagnose": "Diagnose every run of DATA with a fitted MODEL.",
    "evaluate": "Monte-Carlo: the pipeline's variants beside two baselines.",
    "model": "Fit the hybrid model; the paper's Table 3 as found here.",
    "log": "Score flight logs: detection, delay, verdict.",
    "fleet": "Score every log some paths or globs match, in one table.",
    "logs-info": "What a flight log holds and where it can be analysed.",
    "live": "Score a live MAVLink stream (or a recorded .tlog).",
    "replay": "Send a recorded flight as MAVLink to a link or a .tlog.",
    "export": "Write a flight log in the dataset schema (for fit).",
    "rig": "The models against the measured Quanser rig.",
    "tep": "PCA monitoring on the Tennessee Eastman benchmark.",
}


@click.group(cls=_Group, epilog="Start with 'quadfdd reproduce --out report' (the paper's experiment, a report in "
                                "report/index.html) or 'quadfdd log FLIGHT.ulg --train HEALTHY.ulg' (a flight log "
                                "scored with a model of healthy flights). 'quadfdd COMMAND --help' shows a command's "
                                "options and their defaults.")
@click.version_option(__version__, prog_name="quadfdd")
def main():
    """Fault detection and diagnosis for quadrotors: simulate, model, monitor, diagnose."""


# Sub-commands register after the group; each module imports only click at import time, so that
# `quadfdd --help` stays fast.
from quadfdd.cli.export import export_command  # noqa: E402
from quadfdd.cli.flight import fleet_command, log_command  # noqa: E402
from quadfdd.cli.live import live_command  # noqa: E402
from quadfdd.cli.logs import logs_info  # noqa: E402
from quadfdd.cli.model import model_command  # noqa: E402
from quadfdd.cli.pipeline import diagnose_command, evaluate_command, fit_command, reproduce_command  # noqa: E402
from quadfdd.cli.replay import replay_command  # noqa: E402
from quadfdd.cli.rig import rig_command  # noqa: E402
from quadfdd.cli.simulate import simulate_command  # noqa: E402
from quadfdd.cli.tep import tep as _tep  # noqa: E402

for _command in (reproduce_command, simulate_command, fit_command, diagnose_command, evaluate_command, _tep,
                 logs_info, log_command, fleet_command, live_command, replay_command, export_command, model_command, rig_command):
    _command.short_help = SHORT_HELP[_command.name]
    main.add_command(_command)
