"""``quadfdd replay``: a recorded flight sent as the MAVLink stream its autopilot would send."""

from __future__ import annotations

from pathlib import Path

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.logs import log_selection, read_options_decorator
from quadfdd.cli.values import FiniteFloat, check_link

SEVERITY_NAMES = {0: "EMERGENCY", 1: "ALERT", 2: "CRITICAL", 3: "ERROR", 4: "WARNING", 5: "NOTICE", 6: "INFO",
                  7: "DEBUG"}


@click.command("replay")
@click.argument("log_path", metavar="LOG", type=click.Path(dir_okay=False))
@click.argument("url")
@click.option("--speed", type=FiniteFloat(min=0), default=Default("quadfdd.mavlink.replay:send_flight", "speed"),
              show_default=True,
              help="Log seconds per second (4: four times faster than the flight); 0: as fast as possible "
                   "(over UDP the receiver may then drop what it cannot read in time).")
@click.option("--listen", type=FiniteFloat(min=0), default=0.0, show_default=True,
              help="Keep listening this long (s) after the last message for what comes back (STATUSTEXT).")
@click.option("--force", is_flag=True, help="Let a .tlog URL replace an existing file.")
@read_options_decorator
def replay_command(log_path, url, speed, listen, force, rate_hz, airframe, battery_voltage, **kw):
    """Send a recorded flight (.ulg, .bin, .tlog) to URL (udpout:HOST:PORT, tcp:HOST:PORT, or a .tlog file
    to write) as HEARTBEAT, SYS_STATUS, SERVO_OUTPUT_RAW, ATTITUDE_TARGET and ATTITUDE messages, paced by
    the log's time stamps; print the STATUSTEXT that comes back (e.g. from 'quadfdd live --notify').
    The stream comes from system --system (the vehicle read from a .tlog holding several), default 1."""
    from quadfdd.core.errors import UsageError
    from quadfdd.flight.model import read_options
    from quadfdd.logs.read import read_log
    from quadfdd.mavlink.replay import flight_rounds, open_sender, send_flight, wait_until, write_tlog

    if not _is_file_target(url) and (Path(url).is_file() or Path(url).suffix.lower() in (".ulg", ".bin", ".log")):
        raise UsageError(f"URL {url!r} is a file but not a .tlog: give a connection (udpout:HOST:PORT, "
                         "tcp:HOST:PORT, a serial device) or a .tlog file to write")
    check_link(url, sending=True)
    selection = log_selection(kw)
    system = selection.get("system") or 1
    if _is_file_target(url):  # a path that cannot be written is refused before the log is read
        from quadfdd.core.output import check_output

        check_output(url, inputs=[log_path], force=force, option="URL")
    log = read_log(log_path, **read_options(rate_hz, airframe, battery_voltage), **selection)
    meta = log.meta
    what = (f"{log_path}: {meta['n_samples']} samples, {meta['start_s']:.2f}..{meta['stop_s']:.2f} s at "
            f"{meta['rate_hz']:g} Hz")
    if _is_file_target(url):
        from quadfdd.core.output import atomic_write

        path = Path(url)
        with atomic_write(path) as tmp:
            done = write_tlog(flight_rounds(log), tmp, system=system)
        click.echo(f"wrote {done['messages']} messages ({done['rounds']} samples) of {what} to {path}", err=True)
        return
    click.echo(f"replaying {what} to {url} as system {system}, speed {speed:g}", err=True)

    def show(msg):
        if msg.get_type() == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
            click.echo(f"STATUSTEXT {SEVERITY_NAMES.get(msg.severity, msg.severity)} {text} "
                       f"(from system {msg.get_srcSystem()}, component {msg.get_srcComponent()})")

    conn = open_sender(url, system)
    try:
        done = send_flight(flight_rounds(log), conn, speed=speed, on_message=show)
        if listen:
            import time

            wait_until(conn, time.monotonic() + listen, show)
    finally:
        conn.close()
    click.echo(f"sent {done['messages']} messages ({done['rounds']} samples, {done['log_s']:.1f} s of log) in "
               f"{done['wall_s']:.1f} s", err=True)


def _is_file_target(url: str) -> bool:
    """A .tlog path (written), not a connection string."""
    return url.lower().endswith(".tlog") and not url.startswith(("udp", "tcp", "serial", "ws"))
