"""Per-sample cost of `LiveMonitor.update` (`quadfdd live`) on a real flight log.

Fits a `FlightFDD` on the first 10 s of a real PX4 log (RflyMAD, motor-1 loss mid-flight, from
``../shared/data``), replays every row of the log through `LiveMonitor.update` and prints the
microseconds per sample of: the secondary-variable transform per sample (the path before issue 16,
kept as the fallback), the stacked linear map (default: one compiled step per sample), and the stacked
map with verdicts in a worker thread (``background=True``); the median over the scored (airborne)
samples and over all. Then the compiled step alone (decode, three stages' statistics, persistence)
beside one `PCAMonitor.score_one` per stage. All paths must report the same events. Goals (issue
16): <= 10 µs per sample for the whole path, <= 2 µs per stage. Timings are the best of
``--repeat`` replays (the machine is shared: the load is printed beside them).

    PYTHONPATH=src python3 benchmarks/live.py [--log rflymad/TestCase_1_1000000000.ulg] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from quadfdd import schema
from quadfdd.diagnosis import _live_kernel as _lk
from quadfdd.diagnosis.flight import FlightFDD
from quadfdd.diagnosis.live import LinearStages, LiveMonitor
from quadfdd.io.logs import read_log

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def replay(model, records, fallback=False, background=False):
    """(median seconds per scored sample, median and mean per sample, events sorted by time)."""
    mon = LiveMonitor(model, background=background)
    if fallback:
        mon._linear_map = lambda keys: None  # the transform per sample, as before issue 16
    mon.update(records[0])  # builds the map for this sample's columns outside the timing
    times, scored = [], []
    for rec in records[1:]:
        n = mon.n_scored
        start = time.perf_counter()
        mon.update(rec)
        times.append(time.perf_counter() - start)
        if mon.n_scored > n:
            scored.append(times[-1])
    mon.close()
    return (np.median(scored), np.median(times), np.mean(times),
            sorted((e.t, e.kind, e.stage, e.message) for e in mon.events))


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
        rows[name] = (*(min(r[i] for r in runs) for i in range(3)), runs[0][3])
    events = rows["transform per sample (before)"][3]
    for name, (scored, median, mean, ev) in rows.items():
        print(f"  {name:34s} scored samples: median {scored * 1e6:7.1f} µs; all: median {median * 1e6:7.1f}, "
              f"mean {mean * 1e6:8.1f} µs  events {len(ev)} {'same' if ev == events else 'DIFFERENT'}")

    # the scoring alone: the compiled step (all stages at once) against one score_one per stage
    mon = LiveMonitor(model)
    stages = [model.fdd_.monitors_[s] for s in mon.stages]
    rec = records[len(records) // 2]
    keys, values = mon._values(rec)
    xs = mon._stage_inputs(dict(zip(keys, values)))
    path = mon._last_path = mon._path(tuple(map(rec.get, mon._optional)))
    path.read_same(rec)
    state, ring = mon._state.copy(), mon._ring.copy()
    step = _lk.step
    n = 20000
    stacked = best_of(lambda: step(path.x, path.layout, path.model, state, path.work, ring, False), n, args.repeat)
    per_stage = best_of(lambda: [s.score_one(x) for s, x in zip(stages, xs)], n, args.repeat)
    print(f"  compiled step (decode, {len(stages)} stages, persistence): {stacked * 1e6:.2f} µs "
          f"({stacked / len(stages) * 1e6:.2f} µs per stage; goal <= 2){'' if _lk.COMPILED else ' [numba absent]'}")
    print(f"  score_one per stage:                {per_stage / len(stages) * 1e6:.2f} µs per stage (goal <= 2), "
          f"ratio {per_stage / stacked:.1f}x")
    linear = mon._linear_map(keys)
    t2, spe = linear.statistics(LinearStages.monomials(values, [keys.index(r) for r in schema.RATES]))
    ref = np.array([s.score_one(x) for s, x in zip(stages, xs)])
    print(f"  largest relative difference to score_one: "
          f"{np.max(np.abs(np.c_[t2, spe] - ref) / np.maximum(ref, 1e-300)):.1e}")
    best = rows["stacked linear map"][0]
    print(f"whole path (median scored sample) {best * 1e6:.1f} µs (goal <= 10: "
          f"{'met' if best <= 10e-6 else 'not met'}), {rows['transform per sample (before)'][0] / best:.0f}x the "
          "path before; the mean includes the verdicts (tens of ms each), which the thread takes off the sample path; "
          f"load average {os.getloadavg()[0]:.1f} at the end")


def best_of(function, n, repeat):
    """Shortest mean time per call over `repeat` batches of `n` calls."""
    function()
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(n):
            function()
        best = min(best, (time.perf_counter() - start) / n)
    return best


if __name__ == "__main__":
    main()
