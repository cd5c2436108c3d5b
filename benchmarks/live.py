"""Per-sample cost of `LiveMonitor.update` (`quadfdd live`) on a real flight log.

Fits a `FlightFDD` on the first 10 s of a real PX4 log (RflyMAD, motor-1 loss mid-flight, from
``../shared/data``), replays every row of the log through `LiveMonitor.update` and prints the
microseconds per sample of: the secondary-variable transform per sample (the path before issue 16,
kept as the fallback), the stacked linear map (default), and the stacked map with verdicts in a worker
thread (``background=True``); then the bare stacked statistics (three stages at once) beside one
`PCAMonitor.score_one` per stage. All paths must report the same events. Goals (issue 16): <= 10 µs
per sample for the whole path, <= 2 µs per stage.

    PYTHONPATH=src python3 benchmarks/live.py [--log rflymad/TestCase_1_1000000000.ulg] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from quadfdd import schema
from quadfdd.diagnosis.flight import FlightFDD
from quadfdd.diagnosis.live import LinearStages, LiveMonitor
from quadfdd.io.logs import read_log

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def replay(model, records, fallback=False, background=False):
    """(median and mean seconds per sample, events sorted by time)."""
    mon = LiveMonitor(model, background=background)
    if fallback:
        mon._linear_map = lambda keys: None  # the transform per sample, as before issue 16
    mon.update(records[0])  # builds the map for this sample's columns outside the timing
    times = []
    for rec in records[1:]:
        start = time.perf_counter()
        mon.update(rec)
        times.append(time.perf_counter() - start)
    mon.close()
    return np.median(times), np.mean(times), sorted((e.t, e.kind, e.stage, e.message) for e in mon.events)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--log", default="rflymad/TestCase_1_1000000000.ulg")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    path = DATA / args.log
    if not path.is_file():
        print(f"skipped: {path} is absent (the shared data live in ../shared/data)")
        return
    log = read_log(path)
    model = FlightFDD().fit([log], train_seconds=10.0)
    records = log.frame.to_dict("records")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (1 min)")
    print(f"log {args.log}: {len(records)} samples, stages {list(model.fdd_.variables_)}")
    rows = {}
    for name, kw in (("transform per sample (before)", {"fallback": True}), ("stacked linear map", {}),
                     ("stacked map, verdicts in a thread", {"background": True})):
        runs = [replay(model, records, **kw) for _ in range(args.repeat)]
        rows[name] = (min(r[0] for r in runs), min(r[1] for r in runs), runs[0][2])
    events = rows["transform per sample (before)"][2]
    for name, (median, mean, ev) in rows.items():
        print(f"  {name:36s} median {median * 1e6:8.1f} µs/sample, mean {mean * 1e6:8.1f} µs/sample  "
              f"events {len(ev)} {'same' if ev == events else 'DIFFERENT'}")

    # the scoring alone: stacked statistics of all stages against one score_one per stage
    mon = LiveMonitor(model)
    stages = [model.fdd_.monitors_[s] for s in mon.stages]
    keys, values = mon._values(records[len(records) // 2])
    linear = mon._linear_map(keys)
    w = LinearStages.monomials(values, [keys.index(r) for r in schema.RATES])
    xs = mon._stage_inputs(dict(zip(keys, values)))
    n = 20000
    start = time.perf_counter()
    for _ in range(n):
        linear.statistics(w)
    stacked = (time.perf_counter() - start) / n
    start = time.perf_counter()
    for _ in range(n):
        for s, x in zip(stages, xs):
            s.score_one(x)
    per_stage = (time.perf_counter() - start) / n
    print(f"  stacked statistics, {len(stages)} stages: {stacked * 1e6:.2f} µs "
          f"({stacked / len(stages) * 1e6:.2f} µs per stage; goal <= 2)")
    print(f"  score_one per stage:                {per_stage / len(stages) * 1e6:.2f} µs per stage, "
          f"ratio {per_stage / stacked:.1f}x")
    t2, spe = linear.statistics(w)
    ref = np.array([s.score_one(x) for s, x in zip(stages, xs)])
    print(f"  largest relative difference to score_one: "
          f"{np.max(np.abs(np.c_[t2, spe] - ref) / np.maximum(ref, 1e-300)):.1e}")
    best = rows["stacked linear map"][0]
    print(f"whole path (median sample) {best * 1e6:.1f} µs (goal <= 10), "
          f"{rows['transform per sample (before)'][0] / best:.0f}x the path before; the mean includes the "
          "verdicts (tens of ms each), which the thread takes off the sample path")


if __name__ == "__main__":
    main()
