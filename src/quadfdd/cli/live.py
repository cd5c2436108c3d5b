"""``quadfdd live``: a MAVLink stream of one vehicle scored sample by sample."""

from __future__ import annotations

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.values import FiniteFloat
from quadfdd.jsonutil import dumps

#: the stream the options set (their defaults are the options')
MAVLINK_SAMPLES = "quadfdd.io.mavlink_stream:mavlink_samples"


@click.command("live")
@click.argument("url")
@click.option("--model", "model_path", required=True, type=click.Path(dir_okay=False),
              help="A model saved by 'quadfdd log --train HEALTHY... --save model.zip'.")
@click.option("--system", type=click.IntRange(1, 255), default=None,
              help="The vehicle's MAVLink system id; default the first system whose HEARTBEAT is an autopilot's.")
@click.option("--notify", is_flag=True,
              help="Send alarms and verdicts back on the link as STATUSTEXT (the ground station shows them; "
                   "at most one per second).")
@click.option("--max-samples", type=int, default=None, help="Stop after this many samples.")
@click.option("--timeout", type=FiniteFloat(min=0, min_open=True), default=Default(MAVLINK_SAMPLES, "timeout"),
              show_default=True,
              help="Stop when nothing has arrived for this long (s).")
@click.option("--wait", type=FiniteFloat(min=0, min_open=True), default=None,
              help="Wait this long (s) for the first message; default --timeout.")
@click.option("--setpoint-wait", "setpoint_wait", type=FiniteFloat(min=0, min_open=True),
              default=Default(MAVLINK_SAMPLES, "setpoint_wait_s"), show_default=True,
              help="A model scoring angle − setpoint waits this long (s of stream) for the first ATTITUDE_TARGET.")
@click.option("--battery-voltage", type=FiniteFloat(min=0, min_open=True), default=None,
              help="Battery voltage (V) while the stream sends none.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per event, then a summary.")
def live_command(url, model_path, system, notify, max_samples, timeout, wait, setpoint_wait, battery_voltage,
                 as_json):
    """Score a live MAVLink stream (e.g. udpin:127.0.0.1:14550, or a recorded .tlog); print alarms and
    verdicts as they happen, then what the link delivered, lost and ignored."""
    from quadfdd.diagnosis.flight import FlightFDD
    from quadfdd.diagnosis.live import LiveMonitor
    from quadfdd.errors import QuadfddError, UsageError
    from quadfdd.io.mavlink_notify import Notifier
    from quadfdd.io.mavlink_stream import mavlink_samples

    if max_samples is not None and max_samples < 1:
        raise UsageError(f"--max-samples must be >= 1, got {max_samples}")
    model = FlightFDD.load(model_path)
    monitor = LiveMonitor(model, background=True)  # explanations off the sample path
    for note in monitor.notes:
        click.echo(f"note: {note}", err=True)
    needs_setpoint = "error" in model.angles_used_.values()
    stream = mavlink_samples(url, timeout=timeout, first_timeout=wait, max_samples=max_samples, n_motors=monitor.n_motors,
                             battery_voltage=battery_voltage, system=system, needs_setpoint=needs_setpoint,
                             setpoint_wait_s=setpoint_wait)
    if notify and stream.recorded:
        stream.close()
        raise UsageError("--notify needs a link to send on; a recorded .tlog has none")
    notifier = Notifier(stream.conn) if notify else None

    def emit(events):
        for event in events:
            if as_json:
                click.echo(dumps("live", event.to_dict()))
            else:
                click.echo(f"t={event.t:8.2f} s  {event.kind.upper():7s} {event.message}")
            if notifier is not None:
                notifier.notify(event.to_dict(), stream.link.system)

    error, interrupted, rate_checked = None, False, False
    with stream:
        try:
            doing = f"reading the recorded {url}" if stream.recorded else f"listening on {url}"  # the port is bound
            click.echo(f"{doing} (stages {', '.join(monitor.stages)})", err=True)
            for sample in stream:
                if notifier is not None:
                    notifier.tick(sample["t"], stream.link.system)
                emit(monitor.update(sample))
                if not rate_checked and stream.rate_hz is not None:
                    rate_checked = True
                    check_rate(stream.rate_hz, model.rate_hz_)
        except QuadfddError as exc:  # refused or stopped by the stream: the summary first, then the error
            if not stream.received_any:
                raise
            error = exc
        except KeyboardInterrupt:  # Ctrl-C ends a live session: its summary, then exit 130
            interrupted = True
        emit(monitor.close())
        if notifier is not None:
            notifier.close(stream.link.system)
    summary = _summary(monitor, stream, notifier)
    if as_json:
        click.echo(dumps("live", {"kind": "summary", **summary}))
    else:
        _print_summary(summary)
    if error is not None:
        raise error
    if interrupted:
        raise KeyboardInterrupt


def check_rate(stream_hz: float, model_hz: float) -> None:
    """Refuse a stream whose rate is outside the live monitor's `RATE_RANGE` of the model's (once, with the
    reason)."""
    from quadfdd.diagnosis.live import RATE_RANGE
    from quadfdd.errors import QuadfddError
    from quadfdd.io.mavlink_stream import RATE_WINDOW

    lo, hi = RATE_RANGE
    if not lo <= stream_hz / model_hz <= hi:
        raise QuadfddError(
            f"the stream sends ATTITUDE at {stream_hz:.3g} Hz (median of up to {RATE_WINDOW} intervals of its own "
            f"time stamps) but the model was fitted at {model_hz:.3g} Hz: outside {lo:g}-{hi:g} x, its limits do not "
            f"apply; stream ATTITUDE at about {model_hz:.3g} Hz, or fit the model on a log at the stream's rate")


def _summary(monitor, stream, notifier) -> dict:
    # the flight's verdict: the fields `quadfdd log --json` gives for the same flight
    summary = {**monitor.summary(), "skipped": stream.n_skipped + monitor.n_skipped,
               "verdicts": [e.message for e in monitor.events if e.kind == "verdict"], "stream": stream.summary()}
    if notifier is not None:
        summary["notified"] = notifier.summary()
    if monitor.n_scored == 0:
        missing = stream.missing()
        withheld = stream.summary()["withheld"]
        if monitor.n_seen == 0 and missing:
            summary["reason"] = "no complete sample: never received " + "; ".join(missing)
        elif monitor.n_seen == 0:
            summary["reason"] = ("no complete sample: " + ", ".join(f"{v} {k.replace('_', ' ')}"
                                                                     for k, v in withheld.items() if v))
        elif summary["counts"]["airborne"] == 0:
            summary["reason"] = "no sample was airborne (armed, not landed, mean throttle at or above the " \
                                "model's min_throttle)"
        else:
            c = summary["counts"]
            summary["reason"] = (f"none of the {c['airborne']} airborne samples was scored: {c['settling']} in the "
                                 f"take-off settling time, {c['outside']} outside the model's envelope, "
                                 f"{c['repaired']} repaired")
    return summary


def _print_summary(s: dict) -> None:
    """The summary as text, the counts of samples last."""
    st = s["stream"]
    rate = "rate unknown" if st["rate_hz"] is None else f"{st['rate_hz']:.3g} Hz"
    click.echo(f"stream: system {st['system']}, {rate}; {st['packets']} packets, {st['lost']} lost, "
               f"{st['duplicates']} duplicated, {st['out_of_order']} out of order, {st['undecodable']} undecodable, "
               f"{st['unknown']} unknown")
    ign = st["ignored"]
    ignored = [f"{n} from system {k}" for k, n in ign["other_systems"].items()]
    ignored += [f"{n} from component {k}" for k, n in ign["other_components"].items()]
    if ign["before_vehicle"]:
        ignored.append(f"{ign['before_vehicle']} before the vehicle's HEARTBEAT")
    if ignored:
        click.echo(f"ignored: {', '.join(ignored)}")
    withheld = [f"{n} {k.replace('_', ' ')}" for k, n in st["withheld"].items() if n]
    if withheld:
        click.echo(f"samples withheld: {', '.join(withheld)}")
    if "notified" in s:
        n = s["notified"]
        click.echo(f"ground station told: {n['sent']} STATUSTEXT, {n['dropped']} dropped by the rate limit "
                   f"(one per {n['min_interval_s']:g} s)")
    if s["skipped"]:
        click.echo(f"{s['skipped']} message(s) or sample(s) with NaN/inf values skipped")
    click.echo(f"{s['samples']} samples, {s['scored']} scored, {s['alarms']} alarm(s); verdict: {s['status']}"
               + (f" ({s['reason']})" if s.get("reason") else "")
               + (f", motors {', '.join(map(str, s['components']))}" if s["components"] else ""))
