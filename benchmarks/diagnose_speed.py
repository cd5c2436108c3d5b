"""How fast `FlightFDD.diagnose` scores the shared 222 Hz logs: the rows of the README speed table about it
(printed by ``benchmarks/flight_logs.py --only speed``), beside what scoring a log costs at least and, with
``--baseline DIR`` there, the same measurement of another source tree (an earlier commit's checkout) timed in
turn with this tree's, measurement by measurement, so that both see the same machine.

Each tree is one worker process (`WORKER`): it reads the RflyMAD HIL logs, fits on each the other two's
flight before the onset and scores each log once by every path (numba and its cached machine code loaded:
warm); then, asked for one (log, path) at a time, it times that path best of `repeat`. The paths: the default
(`diagnose(log)`), the numpy reference path, the compiled core, and the scorer alone on each (no summary, no
charts' series); beside them the detection stage's batch statistics of the same samples
(`PCAMonitor.statistics`: what scoring a log costs at least). The workers are asked in turn, `rounds` times
each (the best kept), so a change of the machine's load falls on both. Wall and CPU seconds. A second pair of
workers runs the compiled core alone (`CORE_ONLY`) on models loaded from files (`FIT`, in a process of their
own), as a process scoring a fleet of logs with a saved model does: there a diagnose's page faults (fresh memory
the system maps at its first touch) are its own, not hidden by the memory fitting and the other paths left to
the allocator.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

#: one tree's worker (argv: repeat, then the HIL logs): prints "ready" and the logs' sizes, then answers each
#: line "LOG PATH" with the JSON [wall, CPU] of that path on that log, best of `repeat`
WORKER = """
import json, resource, sys, time
from pathlib import Path
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log
repeat, only, paths = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
rate = read_log(paths[0]).meta["rate_hz"]
logs = {Path(p).name: read_log(p, rate_hz=rate) for p in paths}
models, signal, rows, chose = {}, {}, {}, {}


def scorer_alone(model, log, use):
    scorer = model.scorer(keep_series=False, use_core=use)
    scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    scorer.close()


if only == "core":  # the models as a process scoring a fleet of logs has them: loaded from files (fitted apart)
    import subprocess, tempfile
    saved = Path(tempfile.mkdtemp())
    subprocess.run([sys.executable, "-c", FIT_SOURCE, str(saved), *paths], check=True)
for name, log in logs.items():
    if only == "core":
        model = models[name] = FlightFDD.load(saved / (name + ".zip"))
    else:
        model = models[name] = FlightFDD().fit([o.before_onset(1.0) for n, o in logs.items() if n != name])
    signal[name] = "scipy.signal" in sys.modules
    for use in ((True,) if only == "core" else (None, False, True)):
        model.diagnose(log, use_core=use)
    _, x = model.segment_stream().update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    rows[name] = x["detection"]
if only != "core":  # the path the default takes here, warm (`core_layout.core_pays`)
    for name, log in logs.items():
        chooser = models[name].scorer(keep_series=False)
        chooser.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
        chose[name] = "core" if getattr(chooser, "_core", None) is not None else "numpy"
work = {"default": lambda m, log, name: m.diagnose(log), "numpy": lambda m, log, name: m.diagnose(log, use_core=False),
        "core": lambda m, log, name: m.diagnose(log, use_core=True),
        "numpy_scorer": lambda m, log, name: scorer_alone(m, log, False),
        "core_scorer": lambda m, log, name: scorer_alone(m, log, True),
        "statistics": lambda m, log, name: m.fdd_.monitors_["detection"].statistics(rows[name])}
print(json.dumps({"rate": rate, "n": {k: len(v.frame) for k, v in logs.items()}, "signal": signal, "chose": chose}),
      flush=True)
for line in sys.stdin:
    name, path = line.split()
    times = []
    for _ in range(repeat):
        f, w, c = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.perf_counter(), time.process_time()
        work[path](models[name], logs[name], name)
        times.append((time.perf_counter() - w, time.process_time() - c,
                      resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f))
    print(json.dumps([min(t[i] for t in times) for i in range(3)]), flush=True)
"""

#: a core-only worker's models (argv: the folder, then the HIL logs): each log's, fitted on the other two's flight
#: before the onset, saved as ``NAME.zip``
FIT = """
import sys
from pathlib import Path
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log
paths = sys.argv[2:]
rate = read_log(paths[0]).meta["rate_hz"]
logs = {Path(p).name: read_log(p, rate_hz=rate) for p in paths}
for name in logs:
    FlightFDD().fit([o.before_onset(1.0) for n, o in logs.items() if n != name]).save(Path(sys.argv[1]) / (name + ".zip"))
"""
WORKER = WORKER.replace("FIT_SOURCE", repr(FIT))

#: the paths each worker times, in this order
PATHS = ("default", "numpy", "numpy_scorer", "core", "core_scorer", "statistics")
#: the paths of a worker that scores with the compiled core alone (what a fleet of logs scored by it runs: its
#: memory is not the other paths' too)
CORE_ONLY = ("core",)


class _Worker:
    """A `WORKER` process on the source tree `tree` (its ``src`` first on the path); `only` "core": it runs the
    compiled core's path alone, from its warm-up on."""

    def __init__(self, tree: Path, hil, repeat: int, only: str = "all"):
        env = {**os.environ, "PYTHONPATH": str(Path(tree) / "src")}
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(repeat), only, *map(str, hil)], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self.info = json.loads(self.proc.stdout.readline())

    def time(self, name: str, path: str) -> list:
        self.proc.stdin.write(f"{name} {path}\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()


def baseline_label(tree: Path) -> str:
    """How the table names a baseline tree: its commit when it is a git checkout, else its folder's name."""
    res = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return f"commit {res.stdout.strip()}" if res.returncode == 0 and res.stdout.strip() else f"`{Path(tree).name}`"


def measure(root: Path, hil, repeat: int, baseline: Path | None, rounds: int,
            paths=PATHS) -> tuple[dict, dict | None]:
    """(this tree's, the baseline's or None) timings: info and (log, path) -> [best wall, best CPU, fewest page
    faults] over `rounds` requests to each worker, asked in turn; `paths` `CORE_ONLY`: workers running the compiled
    core alone."""
    only = "core" if tuple(paths) == CORE_ONLY else "all"
    workers = [_Worker(root, hil, repeat, only)] + ([_Worker(baseline, hil, repeat, only)] if baseline is not None
                                                    else [])
    try:
        best = [{} for _ in workers]
        for _ in range(rounds):
            for name in workers[0].info["n"]:
                for path in paths:
                    for w, b in zip(workers, best):
                        got = w.time(name, path)
                        b[(name, path)] = [min(x, y) for x, y in zip(b.get((name, path), got), got)]
    finally:
        for w in workers:
            w.close()
    out = [{"info": w.info, "times": b} for w, b in zip(workers, best)]
    return out[0], (out[1] if len(out) > 1 else None)


def diagnose_rows(root: Path, hil, repeat: int = 3, baseline: Path | None = None, rounds: int = 3):
    """(table rows, whether scipy.signal was imported when each log's diagnose was first timed): per HIL log the
    default path, the numpy reference path and the compiled core (warm), each beside the detection statistics
    alone and, with `baseline`, the same paths of that tree timed in turn with this tree's (`measure`); then the
    compiled core in workers that run it alone, with the page faults of a diagnose (memory the system maps anew)."""
    mine, base = measure(root, hil, repeat, baseline, rounds)
    alone_mine, alone_base = measure(root, hil, repeat, baseline, rounds, CORE_ONLY)
    label = baseline_label(baseline) if baseline is not None else ""
    rows, signal = [], []

    def rate(n, seconds):
        return f"{n / seconds / 1e3:,.0f} k"

    for name, n in mine["info"]["n"].items():
        signal.append(mine["info"]["signal"][name])
        t = {p: mine["times"][(name, p)] for p in PATHS}
        stats = t["statistics"][0]
        chose = {"core": "the compiled core", "numpy": "the numpy reference path"}.get(
            mine["info"].get("chose", {}).get(name), "")
        for key, what in (("default", f"`diagnose` {name} ({n} samples, {mine['info']['rate']:g} Hz): the default "
                                      f"(in a process that has scored flights before: {chose})"),
                          ("numpy", "`diagnose(use_core=False)` (the numpy reference path); the scorer alone"),
                          ("core", "`diagnose(use_core=True)` (the compiled core, warm: numba and its machine code "
                                   "loaded in the process); the scorer alone"),
                          ("alone", "`diagnose(use_core=True)` in a process scoring with the compiled core alone, the "
                                    "model loaded from its file (a fleet of logs; warm)")):
            if key == "alone":
                (wall, cpu, faults), alone = alone_mine["times"][(name, "core")], None
            else:
                (wall, cpu, faults), alone = t[key], t.get(key + "_scorer")
            times = f"{wall:.4f} s" + (f"; {alone[0]:.4f} s" if alone else "")
            cpus = f"{cpu:.4f} s" + (f"; {alone[1]:.4f} s" if alone else "")
            speed = (f"{rate(n, wall)}" + (f"; {rate(n, alone[0])}" if alone else "") + f" (CPU: {rate(n, cpu)}"
                     + (f"; {rate(n, alone[1])}" if alone else "") + ")")
            ref = [f"detection statistics alone {n / stats / 1e6:.1f} M samples/s ({wall / stats:.0f}x)"
                   ] if key == "default" else []
            if key == "alone":
                ref.append(f"{faults:,.0f} page faults a diagnose")
            b = None if base is None else (alone_base if key == "alone" else base)["times"][(name, key.replace(
                "alone", "core"))]
            if b is not None:
                ref.append(f"{label}: {rate(n, b[0])} (CPU: {rate(n, b[1])})"
                           + (f", {b[2]:,.0f} page faults" if key == "alone" else "") + f"; now {b[0] / wall:.1f}x")
            rows.append(f"| {what} | {times} | {cpus} | {speed} | {'; '.join(ref) or '-'} | >= 1 M samples/s: "
                        f"{'met' if n / wall >= 1e6 else 'not met'} |")
    return rows, signal
