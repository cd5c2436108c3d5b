"""Wall and CPU time of `quadfdd evaluate` with its defaults, as a user runs it (a fresh process).

    PYTHONPATH=src python3 benchmarks/evaluate_time.py [--repeat 2] [--seeds 2]

Runs ``python -m quadfdd evaluate -q --json`` `--repeat` times in a subprocess and prints the best wall
time, the CPU time of the process and its pool workers, the executor it chose, the machine and its load
before and after. Before the speed work of 2026-12 it took 35-46 s quiet and about 100 s loaded; the goal
is half of that (<= 23 s quiet, `docs/performance.md` § Goals). Prints, asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOAL_QUIET_S = 23.0


def once(seeds: int) -> tuple[float, float, dict]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "quadfdd", "evaluate", "-q", "--json", "--seeds", str(seeds)],
                         env=env, capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(out.stdout)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    results = [once(args.seeds) for _ in range(args.repeat)]
    load1 = os.getloadavg()[0]
    wall, cpu, doc = min(results, key=lambda r: r[0])
    print(f"machine: {os.cpu_count()} cores, load average {load0:.1f} before, {load1:.1f} after (1 min)")
    print(f"quadfdd evaluate --seeds {args.seeds} (defaults otherwise): best wall {wall:.1f} s of {args.repeat}, "
          f"CPU {cpu:.1f} s (this process's children), executor: {doc.get('executor')}")
    met = "met" if wall <= GOAL_QUIET_S else "not met"
    print(f"goal (half of the 35-46 s quiet before the speed work): <= {GOAL_QUIET_S:g} s on a quiet machine: {met} at load {load0:.1f}")
    print(f"summary: {wall:.1f} s wall (best of {args.repeat}), {cpu:.1f} CPU-seconds with its workers, executor "
          f"{doc.get('executor')}")


if __name__ == "__main__":
    main()
