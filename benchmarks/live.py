"""Per-sample cost of `LiveMonitor.update` (`quadfdd live`): median, p99 and worst beside the sample period.

The live monitor is the causal flight scorer of `quadfdd log` fed one sample at a time, its
explanations in a worker thread. This script fits a `FlightFDD` on two RflyMAD hardware-in-the-loop
logs (their flight before the fault onset, 222 Hz, ``../shared/data``), replays every row of the third
through `LiveMonitor.update` and prints, per update: the wall time (median, p99, worst) and the CPU
time of the updating thread (`time.thread_time`: what the update itself costs, without the waits a
loaded machine adds), beside the sample period the stream leaves it. The reference is what a competent
user would write without a stream: the same log scored at once (`FlightFDD.score`), per sample. The
worst wall-clock update is what a stream waits on; on a shared machine it includes the scheduler's
preemptions, so the CPU-time worst is printed beside it. The events of the replay must equal the
offline ones.

    PYTHONPATH=src python3 benchmarks/live.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from quadfdd.diagnosis.flight import FlightFDD
from quadfdd.diagnosis.live import LiveMonitor
from quadfdd.io.logs import read_log

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "rflymad"
LOGS = ["TestCase_1_2000000000.ulg", "TestCase_3_2000000002.ulg", "TestCase_5_2000000004.ulg"]


def replay(model, records):
    """(wall seconds per update, thread CPU seconds per update, the monitor's summary)."""
    mon = LiveMonitor(model, background=True)
    wall, cpu = [], []
    for rec in records:
        w0, c0 = time.perf_counter(), time.thread_time()
        mon.update(rec)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
    mon.close()
    return np.asarray(wall), np.asarray(cpu), mon.summary()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    if not all((DATA / n).is_file() for n in LOGS):
        print(f"skipped: {DATA} is absent (the shared data live in ../shared/data)")
        return
    rate = read_log(DATA / LOGS[0]).meta["rate_hz"]
    logs = [read_log(DATA / n, rate_hz=rate) for n in LOGS]
    model = FlightFDD().fit([log.before_onset(1.0) for log in logs[1:]])
    log = logs[0]
    records = log.frame.to_dict("records")
    period = 1.0 / model.rate_hz_
    start = time.perf_counter()
    offline = model.diagnose(log)
    per_sample = (time.perf_counter() - start) / len(records)
    best = None
    for _ in range(args.repeat):
        wall, cpu, summary = replay(model, records)
        if best is None or np.median(wall) < np.median(best[0]):
            best = (wall, cpu, summary)
    wall, cpu, summary = best
    same = [{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s")} for e in offline.episodes] == \
        summary["episodes"] and (summary["status"], summary["components"]) == (offline.status, offline.components)
    load = os.getloadavg()[0]
    us = 1e6
    print(f"{LOGS[0]}: {len(records)} samples at {model.rate_hz_:g} Hz (period {period * 1e3:.2f} ms), "
          f"load {load:.1f}; best of {args.repeat} replays by median")
    print(f"  wall per update: median {np.median(wall) * us:.0f} us, p99 {np.quantile(wall, 0.99) * us:.0f} us, "
          f"worst {wall.max() * 1e3:.2f} ms ({wall.max() / period:.2f} periods)")
    print(f"  thread CPU per update: median {np.median(cpu) * us:.0f} us, p99 {np.quantile(cpu, 0.99) * us:.0f} us, "
          f"worst {cpu.max() * 1e3:.2f} ms ({cpu.max() / period:.2f} periods)")
    print(f"  updates over one period: {int(np.sum(wall > period))} wall, {int(np.sum(cpu > period))} CPU")
    print(f"  reference, the log scored at once: {per_sample * us:.0f} us per sample "
          f"(live median / offline = {np.median(wall) / per_sample:.1f})")
    print(f"  verdict {summary['status']} {summary['components']}; live events equal the offline ones: {same}")
    print(f"  goal: worst update <= one period: {'met' if wall.max() <= period else 'not met'} (wall), "
          f"{'met' if cpu.max() <= period else 'not met'} (CPU)")


if __name__ == "__main__":
    main()
