"""Where a local process pool starts to pay for `quadfdd evaluate`: serial against 2 processes, same run.

    PYTHONPATH=src python3 benchmarks/executor_choice.py [--units 2,3,5,9] [--workers 2]

Each line is one small evaluation (one seed, `healthy + k` units of 2 runs, every method) timed
serially and on a fresh pool, with their ratio; then the pieces of the cost model behind
`quadfdd.runs.montecarlo.MIN_POOL_UNITS_PER_SEED`: the per-seed fit (every worker repeats it), one unit,
and the start of a pool (spawn + import). Prints, asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ProcessPoolExecutor

FAULTS = ("A", "B", "motor:1", "rotor:1", "sensor:phi", "motor:2", "rotor:2", "motor:3", "rotor:3", "motor:4")


def _warm(_):
    import quadfdd.runs.montecarlo  # noqa: F401  (what a worker imports before its first unit)

    return os.getpid()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--units", default="2,3,5,9")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    from quadfdd.runs import montecarlo as ev

    t = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        list(pool.map(_warm, range(args.workers)))
    start = time.perf_counter() - t
    t = time.perf_counter()
    ev.fitted_methods(0, 15, 155, tuple(ev.METHODS), 0.01)
    fit = time.perf_counter() - t
    t = time.perf_counter()
    ev.run_unit(ev.Unit(0, "A", 1.0, 2))
    unit = time.perf_counter() - t
    print(f"pool start {start:.2f} s, per-seed fit {fit:.2f} s, one unit {unit:.2f} s, cores {os.cpu_count()}, "
          f"load {os.getloadavg()[0]:.1f}")
    for n in (int(k) for k in args.units.split(",")):
        times = {}
        for executor in ("serial", "processes"):
            ev.fitted_methods.cache_clear()
            t = time.perf_counter()
            ev.evaluate(runs=2, seeds=[0], severities=(1.0,), faults=FAULTS[: n - 1], healthy_runs=2,
                        executor=executor, workers=args.workers)
            times[executor] = time.perf_counter() - t
        print(f"{n:3d} units: serial {times['serial']:6.1f} s  pool {times['processes']:6.1f} s  "
              f"pool/serial {times['processes'] / times['serial']:.2f}  (load {os.getloadavg()[0]:.1f})", flush=True)


if __name__ == "__main__":
    main()
