"""``quadfdd live``: a MAVLink stream scored sample by sample, one vehicle or several of one link (each its own
scorer and model)."""

from __future__ import annotations

import contextlib

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.values import FiniteFloat, check_link
from quadfdd.core.jsonutil import dumps

#: the stream the options set (their defaults are the options')
MAVLINK_SAMPLES = "quadfdd.mavlink.stream:mavlink_samples"


@click.command("live")
@click.argument("url")
@click.option("--model", "model_paths", required=True, multiple=True, metavar="[SYS=]FILE",
              help="A model saved by 'quadfdd log --train HEALTHY... --save model.zip'; SYS=FILE: the model of "
                   "the vehicle with MAVLink system id SYS (repeatable; a FILE without SYS serves the others).")
@click.option("--system", "systems", type=click.IntRange(1, 255), multiple=True,
              help="The vehicle's MAVLink system id (repeatable: each vehicle its own scorer); default the first "
                   "system whose HEARTBEAT is an autopilot's.")
@click.option("--all-systems", is_flag=True,
              help="Score every vehicle of the link (each system whose HEARTBEAT is an autopilot's), each with "
                   "its own scorer.")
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
def live_command(url, model_paths, systems, all_systems, notify, max_samples, timeout, wait, setpoint_wait,
                 battery_voltage, as_json):
    """Score a live MAVLink stream (e.g. udpin:127.0.0.1:14550, or a recorded .tlog); print alarms and
    verdicts as they happen, then what the link delivered, lost and ignored. Several vehicles of one
    link (--system repeated, --model SYS=FILE, --all-systems) are scored side by side."""
    from quadfdd.core.errors import QuadfddError, UsageError
    from quadfdd.mavlink.stream import mavlink_samples

    if max_samples is not None and max_samples < 1:
        raise UsageError(f"--max-samples must be >= 1, got {max_samples}")
    check_link(url)
    models = _Models(model_paths)
    watched = list(dict.fromkeys([*systems, *models.by_system]))
    several = all_systems or len(watched) > 1
    if not several or all_systems:  # every vehicle that may appear has a model
        models.require(watched[0] if watched and not all_systems else None)
    proto = models.default or next(iter(models.by_system.values()))
    n_motors = {m.airframe_.n_motors for m in models.all()}
    if len(n_motors) > 1:
        raise UsageError(f"the models are for vehicles of {sorted(n_motors)} motors: one link's vehicles are scored "
                         "with models of one motor count")
    stream = mavlink_samples(url, timeout=timeout, first_timeout=wait, max_samples=max_samples,
                             n_motors=proto.airframe_.n_motors, battery_voltage=battery_voltage,
                             system=None if several or not watched else watched[0],
                             needs_setpoint=any("error" in m.angles_used_.values() for m in models.all()),
                             setpoint_wait_s=setpoint_wait, vehicles=("all" if all_systems else watched) if several
                             else None)
    if notify and stream.recorded:
        stream.close()
        raise UsageError("--notify needs a link to send on; a recorded .tlog has none")
    watches, running = {}, []

    def watch(system):
        if system not in watches:
            watches[system] = _Watch(models.require(system), stream, system if several else None, notify, as_json)
            if running:  # a vehicle heard first now: its monitor is set-up too
                freeze_setup()
        return watches[system]

    single = watched[0] if watched else None  # the one vehicle's key when there is one
    for system in watched if several else [single]:
        watch(system)
    error, interrupted = None, False
    with stream, _terminate_as_interrupt(), _unfrozen_after():
        try:
            stages = sorted({s for w in watches.values() for s in w.monitor.stages})
            doing = f"reading the recorded {url}" if stream.recorded else f"listening on {url}"  # the port is bound
            click.echo(f"{doing} (stages {', '.join(stages)})", err=True)
            freeze_setup()
            running.append(True)
            for item in stream:
                system, sample = item if several else (single, item)
                watch(system).update(sample)
        except QuadfddError as exc:  # refused or stopped by the stream: the summary first, then the error
            if not stream.received_any:
                raise
            error = exc
        except KeyboardInterrupt:  # Ctrl-C ends a live session: its summary, then exit 130
            interrupted = True
        for w in watches.values():
            w.close()
    for w in watches.values():
        w.print_summary()
    if several:
        link = {"kind": "link", **stream.link.summary()}
        if as_json:
            click.echo(dumps("live", link))
        else:
            click.echo(f"link: vehicles {', '.join(map(str, link['vehicles'])) or 'none'}; {link['undecodable']} "
                       f"undecodable; ignored {sum(link['other_systems'].values())} from other systems, "
                       f"{link['before_vehicle']} before a vehicle's HEARTBEAT")
    if error is not None:
        raise error
    if interrupted:
        raise KeyboardInterrupt
    if all(w.monitor.n_seen == 0 for w in watches.values()):  # the README: nothing usable is a failure (1)
        reasons = sorted({w.summary.get("reason") for w in watches.values()} - {None, ""})
        raise QuadfddError(f"the stream sent nothing usable ({'; '.join(reasons)})")


@contextlib.contextmanager
def _unfrozen_after():
    """The session's frozen objects handed back to the garbage collector when it ends (the command may run
    inside another program's process, as the tests run it)."""
    try:
        yield
    finally:
        import gc

        gc.unfreeze()


def freeze_setup() -> None:
    """Keep what is alive now (the models, the monitors, the libraries loaded) out of the garbage collector's
    full collections (`gc.freeze`; the session owns the process): a full collection walks every object it
    tracks, some 150 000 after the set-up, about 0.1 s on a 2-core machine (`benchmarks/live_vehicles.py`), a
    pause every stream of the link would wait out; frozen, it walks only what the session made since."""
    import gc

    gc.freeze()


@contextlib.contextmanager
def _terminate_as_interrupt():
    """SIGTERM (a supervisor stopping the session) ends it as Ctrl-C does: the summary, then exit 130."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    before = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)


class _Models:
    """The models of ``--model [SYS=]FILE``: the default one and one per system id, each file loaded once."""

    def __init__(self, given):
        from quadfdd.core.errors import UsageError
        from quadfdd.flight.model import FlightFDD

        self.default, self.by_system, loaded = None, {}, {}
        for option in given:
            head, sep, tail = option.partition("=")
            system, path = (int(head), tail) if sep and head.strip().isdigit() else (None, option)
            if system is not None and not 1 <= system <= 255:
                raise UsageError(f"--model {option}: a MAVLink system id is 1..255")
            if system is None and self.default is not None:
                raise UsageError(f"--model {option}: one model without SYS= serves every other vehicle; give the "
                                 "others as SYS=FILE")
            if path not in loaded:
                loaded[path] = FlightFDD.load(path)
            if system is None:
                self.default = loaded[path]
            else:
                self.by_system[system] = loaded[path]

    def all(self) -> list:
        return [m for m in (self.default, *self.by_system.values()) if m is not None]

    def require(self, system):
        """The model of `system` (its own, else the default); a usage error when there is none."""
        from quadfdd.core.errors import UsageError

        model = self.by_system.get(system, self.default)
        if model is None:
            raise UsageError(f"no model for system {system}: give --model FILE for the vehicles without SYS=FILE")
        return model


class _Watch:
    """One vehicle of the session: its live monitor, its view of the stream, what it tells and prints."""

    def __init__(self, model, stream, system, notify: bool, as_json: bool):
        from quadfdd.flight.live import LiveMonitor
        from quadfdd.mavlink.notify import Notifier
        from quadfdd.mavlink.vehicles import vehicle_stream

        self.model, self.system, self.as_json = model, system, as_json
        self.stream = stream if system is None else vehicle_stream(stream, system)
        self.monitor = LiveMonitor(model, background=True)  # explanations off the sample path
        self.notifier = Notifier(stream.conn, send=self.stream.send_to_vehicle) if notify else None
        self.rate_checked = False

    def _who(self) -> str:
        return "" if self.system is None else f"system {self.system}: "

    def update(self, sample) -> None:
        if self.notifier is not None:
            self.notifier.tick(sample["t"], self.stream.link.system)
        self.emit(self.monitor.update(sample))
        if not self.rate_checked and self.stream.rate_hz is not None:
            self.rate_checked = True
            check_rate(self.stream.rate_hz, self.model.rate_hz_)

    def emit(self, events) -> None:
        for event in events:
            if self.as_json:
                click.echo(dumps("live", {**event.to_dict(), **({} if self.system is None else {"system": self.system})}))
            else:
                click.echo(f"{self._who()}t={event.t:8.2f} s  {event.kind.upper():7s} {event.message}")
            if self.notifier is not None:
                self.notifier.notify(event.to_dict(), self.stream.link.system)

    def close(self) -> None:
        self.emit(self.monitor.close())
        if self.notifier is not None:
            self.notifier.close(self.stream.link.system)

    def print_summary(self) -> None:
        summary = self.summary = _summary(self.monitor, self.stream, self.notifier)
        if self.as_json:
            click.echo(dumps("live", {"kind": "summary", **({} if self.system is None else {"system": self.system}),
                                      **summary}))
        else:
            if self.system is not None:
                click.echo(f"system {self.system}:")
            _print_summary(summary)


def check_rate(stream_hz: float, model_hz: float) -> None:
    """Refuse a stream whose rate is outside the live monitor's `RATE_RANGE` of the model's (once, with the
    reason)."""
    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.live import RATE_RANGE
    from quadfdd.mavlink.roles import RATE_WINDOW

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
        st = summary["stream"]
        others = sorted(st["ignored"]["other_systems"], key=str)
        if monitor.n_seen == 0 and not st["packets"] and others:
            summary["reason"] = (f"system {st['system']} sent no packets; the link carried system(s) "
                                 f"{', '.join(map(str, others))} (--system one of them, or --all-systems)")
        elif monitor.n_seen == 0 and missing:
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
