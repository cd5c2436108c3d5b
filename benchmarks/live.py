"""Does `quadfdd live` keep up with the stream? The cost of each `LiveMonitor.update`, and of the stream
side, against the sample period of a real 222 Hz flight.

Fits a `FlightFDD` on the first 10 s of a real PX4 HIL log (RflyMAD, motor-1 loss at 19.1 s, from
``../shared/data``), then

1. replays every row of the log through `LiveMonitor.update` (the public interface only) and prints the
   median, p99 and worst update beside the sample period: a worst update longer than one period means
   the next samples wait in the socket meanwhile (the goal: worst <= one period); the updates that
   returned a verdict are named, and `close` (verdicts still being computed) is timed apart;
2. sends the same flight as MAVLink packets (`quadfdd.io.mavlink_replay`, written to a .tlog) through
   the stream reader (`mavlink_samples`: parsing, the vehicle's link, assembling): time per sample and
   the worst time between two samples.

Each replay is repeated ``--repeat`` times (the machine is shared: the load is printed beside); the
medians are the best replay's, the p99 and worst the worst replay's (the worst case is what waits).

    PYTHONPATH=src python3 benchmarks/live.py [--log rflymad/TestCase_1_2000000000.ulg] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from quadfdd.diagnosis.flight import FlightFDD
from quadfdd.diagnosis.live import LiveMonitor
from quadfdd.io.logs import read_log

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def replay_monitor(model, records):
    """(seconds of each update, whether it was scored, the kinds of events it returned, close seconds)."""
    mon = LiveMonitor(model)
    times, scored, kinds = np.empty(len(records)), np.zeros(len(records), bool), []
    for i, rec in enumerate(records):
        n = mon.n_scored
        start = time.perf_counter()
        events = mon.update(rec)
        times[i] = time.perf_counter() - start
        scored[i] = mon.n_scored > n
        kinds.append([e.kind for e in events])
    start = time.perf_counter()
    mon.close()
    return times, scored, kinds, time.perf_counter() - start


def replay_stream(log, path):
    """(seconds per sample, worst seconds between two samples, samples) of the stream reader on the
    flight sent as MAVLink packets (a .tlog: no socket, the reader's own cost)."""
    from quadfdd.io.mavlink_replay import flight_rounds, write_tlog
    from quadfdd.io.mavlink_stream import mavlink_samples

    write_tlog(flight_rounds(log), path)
    gaps, n = [], 0
    start = last = time.perf_counter()
    for _ in mavlink_samples(str(path), timeout=1.0):
        now = time.perf_counter()
        gaps.append(now - last)
        last, n = now, n + 1
    return (time.perf_counter() - start) / max(n, 1), max(gaps[1:], default=0.0), n


def us(x) -> str:
    return f"{x * 1e6:9.1f} µs"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", default="rflymad/TestCase_1_2000000000.ulg")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    path = DATA / args.log
    if not path.is_file():
        print(f"skipped: {path} is absent (the shared data live in ../shared/data)")
        return
    log = read_log(path)
    model = FlightFDD().fit([log], train_seconds=10.0)
    records = log.frame.to_dict("records")
    period = 1.0 / log.meta["rate_hz"]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (1 min)")
    print(f"log {args.log}: {len(records)} samples at {log.meta['rate_hz']:g} Hz (period {period * 1e6:.0f} µs), "
          f"stages {list(model.fdd_.variables_)}")

    runs = [replay_monitor(model, records) for _ in range(args.repeat)]
    print("LiveMonitor.update (best replay's median; worst replay's p99 and worst):")
    for name, pick in (("all samples", lambda r: np.ones(len(r[0]), bool)), ("scored (airborne)", lambda r: r[1])):
        med = min(np.median(r[0][pick(r)]) for r in runs)
        p99 = max(np.percentile(r[0][pick(r)], 99) for r in runs)
        worst = max(r[0][pick(r)].max() for r in runs)
        over = max(int((r[0][pick(r)] > period).sum()) for r in runs)
        print(f"  {name:18s} median {us(med)}  p99 {us(p99)}  worst {us(worst)} = {worst / period:6.2f} periods; "
              f"{over} update(s) over one period")
    times, _, kinds, close_s = runs[-1]
    slow = np.argsort(times)[::-1][:3]
    print("  slowest updates (last replay): " + "; ".join(
        f"t={records[i]['t']:.2f} s {us(times[i]).strip()} ({'+'.join(kinds[i]) or 'no event'})" for i in slow))
    print(f"  close (verdicts still being computed): {close_s * 1e3:.1f} ms; events "
          f"{sum(len(k) for k in kinds)} ({sum(k.count('verdict') for k in kinds)} verdicts during the flight)")
    worst = max(r[0].max() for r in runs)
    print(f"goal worst update <= one sample period ({period * 1e6:.0f} µs): {'met' if worst <= period else 'not met'} "
          f"(worst {worst * 1e6:.0f} µs)")

    with tempfile.TemporaryDirectory() as tmp:
        stream = [replay_stream(log, Path(tmp) / "s.tlog") for _ in range(args.repeat)]
    per, gap, n = min(s[0] for s in stream), max(s[1] for s in stream), stream[0][2]
    print(f"stream side (MAVLink parse, vehicle link, assembly; {n} samples from a .tlog): {us(per).strip()} per "
          f"sample = {per / period:.2f} periods; worst time between two samples {us(gap).strip()}")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
