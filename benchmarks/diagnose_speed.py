"""How fast `FlightFDD.diagnose` scores the shared 222 Hz logs: the rows of the README speed table about it
(printed by ``benchmarks/flight_logs.py --only speed``), beside what scoring a log costs at least and, with
``--baseline DIR`` there, the same measurement of another source tree (an earlier commit's checkout) in
processes run in turn with this tree's, so that both see the same machine.

Each measurement is one fresh process (`TIMES`) on one source tree: it reads the RflyMAD HIL logs, fits on each
the other two's flight before the onset, scores each log once by every path (numba and its cached machine
code loaded: warm), then times each path best of `repeat`: the default (`diagnose(log)`), the numpy reference
path, the compiled core, and the scorer alone on each (no summary, no charts' series); beside them the
detection stage's batch statistics of the same samples (`PCAMonitor.statistics`: what scoring a log costs at
least). Wall and CPU seconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

#: one process's measurement (argv: repeat, then the HIL logs): JSON of log -> path -> [wall, CPU]
TIMES = """
import json, sys, time
from pathlib import Path
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log
repeat, paths = int(sys.argv[1]), sys.argv[2:]
rate = read_log(paths[0]).meta["rate_hz"]
logs = {Path(p).name: read_log(p, rate_hz=rate) for p in paths}


def best(fn):
    times = []
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        times.append((time.perf_counter() - w, time.process_time() - c))
    return [min(t[0] for t in times), min(t[1] for t in times)]


def scorer_alone(model, log, use):
    scorer = model.scorer(keep_series=False, use_core=use)
    scorer.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    scorer.close()


out = {"rate": rate, "logs": {}}
for name, log in logs.items():
    model = FlightFDD().fit([o.before_onset(1.0) for n, o in logs.items() if n != name])
    signal = "scipy.signal" in sys.modules
    for use in (None, False, True):
        model.diagnose(log, use_core=use)
    r = {"n": len(log.frame), "signal": signal}
    r["default"] = best(lambda: model.diagnose(log))
    for key, use in (("numpy", False), ("core", True)):
        r[key] = best(lambda: model.diagnose(log, use_core=use))
        r[key + "_scorer"] = best(lambda: scorer_alone(model, log, use))
    det = model.fdd_.monitors_["detection"]
    _, x = model.segment_stream().update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    r["statistics"] = best(lambda: det.statistics(x["detection"]))
    out["logs"][name] = r
print(json.dumps(out))
"""


def measure(tree: Path, hil, repeat: int) -> dict:
    """`TIMES` in a fresh process on the source tree `tree` (its ``src`` first on the path)."""
    env = {**os.environ, "PYTHONPATH": str(Path(tree) / "src")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    res = subprocess.run([sys.executable, "-c", TIMES, str(repeat), *map(str, hil)], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.splitlines()[-1])


def baseline_label(tree: Path) -> str:
    """How the table names a baseline tree: its commit when it is a git checkout, else its folder's name."""
    res = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return f"commit {res.stdout.strip()}" if res.returncode == 0 and res.stdout.strip() else f"`{Path(tree).name}`"


def _best(runs: list[dict]) -> dict:
    """Per log and path the best wall and the best CPU over several processes' measurements."""
    out = {"rate": runs[0]["rate"], "logs": {}}
    for name, first in runs[0]["logs"].items():
        logs = [r["logs"][name] for r in runs]
        out["logs"][name] = {k: ([min(x[k][0] for x in logs), min(x[k][1] for x in logs)] if isinstance(v, list)
                                 else v) for k, v in first.items()}
    return out


def diagnose_rows(root: Path, hil, repeat: int = 3, baseline: Path | None = None, rounds: int = 2):
    """(table rows, whether scipy.signal was imported when each log's diagnose was first timed): per HIL log the
    default path, the numpy reference path and the compiled core (warm), each beside the detection statistics
    alone and, with `baseline`, the same paths of that tree measured in processes run in turn with this tree's
    (`rounds` of each; the best of them)."""
    ours, theirs = [], []
    for _ in range(rounds):
        ours.append(measure(root, hil, repeat))
        if baseline is not None:
            theirs.append(measure(baseline, hil, repeat))
    mine, base = _best(ours), (_best(theirs) if theirs else None)
    rows, signal = [], []
    label = baseline_label(baseline) if baseline is not None else ""

    def rate(n, seconds):
        return f"{n / seconds / 1e3:,.0f} k"

    def before(name, key, n, wall):
        if base is None:
            return "-"
        b = base["logs"][name][key]
        return f"{label}: {rate(n, b[0])} (CPU: {rate(n, b[1])}); now {b[0] / wall:.1f}x"

    for name, r in mine["logs"].items():
        n = r["n"]
        signal.append(r["signal"])
        stats = r["statistics"][0]
        for key, what in (("default", f"`diagnose` {name} ({n} samples, {mine['rate']:g} Hz): the default (for a log "
                                      "this short the numpy reference path)"),
                          ("numpy", "`diagnose(use_core=False)` (the numpy reference path); the scorer alone"),
                          ("core", "`diagnose(use_core=True)` (the compiled core, warm: numba and its machine code "
                                   "loaded in the process); the scorer alone")):
            wall, cpu = r[key]
            alone = r.get(key + "_scorer")
            times = f"{wall:.4f} s" + (f"; {alone[0]:.4f} s" if alone else "")
            cpus = f"{cpu:.4f} s" + (f"; {alone[1]:.4f} s" if alone else "")
            speed = (f"{rate(n, wall)}" + (f"; {rate(n, alone[0])}" if alone else "") + f" (CPU: {rate(n, cpu)}"
                     + (f"; {rate(n, alone[1])}" if alone else "") + ")")
            ref = (f"detection statistics alone {n / stats / 1e6:.1f} M samples/s ({wall / stats:.0f}x)"
                   if key == "default" else "")
            ref = "; ".join(p for p in (ref, before(name, key, n, wall) if base is not None else "") if p) or "-"
            rows.append(f"| {what} | {times} | {cpus} | {speed} | {ref} | >= 1 M samples/s: "
                        f"{'met' if n / wall >= 1e6 else 'not met'} |")
    return rows, signal
