"""Where `quadfdd reproduce` spends its time: wall and CPU seconds of each step, this process and its
pool workers apart.

    PYTHONPATH=src python3 benchmarks/reproduce.py [--out /tmp/quadfdd-reproduce]

The evaluation's worker process runs beside this process's steps, so its CPU time is counted when it
finishes; the total CPU time over the number of cores is the least
wall time the machine allows. Goal (`docs/performance.md` § Goals): <= 10 s quiet, <= 20 s loaded. `--busy K` starts K
busy-looping processes for the run (other jobs on the machine) and stops them after.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time


def cpu_seconds() -> tuple[float, float]:
    """(this process, its finished children) user + system CPU seconds."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, children.ru_utime + children.ru_stime


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="report folder (default: a temporary one)")
    parser.add_argument("--busy", type=int, default=0, help="busy-looping processes beside the run")
    args = parser.parse_args()
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        run(args)
    finally:
        for p in busy:
            p.kill()


def run(args):
    from quadfdd.app.reproduce import reproduce

    out = args.out or tempfile.mkdtemp(prefix="quadfdd-reproduce-")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"machine: {cores} cores, load average {os.getloadavg()[0]:.1f} at the start, {args.busy} busy "
          "process(es) beside the run")
    start = time.perf_counter()
    last = [start, *cpu_seconds(), "start"]

    def step(message):
        now, (own, children) = time.perf_counter(), cpu_seconds()
        print(f"  {last[3]:70s} {now - last[0]:6.1f} s wall, CPU {own - last[1]:5.1f} s here, "
              f"{children - last[2]:5.1f} s in workers")
        last[:] = [now, own, children, message]

    reproduce(out, progress=step)
    step("")
    wall, (own, children) = time.perf_counter() - start, cpu_seconds()
    print(f"total {wall:.1f} s wall (goal <= 10 s quiet: {'met' if wall <= 10 else 'not met'}; <= 20 s with "
          f"other jobs running: {'met' if wall <= 20 else 'not met'}), "
          f"{own + children:.1f} CPU-seconds ({own:.1f} here, {children:.1f} in workers): at least "
          f"{(own + children) / cores:.1f} s on {cores} cores; load average {os.getloadavg()[0]:.1f} at the end")
    print(f"summary: {wall:.1f} s wall in one process, {own + children:.1f} CPU-seconds ({own:.1f} here, "
          f"{children:.1f} in the evaluation's worker){f', beside {args.busy} busy process(es)' if args.busy else ''}")


if __name__ == "__main__":
    main()
