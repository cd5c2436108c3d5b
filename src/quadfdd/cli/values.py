"""Click value types shared by the commands: values the library would refuse late are refused at parsing.

A bad value is a usage error (exit status 2, like every click usage error), named with its option.
"""

from __future__ import annotations

import math

import click

#: the vehicle parameter presets of `simulate` and `reproduce` (`quadfdd.vehicle.params.PARAM_PRESETS`)
PARAMS_CHOICES = ["table5", "paper", "quanser", "measured"]
PARAMS_HELP = ("Vehicle parameters: the paper's Table 5 (table5, = paper), Quanser's exact constants (quanser), or "
               "those identified on the measured Quanser rig (measured, see quadfdd rig).")


class FiniteFloat(click.ParamType):
    """A finite float (no nan, no inf), optionally bounded below: ``FiniteFloat(min=0, min_open=True)``."""

    name = "number"

    def __init__(self, min: float | None = None, min_open: bool = False):
        self.min, self.min_open = min, min_open

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.min is not None and (number < self.min or (self.min_open and number == self.min)):
            self.fail(f"{value!r} must be {'>' if self.min_open else '>='} {self.min:g}", param, ctx)
        return number


class LogFile(click.Path):
    """A flight log's path (a file, never a folder): a folder is refused with what to give instead, `hint`
    formatted with the folder (``quadfdd fleet FOLDER`` scores every log under it)."""

    def __init__(self, hint: str = "'quadfdd fleet {}' scores every log under it"):
        super().__init__(dir_okay=False)
        self.hint = hint

    def convert(self, value, param, ctx):
        import os

        if os.path.isdir(value):
            self.fail(f"{value} is a folder, not a log file; {self.hint.format(value)}", param, ctx)
        return super().convert(value, param, ctx)


def non_empty(ctx, param, value):
    """Click callback refusing an empty string (or an empty item of a repeated option)."""
    values = value if isinstance(value, tuple) else (value,)
    if any(v is not None and not str(v).strip() for v in values):
        raise click.BadParameter("must not be empty", ctx=ctx, param=param)
    return value


def scheduler_address(ctx, param, value):
    """Click callback: ``local``, or a Dask scheduler address with its port (``tcp://HOST:PORT``, ``HOST:PORT``;
    an ``inproc://`` address as it is). An address without a port is a usage error here, not a failed
    connection after the logs were read."""
    if value is None or value == "local" or value.startswith("inproc://"):
        return value
    host, _, port = value.split("://", 1)[-1].rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise click.BadParameter(f"{value!r} is not a scheduler address: give tcp://HOST:PORT or 'local'",
                                 ctx=ctx, param=param)
    return value


def count(n: int, word: str, plural: str | None = None) -> str:
    """'1 run', '3 runs' (`plural` for irregular words)."""
    return f"{n} {word if n == 1 else plural or word + 's'}"


#: pymavlink's network connection strings (`mavutil.mavlink_connection`): never a path
LINK_SCHEMES = ("tcp:", "tcpin:", "udp:", "udpin:", "udpout:", "udpbcast:", "mcast:", "ws:", "wss:", "wsserver:",
                "uds:", "unix:")
#: the suffixes pymavlink reads as a recorded file even with a ':' in the name
_LOG_SUFFIXES = (".tlog", ".log", ".raw", ".mavlink")


def check_link(url: str, sending: bool = False) -> None:
    """Refuse a `live` or `replay` URL that is neither a connection, a .tlog nor an existing serial device.

    pymavlink takes any other name for a serial port and fails deep inside (no pyserial, no such device),
    so a missing file, a folder or an empty file is named here instead. `sending`: the URL is `replay`'s
    target (a .tlog there is a file to write, checked by `check_output`).
    """
    import re
    from pathlib import Path

    from quadfdd.core.errors import MissingDependencyError, QuadfddError, UsageError

    if url.lower().startswith(LINK_SCHEMES):
        return
    device = url.split(",")[0]  # a serial device may carry its baud rate: /dev/ttyUSB0,57600
    path = Path(device)
    suffix = path.suffix.lower()
    if ":" in device and suffix not in _LOG_SUFFIXES and not path.exists():  # HOST:PORT, a UDP link
        return
    if sending and suffix == ".tlog":
        return
    what = (("a connection (udpout:HOST:PORT, tcp:HOST:PORT), a serial device or a .tlog file to write") if sending
            else "a connection (udpin:HOST:PORT, tcp:HOST:PORT), a serial device or a recorded .tlog")
    if path.is_dir():
        raise UsageError(f"URL {url!r} is a folder; give {what}")
    windows_port = re.fullmatch(r"com\d+", device.lower()) is not None
    if not path.exists() and not windows_port:
        raise UsageError(f"URL {url!r}: no such file or device; give {what}")
    if path.is_file():
        if path.stat().st_size == 0:
            raise QuadfddError(f"{path.name} is empty; give {what}")
        return  # a file: the stream's reader says whether it is a .tlog
    try:
        import serial  # noqa: F401  (pymavlink opens a serial device through pyserial)
    except ImportError:
        raise MissingDependencyError(f"URL {url!r} is a device, read as a serial port: that needs pyserial; install "
                                     "it with: pip install pyserial") from None
