"""``quadfdd logs-info``: what a flight log holds, how it was read, and where it can be analysed."""

from __future__ import annotations

import math

import click

from quadfdd.cli.values import FiniteFloat, LogFile
from quadfdd.core.jsonutil import dumps, error_entry
from quadfdd.logs.timeline import thresholds as seg_defaults


def segment_options(command):
    """The segment-selection options (`quadfdd.logs.timeline.segments`), shared by the commands that read logs."""
    options = [
        click.option("--min-throttle", type=FiniteFloat(min=0), default=seg_defaults.MIN_THROTTLE, show_default=True,
                     help="Mean normalised motor command above which the vehicle counts as airborne."),
        click.option("--max-tilt", "max_tilt_deg", type=FiniteFloat(min=0), default=round(math.degrees(seg_defaults.MAX_TILT), 6),
                     show_default=True, help="Largest tilt (deg) of a steady sample."),
        click.option("--max-rate", type=FiniteFloat(min=0), default=seg_defaults.MAX_RATE, show_default=True,
                     help="Largest body rate (rad/s) of a steady sample."),
        click.option("--min-duration", type=FiniteFloat(min=0), default=seg_defaults.MIN_DURATION, show_default=True,
                     help="Steady flight (s) a segment must hold."),
        click.option("--skip-start", type=FiniteFloat(min=0), default=seg_defaults.SKIP_START, show_default=True,
                     help="Seconds dropped at the start of each flight."),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def segment_thresholds(min_throttle, max_tilt_deg, max_rate, min_duration, skip_start) -> dict:
    """`select_segment` keyword arguments from the values of `segment_options`."""
    return {"min_throttle": min_throttle, "max_tilt": math.radians(max_tilt_deg), "max_rate": max_rate,
            "min_duration": min_duration, "skip_start": skip_start}


def read_options_decorator(command):
    """--rate, --airframe, --battery-voltage, --system, --max-memory (the command pops the last two with
    `log_selection`)."""
    for option in reversed([
        click.option("--rate", "rate_hz", type=FiniteFloat(min=0, min_open=True), default=None,
                     help="Time-base rate (Hz); default: the attitude topic's own rate."),
        click.option("--airframe", default="auto", show_default=True,
                     help="auto: the vehicle the log describes (ArduPilot FRAME_CLASS/FRAME_TYPE, PX4 MAV_TYPE "
                          "and rotor geometry, a tlog's HEARTBEAT; quad-x when it names none); or a preset: "
                          "quad-x (PX4/ArduPilot order), hexa-x, hexa-plus, octo-x, octo-plus (ArduPilot "
                          "order), quad-plus, quanser-hover. Vehicles that are not multirotors are refused."),
        click.option("--battery-voltage", type=FiniteFloat(min=0, min_open=True), default=None,
                     help="Battery voltage (V) to assume when the log has none."),
        click.option("--system", "system", type=click.IntRange(0, 255), default=None,
                     help="MAVLink system id of the vehicle to read from a .tlog holding several "
                          "(logs-info lists them)."),
        click.option("--max-memory", "max_memory", default=None,
                     help="Memory a log may take to read (8G, 500M); default $QUADFDD_MEMORY_LIMIT or 4G. A log "
                          "whose estimate exceeds it is refused before reading."),
    ]):
        command = option(command)
    return command


def log_selection(kw: dict) -> dict:
    """The `read_log` options of `read_options_decorator` beyond rate, airframe and battery (popped from `kw`)."""
    chosen = {"system": kw.pop("system", None), "max_memory": kw.pop("max_memory", None)}
    return {k: v for k, v in chosen.items() if v is not None}


@click.command("logs-info")
@click.argument("files", nargs=-1, required=True, type=LogFile("give the logs in it ('{}/*')"))
@read_options_decorator
@segment_options
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document instead of text.")
def logs_info(files, rate_hz, airframe, battery_voltage, min_throttle, max_tilt_deg, max_rate, min_duration,
              skip_start, as_json, **kw):
    """Read flight logs (.ulg, .bin, .tlog) and print topics used, duration, rate, what was estimated,
    what was repaired and the analysable segments; a .tlog holding several vehicles lists them."""
    from quadfdd.core.errors import QuadfddError
    from quadfdd.core.terminal import printable
    from quadfdd.logs.formats import describe_raw, read_raw
    from quadfdd.logs.read import build_flight_log
    from quadfdd.logs.timeline.segments import select_segment
    from quadfdd.logs.tlog import MixedLogError, describe_systems
    from quadfdd.vehicle.airframe import airframe_preset

    reports, errors, selection = [], {}, log_selection(kw)
    vehicle = None if airframe == "auto" else airframe_preset(airframe)
    for path in files:
        try:
            raw = read_raw(path, n_motors=None if vehicle is None else vehicle.n_motors, **selection)
        except MixedLogError as exc:  # describe the vehicles: the user picks one with --system
            reports.append((None, {"source": str(path), "systems": exc.systems, "error": str(exc),
                                   "text": f"{path}: MAVLink telemetry log of several vehicles: "
                                           f"{describe_systems(exc.systems)}; give --system N"}, None))
            continue
        except QuadfddError as exc:  # as `log`: one file that cannot be read does not cost the others'
            if len(files) == 1:
                raise
            errors[path] = printable(" ".join(str(exc).split()))
            continue
        try:
            log = build_flight_log(raw, rate_hz=rate_hz, airframe=vehicle, battery_voltage=battery_voltage)
        except QuadfddError as exc:  # readable, but not as a frame: say what it has and what is missing
            reports.append((None, {**describe_raw(raw), "error": str(exc),
                                   "text": describe_raw(raw)["text"] + "\nnot analysable: " + printable(exc)}, None))
            continue
        try:
            segs = select_segment(log.frame, **segment_thresholds(min_throttle, max_tilt_deg, max_rate,
                                                                    min_duration, skip_start))
            segments, problem = segs.to_dict()["segments"], None
        except QuadfddError as exc:  # reading worked; say why nothing is analysable
            segments, problem = [], str(exc)
        reports.append((log, segments, problem))
    if as_json:
        click.echo(dumps("logs-info", [{"meta": log.meta, "segments": segments, "segment_error": problem}
                                        if log is not None else {"meta": None, **segments}
                                        for log, segments, problem in reports], key="logs",
                           errors=[error_entry(path, why) for path, why in errors.items()]))
        _failed(errors, files)
        return
    for log, segments, problem in reports:
        if log is None:
            for line in (*segments["text"].split("\n"), ""):  # its lines escaped one by one where made
                click.echo(line)
            continue
        for line in log.summary().split("\n"):
            click.echo(line)
        for s in segments:
            repaired = f", {s['repaired_s']:.1f} s repaired" if s["repaired_s"] else ""
            # steady time counts samples x period, one period more than stop - start when all are steady:
            # never shown above the segment's own length
            click.echo(f"segment: {s['start_s']:.2f}..{s['stop_s']:.2f} s ({s['duration_s']:.1f} s, "
                       f"{min(s['steady_s'], s['duration_s']):.1f} s steady{repaired})")
        if problem:
            click.echo(f"segment: none ({problem})")
        click.echo("")
    for why in errors.values():
        click.echo(f"not read: {why}")
    _failed(errors, files)


def _failed(errors: dict, files) -> None:
    """Exit 1 after the output when a log could not be read (as `log` and `fleet` do)."""
    if errors:
        import sys

        click.echo(f"Error: {len(errors)} of {len(files)} log(s) could not be read", err=True)
        sys.exit(1)
