"""The README's Benchmarks table, written by running the benchmark scripts (never typed by hand).

    PYTHONPATH=src nice -n 10 python3 benchmarks/readme_benchmarks.py [--only simulate,live_stream] \
        [--readme README.md]

Runs each script of `SCRIPTS` in a fresh process, one after the other, and takes the line it closes
with (``summary: ...``, the headline numbers and whether each goal is met) into one row, with the load
average (1 min) before and after the script and the date: on a shared machine the load is part of the
number. With ``--readme`` the table replaces the text between the ``<!-- tables:benchmarks -->``
markers; ``--only`` runs some scripts and keeps the other rows as the README has them (each row says
when and at what load it was measured). A script that fails or prints no summary gives a row saying
so. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

#: script -> (its arguments, what it measures)
SCRIPTS = {
    "simulate": ([], "1000 runs x 10 s at 500 Hz of the closed loop, compiled (numba, the `[speed]` extra; the runs "
                     "stepped side by side as lanes) and numpy, against scipy's `solve_ivp` on quadfdd's own model "
                     "(one call per run, the controller's zero-order hold in the right-hand side)"),
    "monitor": ([], "T² + SPE on 10⁶ x 16 against a plain numpy computation of the same statistics, the fused "
                    "kernels, other PCA-monitoring libraries where installed, one sample at a time"),
    "hybrid": ([], "the hybrid model's nonlinearity sweep (a stand-in term; the six hover terms on the compiled "
                   "loop) and `HybridModel.fit` on the reproduce experiment's training set"),
    "bench_log_readers": ([], "reading every shared ULog and DataFlash log against the parser a user would call "
                              "(pyulog.ULog; DFReader reading the same fields), the parsing alone and `read_log`"),
    "live_stream": ([], "the stream side of `quadfdd live` (the light MAVLink decoder, the vehicle's link, sample "
                        "assembly) on the 222 Hz RflyMAD HIL log sent as MAVLink through a .tlog; the scoring is "
                        "`benchmarks/live.py`"),
    "live_vehicles": ([], "how many 222 Hz vehicles one core keeps up with in `quadfdd live`: decode, link, assembly "
                          "and score of 8 vehicles in one process, the light decoder beside pymavlink's, every "
                          "message at the sample rate and a realistic message mix"),
    "reproduce": ([], "`quadfdd reproduce` in one process, report included: wall and CPU seconds of each step "
                      "(`--busy K` beside K busy-looping processes)"),
    "evaluate_time": ([], "`quadfdd evaluate` with its defaults (2 seeds), a fresh process as a user runs it: wall "
                          "and CPU seconds, the executor it chose"),
    "speed_tricks": (["--rounds", "1"], "what each kept speed trick buys: the same work with it and switched off "
                                        "(`core-scratch`: the compiled core's diagnose of the three 222 Hz HIL "
                                        "logs, saved models; `transforms`: `evaluate`'s defaults for one seed, "
                                        "serially; `evaluation-worker`: `reproduce`), interleaved"),
}
MARKER = "benchmarks"
#: the environment variables that limit the threads a script may use (named under the table when set)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
HEAD = ["| script | what | result | load before / after | measured |", "|---|---|---|---|---|"]


def run_script(name: str, args: list[str]) -> str:
    """The table row of one script: its summary line, the load before and after, today's date."""
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, str(ROOT / "benchmarks" / f"{name}.py"), *args], env=env, cwd=ROOT,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    found = [line[len("summary:"):].strip() for line in done.stdout.splitlines() if line.startswith("summary:")]
    skipped = [line for line in done.stdout.splitlines() if line.startswith("skipped:")]
    if done.returncode != 0:
        tail = (done.stderr.strip().splitlines() or ["no output"])[-1]
        result = f"failed (exit {done.returncode}: {tail[:100]})"
    elif found:
        result = "; ".join(found)
    else:
        result = skipped[0] if skipped else "no summary line printed"
    when = time.strftime("%Y-%m-%d")
    cmd = " ".join([f"benchmarks/{name}.py", *args])
    return f"| `{cmd}` | {SCRIPTS[name][1]} | {result} | {load0:.1f} / {load1:.1f} | {when}, {wall:.0f} s in all |"


def kept_rows(readme: Path) -> dict:
    """The rows the README's table holds now, by script name."""
    text = readme.read_text(encoding="utf-8")
    match = re.search(rf"<!-- tables:{MARKER} -->\n(.*?)\n<!-- /tables:{MARKER} -->", text, re.S)
    rows = {}
    for line in (match.group(1).splitlines() if match else []):
        name = re.match(r"\| `benchmarks/(\w+)\.py", line)
        if name:
            rows[name.group(1)] = line
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default=None, help="comma-separated scripts to run (default: all of them)")
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    chosen = list(SCRIPTS) if args.only is None else [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in SCRIPTS]
    if unknown:
        sys.exit(f"unknown script(s) {', '.join(unknown)}; choose from {', '.join(SCRIPTS)}")
    rows = kept_rows(args.readme) if args.readme else {}
    for name in chosen:
        rows[name] = run_script(name, SCRIPTS[name][0])
        print(rows[name], flush=True)
    body = "\n".join(HEAD + [rows[name] for name in SCRIPTS if name in rows]) + (
        f"\n\nWritten by `benchmarks/readme_benchmarks.py`: each script run in a fresh process on {os.cpu_count()} "
        "cores shared with other jobs, the line it closes with; the load average (1 min) before and after it is "
        "part of its numbers (a load of 2 on 2 cores is a busy machine); thread limits "
        + (", ".join(f"{k}={os.environ[k]}" for k in THREAD_VARIABLES if k in os.environ) or "none") + ".")
    print(body)
    if args.readme:
        from readme_tables import replace_sections

        replace_sections(args.readme, {MARKER: body})


if __name__ == "__main__":
    main()
