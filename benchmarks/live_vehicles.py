"""How many 222 Hz vehicles one core keeps up with in `quadfdd live`: decode and score in one process, with
the light MAVLink decoder beside pymavlink's.

Fits a `FlightFDD` on two RflyMAD hardware-in-the-loop logs (their flight before the fault onset, 222 Hz,
``../shared/data``) and flies the third as N vehicles (system ids 1..N, each packed by its own sender with
its own sequence numbers), one UDP datagram per vehicle and sample as `quadfdd replay` sends them; vehicle
k's datagrams arrive k/N of a period after vehicle 0's (vehicles are not in step). The datagrams go through
the live path in this process, without a socket: each parsed afresh (`parse_datagram`, by the light
decoder or by pymavlink), the link of each vehicle and its sample assembly (`mavlink_samples`'s
`SampleStream` with `Vehicles`), and one `LiveMonitor` per vehicle. Measured:

- **CPU per sample** (the process's CPU time over the samples scored): decode, link, assembly and score;
  the stream side and the scoring apart (the thread CPU time of each sample, and of its `update`); the
  same with pymavlink decoding, and the ratio; and the decoding alone (every datagram parsed), per packet,
  and the same packets read from a .tlog (pymavlink: its ``mavlogfile`` reader);
- **vehicles per core**: the sample period over the CPU per sample;
- **the worst wait of a stream**: the datagrams queued in arrival order on one core, each served for the
  thread CPU time it took here (`time.thread_time` from one sample to the next: its decoding, assembly
  and scoring): the longest any sample waited from its arrival to its score, at the N measured and, with
  the same service times, for other N up to the most one core keeps up with (the period over the CPU per
  sample) and for 100.

    PYTHONPATH=src python3 benchmarks/live_vehicles.py [--vehicles 8] [--seconds 12] [--repeat 2] [--readme README.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from live import LOGS, hil_logs_and_model  # noqa: E402
from quadfdd.flight.live import LiveMonitor  # noqa: E402
from quadfdd.mavlink.receive import SampleStream, decoder, parse_datagram  # noqa: E402
from quadfdd.mavlink.replay import flight_rounds, pack  # noqa: E402
from quadfdd.mavlink.stream import MESSAGES, SampleAssembler  # noqa: E402
from quadfdd.mavlink.vehicles import Vehicles  # noqa: E402

GOAL_VEHICLES = 100


class DatagramSource:
    """`MessageSource` for datagrams already received: each parsed afresh when its turn comes."""

    def __init__(self, datagrams, parse):
        self.datagrams, self.parse = iter(datagrams), parse
        self.pending: deque = deque()
        self.counts = {"datagrams": 0, "overflow": 0}
        self.sock = None

    def take(self, timeout):
        """The messages of the next datagram (`MessageSource.take`): each datagram handed over as it comes."""
        while not self.pending:
            data = next(self.datagrams, None)
            if data is None:
                return self.pending
            self.counts["datagrams"] += 1
            messages = self.parse(data)
            if messages:
                self.pending.append((messages, ("127.0.0.1", 14550)))
        return self.pending

    def close(self):
        pass


class _Closed:
    def close(self):
        pass


def vehicle_datagrams(log, n_vehicles: int, seconds: float):
    """(arrival s, datagram) of `n_vehicles` copies of `log`'s first `seconds`, in arrival order; and the
    packets a datagram holds on average."""
    from pymavlink.dialects.v20 import ardupilotmega as ml

    rounds = [(t, msgs) for t, msgs in flight_rounds(log) if t - log.frame["t"].iloc[0] <= seconds]
    period = 1.0 / log.meta["rate_hz"]
    out = []
    for k in range(n_vehicles):
        sender = ml.MAVLink(None, srcSystem=k + 1, srcComponent=1)
        lag = k / n_vehicles * period
        out += [(t + lag, b"".join(pack(m, sender) for m in msgs)) for t, msgs in rounds]
    out.sort(key=lambda x: x[0])
    return out, sum(len(msgs) for _, msgs in rounds) / len(rounds)


def run(model, datagrams, parse, n_vehicles: int):
    """(process CPU s, samples, per sample: its arrival s, its thread CPU s and that of its scoring) of the
    live path on `datagrams`."""
    arrivals = deque(t for t, _ in datagrams)
    vehicles = Vehicles("all", SampleAssembler(model.airframe_.n_motors))
    stream = SampleStream(_Closed(), "benchmark", vehicles, 1.0, None, vehicles, recorded=True, wanted=MESSAGES)
    stream.source = DatagramSource([d for _, d in datagrams], parse)
    # each vehicle's monitor built beforehand: the steady state is measured, not the first sample's set-up
    monitors = {k + 1: LiveMonitor(model, background=True) for k in range(n_vehicles)}
    when, cost, scoring, seen = [], [], [], 0
    clock = time.thread_time
    c0 = time.process_time()
    t_last = clock()
    for system, sample in stream:
        t_score = clock()
        monitors[system].update(sample)
        while seen < stream.source.counts["datagrams"]:  # the arrival of the datagram this sample came in
            t_arrival = arrivals.popleft()
            seen += 1
        now = clock()
        when.append(t_arrival)
        cost.append(now - t_last)
        scoring.append(now - t_score)
        t_last = now
    cpu = time.process_time() - c0
    for mon in monitors.values():
        mon.close()
    return cpu, len(cost), np.asarray(when), np.asarray(cost), np.asarray(scoring)


def recorded_decoding(datagrams, parse, repeat: int) -> dict:
    """Thread CPU per packet of reading the same packets from a .tlog: `recorded_messages` and pymavlink's
    ``mavlogfile`` (what ``quadfdd live x.tlog`` used before the light decoder)."""
    import struct
    import tempfile

    from pymavlink import mavutil

    from quadfdd.mavlink.receive import recorded_messages

    best = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "vehicles.tlog"
        with open(path, "wb") as fh:
            for t, data in datagrams:
                stamp = struct.pack(">Q", int(round(t * 1e6)))
                fh.write(b"".join(stamp + m.get_msgbuf() for m in parse(data)))
        for _ in range(repeat):
            c0 = time.thread_time()
            n = sum(1 for _ in recorded_messages(path, decoder(MESSAGES)))
            c1 = time.thread_time()
            conn = mavutil.mavlogfile(str(path))
            while conn.recv_match(blocking=False) is not None:
                pass
            conn.close()
            c2 = time.thread_time()
            for name, spent in (("light", (c1 - c0) / n), ("pymavlink", (c2 - c1) / n)):
                best[name] = min(best.get(name, spent), spent)
    return best


def worst_wait(arrivals, service) -> float:
    """The longest a sample waits from its arrival to the end of its service, served one after the other."""
    done, worst = -np.inf, 0.0
    for t, s in zip(arrivals, service):
        done = max(done, t) + s
        worst = max(worst, done - t)
    return worst


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=8)
    parser.add_argument("--seconds", type=float, default=12.0, help="Of the flight each vehicle flies.")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--readme", type=Path, default=None, help="Write the table between its markers there.")
    args = parser.parse_args()
    shared = hil_logs_and_model()
    if shared is None:
        return
    from pymavlink.dialects.v20 import ardupilotmega as ml

    logs, model = shared
    period = 1.0 / model.rate_hz_
    datagrams, packets = vehicle_datagrams(logs[0], args.vehicles, args.seconds)
    light = decoder(MESSAGES).parse

    def reference(data):
        return parse_datagram(ml.MAVLink(None), data)  # a fresh parser per datagram, as before the light one

    load0 = os.getloadavg()[0]
    run(model, datagrams[:2000], light, args.vehicles)  # compiled code loaded, caches warm, outside the timing
    best = {}
    for _ in range(args.repeat):
        for name, parse in (("light", light), ("pymavlink", reference)):
            got = run(model, datagrams, parse, args.vehicles)
            if name not in best or got[0] < best[name][0]:
                best[name] = got
    decoding = {}  # the parse of every datagram alone, thread CPU per packet
    for name, parse in (("light", light), ("pymavlink", reference)):
        for _ in range(args.repeat):
            c0 = time.thread_time()
            for _, data in datagrams:
                parse(data)
            spent = (time.thread_time() - c0) / (len(datagrams) * packets)
            decoding[name] = min(decoding.get(name, spent), spent)
    recorded = recorded_decoding(datagrams, light, args.repeat)
    load1 = os.getloadavg()[0]
    per = {name: cpu / n for name, (cpu, n, _, _, _) in best.items()}
    stream_side = {name: float(np.mean(c - s)) for name, (_, _, _, c, s) in best.items()}
    score = {name: float(np.mean(s)) for name, (_, _, _, _, s) in best.items()}
    n_samples = best["light"][1]
    per_core = {name: period / per[name] for name in ("light", "pymavlink")}
    _, _, when, cost, _ = best["light"]
    wait_here = worst_wait(when, cost)
    n_core = max(int(per_core["light"]), 1)  # the most whose mean load fits in one core

    def wait_for(n):  # the same service times, arriving as n vehicles send them: one every period / n
        return worst_wait(np.arange(len(cost)) * (period / n), cost)

    shares = (0.25, 0.5, 0.75, 0.9, 1.0)
    waits = {n: wait_for(n) for n in sorted({max(int(round(f * n_core)), 1) for f in shares} | {GOAL_VEHICLES})}

    def us(x):
        return f"{x * 1e6:.1f} µs" if x < 1e-3 else f"{x * 1e3:.2f} ms"

    lines = [
        f"{args.vehicles} vehicles flying the first {args.seconds:g} s of {LOGS[0]} ({n_samples} samples at "
        f"{model.rate_hz_:g} Hz, period {us(period)}), one datagram of {packets:.1f} packets per "
        f"vehicle and sample (every message of `quadfdd replay` at the sample rate), in one process; best of "
        f"{args.repeat} by CPU; load average {load0:.1f} at the start, {load1:.1f} at the end, on {os.cpu_count()} cores",
        "",
        "| per sample (process CPU) | light decoder | pymavlink | pymavlink / light |",
        "|---|---|---|---|",
        f"| decode, link, assembly and score (`LiveMonitor.update`) | {us(per['light'])} | {us(per['pymavlink'])} | "
        f"{per['pymavlink'] / per['light']:.2f} |",
        f"| the stream side (decode, link, assembly; thread CPU) | {us(stream_side['light'])} | "
        f"{us(stream_side['pymavlink'])} | {stream_side['pymavlink'] / stream_side['light']:.2f} |",
        f"| the decoding alone (each datagram parsed afresh), per packet | {us(decoding['light'])} | "
        f"{us(decoding['pymavlink'])} | {decoding['pymavlink'] / decoding['light']:.2f} |",
        f"| reading the same packets from a .tlog (live on a recorded stream; pymavlink: its `mavlogfile`), per "
        f"packet | {us(recorded['light'])} | {us(recorded['pymavlink'])} | "
        f"{recorded['pymavlink'] / recorded['light']:.2f} |",
        f"| the scoring (`LiveMonitor.update`, thread CPU) | {us(score['light'])} | {us(score['pymavlink'])} | - |",
        f"| vehicles at {model.rate_hz_:g} Hz one core keeps up with (period / CPU per sample) | "
        f"{per_core['light']:.1f} | {per_core['pymavlink']:.1f} | - |",
        "",
        f"The worst wait of a stream (queued on one core, each sample served for the thread CPU it took, the "
        f"monitors built beforehand): {us(wait_here)} with the {args.vehicles} vehicles measured; with the same "
        f"service times for N vehicles (one datagram every period / N):",
        "",
        "| vehicles | " + " | ".join(str(n) for n in waits) + " |",
        "|---|" + "---|" * len(waits),
        "| worst wait | " + " | ".join(f"{us(w)} ({w / period:.1f} periods)" for w in waits.values()) + " |",
        "",
        f"One core keeps up with {n_core} vehicles at {model.rate_hz_:g} Hz (their mean load fits in it; the worst "
        f"wait above). Goal >= {GOAL_VEHICLES}: {'met' if n_core >= GOAL_VEHICLES else 'not met'}.",
    ]
    table = "\n".join(lines)
    print(table)
    print(f"summary: one core keeps up with {n_core} vehicles at {model.rate_hz_:g} Hz (decode + score "
          f"{us(per['light'])} per sample; with pymavlink decoding {per_core['pymavlink']:.1f}, "
          f"{per['pymavlink'] / per['light']:.2f}x the CPU); the worst wait at {n_core} {us(waits[n_core])}; goal >= "
          f"{GOAL_VEHICLES}: {'met' if n_core >= GOAL_VEHICLES else 'not met'}")
    if args.readme is not None:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"vehicles": table})


if __name__ == "__main__":
    main()
