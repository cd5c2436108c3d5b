"""The pipeline on the shared real logs: the numbers of the README and docs/flight_scoring.md.

Run from the repository root (needs ../shared/data)::

    PYTHONPATH=src python benchmarks/flight_logs.py                       # print the tables
    PYTHONPATH=src python benchmarks/flight_logs.py --readme README.md --docs docs/flight_scoring.md
    PYTHONPATH=src python benchmarks/flight_logs.py --only speed --readme README.md   # the speed table
    PYTHONPATH=src python benchmarks/flight_logs.py --only speed --baseline ../start   # ... beside another checkout

Per log: verdict at the default false-alarm budget, motors named, delay, pre-onset alarm share and
false alarms per flight-minute; and the motors named against the explanation window (`explain_s`). Also times serial against Dask (local cluster of 2 processes)
scoring of the whole set and checks that both give the same results.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data"
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))


def _motors(s, key="components"):
    return ",".join(map(str, s.get(key) or [])) or "-"


def rflymad_table(rfly) -> str:
    from quadfdd.flight.fleet import diagnose_fleet

    res = diagnose_fleet(rfly, None, 10.0, executor="serial")
    lines = ["| log | rate (Hz) | onset (s) | detected after onset | delay (s) | pre-onset alarm share | "
             "pre-onset false alarm | motors named (first alarm) | motors named (episode at the onset) | "
             "loss of control (s) | verdict |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in res.scores:
        delay = "-" if s["delay_s"] is None else f"{s['delay_s']:.3f}"
        lost = "-" if s["loss_of_control"] is None else f"{s['loss_of_control']['t']:.2f}"
        lines.append(f"| {s['source']} | {s['rate_hz']:g} | {s['onset_s']:.3f} | {s['detected_after_onset']} | "
                     f"{delay} | {s['pre_onset_alarm_share']:.3f} | {s['false_alarm_before_onset']} | "
                     f"{_motors(s)} | {_motors(s, 'components_after_onset')} | {lost} | {s['status']} |")
    lost = sum(s["loss_of_control"] is not None for s in res.scores)
    lines += ["", "Each log trained on its own first 10 s of steady flight: fewer than the 6 blocks of 5 s the "
                  "budget needs, so the verdict is `inconclusive`, except where the vehicle lost control (a fault "
                  f"whatever the calibration: {lost} of {len(res.scores)} logs here)."]
    return "\n".join(lines)


def ardupilot_table(cut) -> str:
    from quadfdd.flight.fleet import diagnose_fleet
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    model = FlightFDD().fit([read_log(cut / "hover_good_prop_1.BIN")])
    names = ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN", "hover_10mm_cut_1.BIN", "hover_25mm_cut_1.BIN")
    res = diagnose_fleet([str(cut / n) for n in names], model, executor="serial")
    lines = ["| log | scored (s) | verdict | motors named | first alarm (s) | alarm share | alarms per flight-minute |",
             "|---|---|---|---|---|---|---|"]
    for s in res.scores:
        first = "-" if s["first_alarm_s"] is None else f"{s['first_alarm_s']:.1f}"
        lines.append(f"| {s['source']} | {s['scored_from_s']:.1f}-{s['scored_to_s']:.1f} | {s['status']} | "
                     f"{_motors(s)} | {first} | {s['alarm_rate']:.3f} | {s['alarms_per_minute']:.3f} |")
    cal = next((n for n in model.notes_ if n.startswith("false-alarm budget")), "")
    lines += ["", f"Trained on hover_good_prop_1 (the steady rows of its hover); {cal}."]
    return "\n".join(lines)


#: flight kept out of training before a labelled onset (s)
PRE_ONSET_MARGIN_S = 1.0


def one_vehicle_table(rfly) -> str:
    """RflyMAD as one vehicle per kind: each log scored by a model trained on the pre-onset flight of the
    other logs of the same kind (SITL at 20 Hz; HIL read at the first log's rate), so the budget can be
    calibrated on more than one log's 10 s."""
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    kinds = {"SITL": [p for p in rfly if "_1000" in Path(p).name], "HIL": [p for p in rfly if "_2000" in Path(p).name]}
    lines = ["| kind | log | healthy flight trained on | verdict | motors named | first alarm (s) | onset (s) | "
             "delay (s) | pre-onset false alarm | pre-onset alarm share |", "|---|---|---|---|---|---|---|---|---|---|"]
    for kind, paths in kinds.items():
        if len(paths) < 2:
            continue
        rate = read_log(paths[0]).meta["rate_hz"]
        logs = {Path(p).name: read_log(p, rate_hz=rate) for p in paths}
        for name, log in logs.items():
            model = FlightFDD().fit([o.before_onset(PRE_ONSET_MARGIN_S) for n, o in logs.items() if n != name])
            s = model.diagnose(log, train="the other logs' pre-onset flight").to_dict()
            cal = next((n for n in model.notes_ if n.startswith("false-alarm budget")), "")
            found = re.search(r"(\d+) s of steady healthy flight in (\d+) log", cal)
            healthy = f"{found[1]} s in {found[2]} logs" if found else "-"
            first = "-" if s["first_alarm_s"] is None else f"{s['first_alarm_s']:.3f}"
            delay = "-" if s["delay_s"] is None else f"{s['delay_s']:.3f}"
            lines.append(f"| {kind} | {name} | {healthy} | {s['status']} | {_motors(s)} | {first} | "
                         f"{s['onset_s']:.3f} | {delay} | {s['false_alarm_before_onset']} | "
                         f"{s['pre_onset_alarm_share']:.3f} |")
    return "\n".join(lines)


EXPLAIN_GRID_S = (0.05, 0.1, 0.15, 0.25, 0.5, 1.0)


def explain_table(rfly, cut) -> str:
    """Which motors the fault's episode names against the explanation window `explain_s` (the default is
    `flight.EXPLAIN_S`): RflyMAD (each log trained on its own first 10 s) and the 25 mm ArduPilot cut."""
    from quadfdd.flight.fleet import diagnose_fleet
    from quadfdd.flight.model import FlightFDD
    from quadfdd.flight.prep import EXPLAIN_S
    from quadfdd.logs.read import read_log

    names = [Path(p).name for p in rfly] + ["hover_25mm_cut_1.BIN"]
    lines = ["| explain_s (s) | " + " | ".join(names) + " | motor 1 alone in all |",
             "|---" * (len(names) + 2) + "|"]
    good = read_log(cut / "hover_good_prop_1.BIN")
    for explain in EXPLAIN_GRID_S:
        fleet = diagnose_fleet(rfly, None, 10.0, executor="serial", namer__explain_s=explain)
        model = FlightFDD().set_params(namer__explain_s=explain).fit([good])
        cut_fleet = diagnose_fleet([str(cut / "hover_25mm_cut_1.BIN")], model, executor="serial")
        if fleet.errors or cut_fleet.errors:  # a table of the logs that failed would read as a result
            sys.exit(f"explain table: {fleet.errors or cut_fleet.errors}")
        r, a = fleet.scores, cut_fleet.scores
        named = [_motors(s, "components_after_onset") for s in r] + [_motors(s) for s in a]
        mark = " (default)" if explain == EXPLAIN_S else ""
        lines.append(f"| {explain:g}{mark} | " + " | ".join(named) + f" | {all(n == '1' for n in named)} |")
    return "\n".join(lines)


def fleet_line(every) -> str:
    import os

    from quadfdd.flight.fleet import diagnose_fleet
    from quadfdd.parallel import dask_client

    load = os.getloadavg()[0]  # this machine is shared: the times mean little without it
    t0 = time.perf_counter()
    serial = diagnose_fleet(every, None, 10.0, executor="serial")
    t_serial = time.perf_counter() - t0
    client = dask_client("local", workers=2)
    try:
        t0 = time.perf_counter()
        dask = diagnose_fleet(every, None, 10.0, executor=client)
        t_dask = time.perf_counter() - t0
    finally:
        client.close()
    return (f"Fleet of {len(every)} logs (each trained on its own first 10 s): serial {t_serial:.2f} s, Dask local "
            f"cluster of 2 processes {t_dask:.2f} s (ratio {t_serial / t_dask:.2f}); identical results: "
            f"{serial.scores == dask.scores} (load average {load:.1f} at the start, on {os.cpu_count()} cores).")


#: a fresh process (argv: "fit" or "load", "core" or "numpy", a model file, the HIL logs): fit on the last two
#: logs (numba then runs: the calibration is compiled) or load the model they were fitted to (numba not imported),
#: score the first log once by the path given (its first flight in the process), then warm by each path; CPU seconds
_CORE_START = """
import json, sys, time
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log
mode, path, saved, paths = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
logs = [read_log(p, rate_hz=read_log(paths[0]).meta["rate_hz"]) for p in paths]
model = FlightFDD().fit([log.before_onset(1.0) for log in logs[1:]]) if mode == "fit" else FlightFDD.load(saved)
running = "numba" in sys.modules
cols = {c: logs[0].frame[c].to_numpy() for c in logs[0].frame.columns}
def score(use):
    c = time.process_time()
    s = model.scorer(keep_series=False, use_core=use)
    s.update(cols)
    s.close()
    return time.process_time() - c
first = score(path == "core")
core = min(score(True) for _ in range(3))
numpy = min(score(False) for _ in range(3))
print(json.dumps({"n": len(cols["t"]), "running": running, "first": first, "core": core, "numpy": numpy}))
"""

#: fits the model `_CORE_START` loads (argv: the file, then the HIL logs)
_CORE_FIT = """
import sys
from quadfdd.flight.model import FlightFDD
from quadfdd.logs.read import read_log
paths = sys.argv[2:]
logs = [read_log(p, rate_hz=read_log(paths[0]).meta["rate_hz"]) for p in paths]
FlightFDD().fit([log.before_onset(1.0) for log in logs[1:]]).save(sys.argv[1])
"""


def core_break_even(hil, repeat: int = 5) -> list[str]:
    """The compiled core's start against what it saves, in fresh processes (`_CORE_START`, `repeat` a case, in
    turn): a process's first flight by the core against its first by the numpy reference path (CPU timed around
    the flight alone: the fit or load before it varies more than the difference), with numba not yet running (a
    model loaded from its file) and running (a model fitted in the process); the samples from which the core
    pays, beside the numbers the default decides by (`core_layout.CORE_MIN_SAMPLES`, `CORE_WARM_MIN_SAMPLES`)."""
    import json
    import subprocess
    import tempfile

    from quadfdd.flight.scoring.core_layout import CORE_MIN_SAMPLES, CORE_WARM_MIN_SAMPLES

    with tempfile.TemporaryDirectory() as tmp:
        saved = str(Path(tmp) / "model.zip")
        subprocess.run([sys.executable, "-c", _CORE_FIT, saved, *hil], env=_warm_env(), check=True)

        def run(mode, path):
            return json.loads(subprocess.run([sys.executable, "-c", _CORE_START, mode, path, saved, *hil],
                                             env=_warm_env(), capture_output=True, text=True,
                                             check=True).stdout.splitlines()[-1])

        rows = []
        for mode, what, constant, name in (
                ("load", "numba not yet running (the model loaded from its file)", CORE_MIN_SAMPLES, "CORE_MIN_SAMPLES"),
                ("fit", "numba running (the model fitted in the process)", CORE_WARM_MIN_SAMPLES,
                 "CORE_WARM_MIN_SAMPLES")):
            pairs = [(run(mode, "core"), run(mode, "numpy")) for _ in range(repeat)]
            core, numpy = [c for c, _ in pairs], [n for _, n in pairs]
            n = core[0]["n"]
            saved_each = min((r["numpy"] - r["core"]) / r["n"] for r in core + numpy)
            # the start: what the core's first flight costs over the numpy path's, plus what it saved on that flight
            first = min(r["first"] for r in core) - min(r["first"] for r in numpy)
            start = first + n * saved_each
            even = start / saved_each if saved_each > 0 else float("inf")
            running = {r["running"] for r in core + numpy}
            rows.append(f"| a process's first flight ({n} samples) by the compiled core against its first by the numpy "
                        f"reference path, {what}{'' if running == {mode == 'fit'} else ' (numba: ' + str(running) + ')'}"
                        f" (CPU, best of {repeat} processes each) | - | {first:+.3f} s: a start of {start:.3f} s, against "
                        f"{saved_each * 1e6:.2f} us the core saves a sample warm | - | the core pays from {max(even, 0) / 1e3:,.1f} k samples | the default "
                        f"takes the core once the process has scored {constant / 1e3:,.0f} k (`core_layout.{name}`) |")
    return rows


def _warm_env() -> dict:
    """The environment of the timed commands: this source tree, Python's bytecode cache written and read (a
    machine may set PYTHONDONTWRITEBYTECODE; an installed package has its bytecode compiled, so a warm
    command does not compile its modules again)."""
    import os

    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


#: requests timing each `diagnose` row (each the best of its repeats), the best of them kept
DIAGNOSE_ROUNDS = 5


def speed_table(rfly, cut, repeat: int = 3, baseline: Path | None = None) -> str:
    """How fast the flight path is, beside a reference: `FlightFDD.diagnose` on each 222 Hz RflyMAD HIL log
    (`diagnose_speed.diagnose_rows`: trained on the other two's pre-onset flight; by default, and on each path:
    the numpy reference and the compiled sample core, warm; and the scorer alone) against the detection stage's
    batch statistics of the same samples (what scoring a log costs at least) and, with `baseline` (a source
    tree), the same measured on that tree in processes run in turn with this one's; the fit of the two healthy
    ArduPilot hover logs, ``quadfdd log`` with those two as training logs (wall, warm: best of `repeat`
    processes), and every command's ``--help``. Best of `repeat`; the load beside."""
    import os
    import subprocess

    from quadfdd.cli import main as cli
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    def cpu_now():  # this process's CPU time (to the ns) and its finished children's (the commands run as processes)
        t = os.times()
        return time.process_time() + t.children_user + t.children_system

    def best(fn):
        times = []
        for _ in range(repeat):
            w0, c0 = time.perf_counter(), cpu_now()
            fn()
            times.append((time.perf_counter() - w0, cpu_now() - c0))
        return min(t[0] for t in times), min(t[1] for t in times)

    load0 = os.getloadavg()[0]
    hil = [p for p in rfly if "_2000" in Path(p).name]
    signal = []  # whether scipy.signal was imported when each log's diagnose was first timed
    lines = [f"| what | wall (best of {repeat}) | CPU | samples/s | reference | goal |", "|---|---|---|---|---|---|"]
    if len(hil) >= 3:
        from diagnose_speed import diagnose_rows

        rows, signal = diagnose_rows(ROOT, hil, repeat, baseline, rounds=DIAGNOSE_ROUNDS)
        lines += rows
    if len(hil) >= 3:
        lines += core_break_even(hil)
    hover = [cut / n for n in ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN")]
    if all(p.is_file() for p in hover):
        train = [read_log(p) for p in hover]
        wall, cpu = best(lambda: FlightFDD().fit(train))
        lines.append(f"| `fit` of the two healthy hover logs ({sum(len(t.frame) for t in train)} samples) | "
                     f"{wall:.3f} s | {cpu:.3f} s | - | - | <= 0.5 s: {'met' if wall <= 0.5 else 'not met'} |")
        three = [*hover, cut / "hover_25mm_cut_1.BIN"]
        from bench_log_readers import dfreader_fields

        wall, cpu = best(lambda: [read_log(p) for p in three])
        ref, _ = best(lambda: [dfreader_fields(p) for p in three])
        lines.append(f"| `read_log` of those three .BIN logs ({sum(p.stat().st_size for p in three) / 1e6:.1f} MB; "
                     f"parsed with numpy) | {wall:.3f} s | {cpu:.3f} s | - | DFReader reading the same fields "
                     f"{ref:.2f} s ({ref / wall:.0f}x) | - |")
        cmd = [sys.executable, "-m", "quadfdd", "log", "--train", str(hover[0]), "--train", str(hover[1]),
               str(three[2])]
        env = _warm_env()
        subprocess.run(cmd, env=env, capture_output=True, check=True)  # warm: the files and compiled code cached
        wall, cpu = best(lambda: subprocess.run(cmd, env=env, capture_output=True, check=True))
        imports = [sys.executable, "-c", "import quadfdd.cli.flight, quadfdd.flight.model, quadfdd.logs.read"]
        imp_wall, imp_cpu = best(lambda: subprocess.run(imports, env=env, capture_output=True, check=True))
        lines.append(f"| `quadfdd log --train hover_good_prop_1 --train hover_good_prop_2 hover_25mm_cut_1` (a "
                     f"process, warm) | {wall:.2f} s | {cpu:.2f} s | - | a process importing its modules alone "
                     f"(pandas, numpy, click, scipy.special): {imp_wall:.2f} s, {imp_cpu:.2f} s CPU | <= 1.5 s: "
                     f"{'met' if wall <= 1.5 else 'not met'} |")
    env = _warm_env()
    helps, help_cpu = {}, {}
    for name in ["", *sorted(cli.commands)]:
        args = [sys.executable, "-m", "quadfdd", *([name] if name else []), "--help"]
        helps[name or "(none)"], help_cpu[name or "(none)"] = best(
            lambda: subprocess.run(args, env=env, capture_output=True, check=True))
    slowest = max(helps, key=helps.get)
    lines.append(f"| `quadfdd --help` and each of its {len(helps) - 1} commands' `--help` (processes) | slowest "
                 f"{helps[slowest]:.2f} s ({slowest}), median {float(np.median(list(helps.values()))):.2f} s | "
                 f"slowest {max(help_cpu.values()):.2f} s | - | "
                 f"a bare `python -c pass` {best(lambda: subprocess.run([sys.executable, '-c', 'pass']))[0]:.2f} s | "
                 f"<= 0.3 s: {'met' if max(helps.values()) <= 0.3 else 'not met'} |")
    rounds = f"{DIAGNOSE_ROUNDS} requests to a worker process"
    if baseline is not None:
        from diagnose_speed import baseline_label

        rounds += f" on this tree, each followed by the same request to one on {baseline_label(baseline)}"
    lines += ["", f"Load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} "
                  "cores (the goals are for a quiet machine). Each `diagnose` row is the best of "
                  f"{rounds} (`benchmarks/diagnose_speed.py`), each process warm: every path run once first, so numba "
                  "and the compiled core's machine code are loaded (their start in a fresh process is the row below). "
                  "The rows of a process scoring with the compiled core alone come from a second pair of such workers, "
                  "which load the models from their files (fitted in a process of their own) and run nothing but the "
                  "core, as a fleet of logs scored with a saved model does; beside them the page faults of a diagnose "
                  "(the fewest of its repeats: fresh memory the system maps at its first touch, which the other paths' "
                  "and the fit's memory left to the allocator hides in the first workers). "
                  "The commands run as processes with their files and bytecode "
                  "cached (warm: run once first, PYTHONDONTWRITEBYTECODE unset). A process runs its first 10⁶ values of recursive "
                  "filters (the effectiveness model's) in Python, lfilter's arithmetic bit for bit "
                  "(`vehicle.motor.linear_filter`), and imports scipy.signal (0.5-1 s) only past them: a command "
                  "scoring a few logs never imports it, a long run (a fleet, this benchmark, best of its repeats) "
                  "pays it once: here it was imported when each log's diagnose was first timed: "
                  f"{', '.join('yes' if x else 'no' for x in signal) or '-'}."]
    return "\n".join(lines)


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--readme", type=Path, default=None)
    ap.add_argument("--docs", type=Path, default=None)
    ap.add_argument("--no-fleet", action="store_true", help="Skip the serial-vs-Dask timing.")
    ap.add_argument("--baseline", type=Path, default=None,
                    help="The speed table: also time diagnose on this source tree (a checkout of an earlier commit).")
    ap.add_argument("--only", default=None, help="Comma-separated tables to compute (e.g. 'fleet'); default: all.")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        sys.exit("../shared/data is absent")
    rfly = sorted(str(p) for p in (DATA / "rflymad").glob("*.ulg"))
    cut = DATA / "ardupilot_cutprop"
    makers = {"rflymad": lambda: rflymad_table(rfly), "ardupilot": lambda: ardupilot_table(cut),
              "explain": lambda: explain_table(rfly, cut), "one_vehicle": lambda: one_vehicle_table(rfly),
              "fleet": lambda: fleet_line(rfly + sorted(str(p) for p in cut.glob("*.BIN"))),
              "speed": lambda: speed_table(rfly, cut, baseline=args.baseline)}
    if args.no_fleet:
        makers.pop("fleet")
    # the speed table times this machine (minutes, the load beside): only when asked for by name
    wanted = [n for n in makers if n != "speed"] if args.only is None else [
        n.strip() for n in args.only.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in makers]
    if unknown:
        sys.exit(f"--only: unknown table(s) {unknown}; choose from {sorted(makers)}")
    tables = {name: makers[name]() for name in wanted}
    for name, body in tables.items():
        print(f"<!-- tables:{name} -->\n{body}\n<!-- /tables:{name} -->\n")
    for path in (args.readme, args.docs):
        if path is not None:
            replace_sections(path, tables)


if __name__ == "__main__":
    main()
