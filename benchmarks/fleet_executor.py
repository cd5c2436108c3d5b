"""When a local Dask cluster pays for `quadfdd fleet`: the same logs serially and on a fresh cluster.

    PYTHONPATH=src python3 benchmarks/fleet_executor.py [LOG ...] [--workers 2] [--repeat 2]

Default logs: the 7 ArduPilot cut-propeller logs and the 6 RflyMAD logs of ../shared/data. Prints, per
set, the serial time per log, the cluster's start (LocalCluster and Client until both workers are up),
the fleet on the cluster, the ratio cluster/serial, and the cost model behind
`quadfdd.flight.fleet.choose_fleet_executor` (the cluster pays when the serial work left after the
first log exceeds `DASK_PAYS_S`), with the load average. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _sets(paths):
    if paths:
        return {"given": [str(p) for p in paths]}
    return {name: sorted(str(p) for p in (DATA / folder).glob(pattern))
            for name, folder, pattern in (("ardupilot", "ardupilot_cutprop", "*.BIN"),
                                          ("rflymad", "rflymad", "*.ulg"))
            if (DATA / folder).is_dir()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args(argv)
    from quadfdd.flight.fleet import DASK_PAYS_S, diagnose_fleet
    from quadfdd.parallel import dask_client

    print(f"load average {os.getloadavg()[0]:.1f} at the start, {os.cpu_count()} cores")
    for name, paths in _sets(args.logs).items():
        serial, cluster, start = [], [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            diagnose_fleet(paths, executor="serial")
            serial.append(time.perf_counter() - t)
            t = time.perf_counter()
            client = dask_client("local", workers=args.workers)
            client.wait_for_workers(args.workers)
            start.append(time.perf_counter() - t)
            try:
                diagnose_fleet(paths, executor=client, workers=args.workers)
            finally:
                client.close()
            cluster.append(time.perf_counter() - t)
        s, c, st = min(serial), min(cluster), min(start)
        per_log = s / len(paths)
        print(f"{name}: {len(paths)} logs; serial {s:.1f} s ({per_log:.2f} s per log); cluster start {st:.1f} s, "
              f"fleet on it {c:.1f} s with the start: cluster/serial {c / s:.2f}; serial work after the first log "
              f"{s - per_log:.1f} s against DASK_PAYS_S {DASK_PAYS_S:g} s -> "
              f"{'cluster' if s - per_log > DASK_PAYS_S else 'serial'} (best of {args.repeat}; load "
              f"{os.getloadavg()[0]:.1f} at the end)")


if __name__ == "__main__":
    main()
