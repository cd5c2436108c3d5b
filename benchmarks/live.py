"""Per-sample cost of `quadfdd live`: the causal flight scorer fed one sample at a time, beside what a user
would write and beside the old compiled kernel's design, in one process. How many 222 Hz vehicles one core
keeps up with (the stream's decoding beside the scoring) is `benchmarks/live_vehicles.py`.

Fits a `FlightFDD` on two RflyMAD hardware-in-the-loop logs (their flight before the fault onset, 222 Hz,
``../shared/data``) and replays every row of the third:

1. **`LiveMonitor.update`** (explanations in a worker thread), per update: wall time (median, p99, worst)
   and the updating thread's CPU time (`time.thread_time`: the update's own cost, without the waits a
   loaded machine adds), beside the sample period; the worst update is what a stream waits on. Its
   events must equal the offline ones.
2. **The log scored at once** (`FlightFDD.diagnose`), per sample: by default (the path the default takes in
   this process, which has numba running: `core_layout.core_pays`) and by the compiled core, warm.
3. **What a user would write**: the detection stage alone, T² and SPE of each sample in numpy from the
   monitor's mean, scale, loadings and eigenvalues, and the persistence count in Python (no gating, no
   envelope, no slow or motor rule, no explanation), on the stage's variables computed beforehand.
4. **The old compiled kernel's design** (the one the causal scorer replaced, 3.3-4.4 µs a sample): one
   numba call per sample holding the detection stage's T² and SPE (`monitoring.compiled.score_one_packed`)
   and the persistence count, on the same variables.
5. **First use**: a live monitor's start in a fresh process, from importing numba to its first sample
   scored, with an empty numba cache (the core and its single-row path compiled, once per install:
   ``cache=True``) and with the cache it left (loaded).

    PYTHONPATH=src python3 benchmarks/live.py [--repeat 3] [--readme README.md]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from quadfdd.flight.live import LiveMonitor  # noqa: E402
from quadfdd.flight.model import FlightFDD  # noqa: E402
from quadfdd.logs.read import read_log  # noqa: E402

DATA = ROOT / ".." / "shared" / "data" / "rflymad"
LOGS = ["TestCase_1_2000000000.ulg", "TestCase_3_2000000002.ulg", "TestCase_5_2000000004.ulg"]
#: the issue's goals (quiet machine)
GOAL_MEDIAN_US, GOAL_P99_US = 20.0, 200.0


def replay(model, records):
    """(wall seconds per update, thread CPU seconds per update, the monitor's summary, what each update was:
    `KINDS` codes)."""
    import gc

    mon = LiveMonitor(model, background=True)
    row = mon.scorer._row  # the single-row path: which samples the scorer finished in Python
    wall, cpu = np.empty(len(records)), np.empty(len(records))
    kind = np.zeros(len(records), dtype=int)
    collected = []
    gc.callbacks.append(on_gc := lambda phase, info: collected.append(phase) if phase == "start" else None)
    try:
        for i, rec in enumerate(records):
            finished, n_gc = row.finished if row is not None else 0, len(collected)
            w0, c0 = time.perf_counter(), time.thread_time()
            events = mon.update(rec)
            cpu[i] = time.thread_time() - c0
            wall[i] = time.perf_counter() - w0
            kind[i] = (KIND_GC if len(collected) > n_gc else KIND_EVENTS if events
                       else KIND_FINISHED if row is not None and row.finished > finished else KIND_QUIET)
    finally:
        gc.callbacks.remove(on_gc)
    mon.close()
    return wall, cpu, mon.summary(), kind


#: what an update was: one compiled call and nothing else; finished by the scorer in Python (a rule's state
#: changed inside an episode, the recent samples compacted, an explanation polled); returned events (an alarm,
#: a clear, an explanation); the garbage collector ran during it
KIND_QUIET, KIND_FINISHED, KIND_EVENTS, KIND_GC = range(4)
KINDS = ("one compiled call (nothing happened)", "finished in Python (a rule's state, the recent samples, an "
         "explanation's poll)", "returned events", "the garbage collector ran")


def detection_rows(model, log) -> np.ndarray:
    """The detection stage's variables of every row of `log`, as the scorer computes them."""
    cols = {c: log.frame[c].to_numpy() for c in log.frame.columns}
    _, x = model.segment_stream().update(cols)
    return np.ascontiguousarray(x["detection"], dtype=float)


def user_loop(monitor, rows, k: int) -> np.ndarray:
    """Seconds per sample of the numpy loop a user would write: T², SPE, ratio, persistence count."""
    mean, scale = monitor.mean_, monitor.scale_
    p, inv_lam = monitor.components_.T, 1.0 / monitor.eigenvalues_[:monitor.n_components_]
    t2_lim, spe_lim = monitor.t2_limit_, monitor.spe_limit_
    over, alarms, out = 0, 0, np.empty(len(rows))
    for i, x in enumerate(rows):
        c0 = time.perf_counter()
        z = (x - mean) / scale
        t = z @ p
        e = z - p @ t
        ratio = max(float(t @ (t * inv_lam)) / t2_lim, float(e @ e) / spe_lim)
        over = over + 1 if ratio > 1.0 else 0
        alarms += over == k
        out[i] = time.perf_counter() - c0
    return out


def old_kernel(monitor, rows, k: int):
    """Seconds per sample of one compiled call per sample (the old kernel's design), or None without numba."""
    try:
        import numba

        from quadfdd.monitoring import compiled
    except ImportError:
        return None
    from quadfdd.monitoring.kernels import pack_one

    score = compiled.score_one_packed

    @numba.njit(cache=False, nogil=True)
    def step(x, packed, a, limits, state):
        t2, spe = score(x, packed, a)
        ratio = max(t2 / limits[0], spe / limits[1])
        state[0] = state[0] + 1.0 if ratio > 1.0 else 0.0
        return state[0] == k

    a = monitor.n_components_
    packed = pack_one(np.ascontiguousarray(monitor.mean_, dtype=float), 1.0 / monitor.scale_,
                      np.ascontiguousarray(monitor.components_.T), 1.0 / monitor.eigenvalues_[:a])
    limits, state = np.array([monitor.t2_limit_, monitor.spe_limit_]), np.zeros(1)
    step(rows[0], packed, a, limits, state)  # compile outside the timing
    out = np.empty(len(rows))
    for i, x in enumerate(rows):
        c0 = time.perf_counter()
        step(x, packed, a, limits, state)
        out[i] = time.perf_counter() - c0
    return out


FIRST_USE = """
import sys, time
t0 = time.perf_counter()
from quadfdd.flight.model import FlightFDD
model = FlightFDD.load(sys.argv[1])
import pandas as pd
row = pd.read_pickle(sys.argv[2])
t1 = time.perf_counter()
from quadfdd.flight.live import LiveMonitor
monitor = LiveMonitor(model)
monitor.update(row)
t2 = time.perf_counter()
print(t2 - t1, monitor.scorer._row is not None)
"""


def first_use(model, log) -> dict | None:
    """Seconds from a fresh process's first live monitor to its first sample scored: numba compiling the core
    and its row path (an empty cache), then loading what it cached; None without numba."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return None
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        path = model.save(Path(tmp) / "model.zip")
        row = Path(tmp) / "row.pkl"
        frame = log.frame
        first = len(frame) // 3  # an airborne sample: every kernel of the core runs
        import pandas as pd

        pd.to_pickle(frame.iloc[[first]].to_dict("records")[0], row)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba"), "PYTHONPATH": str(ROOT / "src")}
        out = {}
        for name in ("compile", "cached"):
            res = subprocess.run([sys.executable, "-c", FIRST_USE, str(path), str(row)], env=env, capture_output=True,
                                 text=True, check=True)
            seconds, used = res.stdout.split()
            out[name] = float(seconds)
            out["core"] = used == "True"
    return out


def us(x: float) -> str:
    return f"{x * 1e6:.1f} µs" if x < 1e-3 else f"{x * 1e3:.2f} ms"


def hil_logs_and_model():
    """The RflyMAD HIL logs of `LOGS` at the first one's rate and the model fitted on the flight before
    the onset of the others (the first is the one streamed), or None, said, without the shared data."""
    if not all((DATA / n).is_file() for n in LOGS):
        print(f"skipped: {DATA} is absent (the shared data live in ../shared/data)")
        return None
    rate = read_log(DATA / LOGS[0]).meta["rate_hz"]
    logs = [read_log(DATA / n, rate_hz=rate) for n in LOGS]
    return logs, FlightFDD().fit([log.before_onset(1.0) for log in logs[1:]])


def default_path(model, log) -> str:
    """The path `diagnose` takes by default for `log` in this process now (`core_layout.core_pays`)."""
    scorer = model.scorer(keep_series=False)
    scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    return "the compiled core" if scorer._core is not None else "the numpy reference path"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--readme", type=Path, default=None, help="Write the table between its markers there.")
    args = parser.parse_args()
    shared = hil_logs_and_model()
    if shared is None:
        return
    logs, model = shared
    log = logs[0]
    records = log.frame.to_dict("records")
    period = 1.0 / model.rate_hz_
    load0 = os.getloadavg()[0]
    offline = model.diagnose(log)  # once first: the compiled code loaded (or compiled) outside the timing
    per_sample = {None: float("inf"), True: float("inf")}  # by default, by the core
    model.diagnose(log, use_core=True)
    for _ in range(args.repeat):
        for use in per_sample:
            start = time.thread_time()
            model.diagnose(log, use_core=use)
            per_sample[use] = min(per_sample[use], (time.thread_time() - start) / len(records))
    best, worst_wall, worst_cpu, worst_kind = None, 0.0, 0.0, {}
    for _ in range(args.repeat):
        wall, cpu, summary, kind = replay(model, records)
        for name, v in (("CPU", cpu), ("wall", wall)):
            if v.max() > worst_kind.get(name, (0.0,))[0]:
                i = int(np.argmax(v))
                worst_kind[name] = (float(v.max()), int(kind[i]), i, float(cpu[i]))
        worst_wall, worst_cpu = max(worst_wall, wall.max()), max(worst_cpu, cpu.max())
        if best is None or np.median(cpu) < np.median(best[1]):
            best = (wall, cpu, summary, kind)
    wall, cpu, summary, kind = best
    same = [{k: getattr(e, k) for k in ("rule", "start_s", "confirmed_s", "stop_s")} for e in offline.episodes] == \
        [{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s")} for e in summary["episodes"]] and \
        (summary["status"], list(summary["components"])) == (offline.status, list(offline.components))
    det = model.fdd_.monitors_["detection"]
    rows = detection_rows(model, log)
    k = int(model.fdd_.alarm.persistence)
    user = min((user_loop(det, rows, k) for _ in range(args.repeat)), key=np.median)
    old = [old_kernel(det, rows, k) for _ in range(args.repeat)]
    old = None if old[0] is None else min(old, key=np.median)
    start = first_use(model, log)
    load1 = os.getloadavg()[0]
    med, p99 = float(np.median(cpu)), float(np.quantile(cpu, 0.99))
    lines = [
        f"{LOGS[0]}: {len(records)} samples at {model.rate_hz_:g} Hz (period {us(period)}); load average "
        f"{load0:.1f} at the start, {load1:.1f} at the end, on {os.cpu_count()} cores; best of {args.repeat} "
        "replays by median CPU (the worst update over all of them)",
        "",
        "| per sample | median | p99 | worst | live / this (median) |",
        "|---|---|---|---|---|",
        f"| `LiveMonitor.update`, thread CPU | {us(med)} | {us(p99)} | {us(worst_cpu)} "
        f"({worst_cpu / period:.2f} periods) | 1 |",
        f"| `LiveMonitor.update`, wall | {us(float(np.median(wall)))} | {us(float(np.quantile(wall, 0.99)))} | "
        f"{us(worst_wall)} ({worst_wall / period:.2f} periods) | - |",
        f"| the log scored at once (`FlightFDD.diagnose`, best of {args.repeat}, CPU), mean: by default (here "
        f"{default_path(model, log)}) | {us(per_sample[None])} | - | - | {med / per_sample[None]:.1f} |",
        f"| the same, `diagnose(use_core=True)` (the compiled core, warm) | {us(per_sample[True])} | - | - | "
        f"{med / per_sample[True]:.1f} |",
        f"| a user's numpy loop (detection T², SPE, persistence) | {us(float(np.median(user)))} | "
        f"{us(float(np.quantile(user, 0.99)))} | {us(float(user.max()))} | {med / float(np.median(user)):.1f} |",
    ]
    if old is not None:
        lines.append(f"| the old kernel's design (one compiled call: detection T², SPE, persistence) | "
                     f"{us(float(np.median(old)))} | {us(float(np.quantile(old, 0.99)))} | {us(float(old.max()))} | "
                     f"{med / float(np.median(old)):.0f} |")
    for k, name in enumerate(KINDS):  # the best replay's updates by what they were
        sel = cpu[kind == k]
        if sel.size:
            lines.append(f"| of which {name}: {sel.size} updates, thread CPU | {us(float(np.median(sel)))} | "
                         f"{us(float(np.quantile(sel, 0.99)))} | {us(float(sel.max()))} | - |")
    if start is not None:
        lines.append(f"| first use: a `LiveMonitor` in a fresh process to its first sample (numba imported): "
                     f"compiling (empty cache) | {start['compile']:.2f} s | - | - | - |")
        lines.append(f"| first use, the compiled code loaded from numba's cache | {start['cached']:.2f} s | - | - | - |")
    where = "; ".join(f"the worst update in {name} time (sample {i}, {us(v)}): {KINDS[k]}"
                      + (f", its own CPU {us(c)} (the rest it waited: for the processor, another process, or "
                         "for the interpreter, the explanation thread)" if name == "wall" else "")
                      for name, (v, k, i, c) in sorted(worst_kind.items()))
    lines += ["", f"Live events equal the offline ones: {same}; verdict {summary['status']} "
                  f"{list(summary['components'])}. Goals (quiet machine): median <= {GOAL_MEDIAN_US:g} µs "
                  f"{'met' if med * 1e6 <= GOAL_MEDIAN_US else 'not met'}; p99 <= {GOAL_P99_US:g} µs "
                  f"{'met' if p99 * 1e6 <= GOAL_P99_US else 'not met'}; worst update <= one period "
                  f"{'met' if worst_cpu <= period else 'not met'} in CPU time, "
                  f"{'met' if worst_wall <= period else 'not met'} in wall time"]
    lines[-1] += f". {where[0].upper()}{where[1:]}."
    table = "\n".join(lines)
    print(table)
    if args.readme is not None:
        from readme_tables import replace_sections

        replace_sections(args.readme, {"live": table})


if __name__ == "__main__":
    main()
