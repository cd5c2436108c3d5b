"""Peak memory and time of `read_log` on generated logs ten times the size of the shared ones.

    PYTHONPATH=src python3 benchmarks/log_memory.py [--megabytes 25] [--formats tlog ulog dataflash]

For each format: a log of about `--megabytes` MB written by the test suite's writers
(`tests/scale_logs.py`), read in a fresh process; prints the file size, the time, the peak resident
memory above the process's after imports, that peak as a multiple of the file size, and the
estimate `quadfdd.core.memory` refuses logs by (its per-byte factor × the size). Asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEASURE = """
import json, resource, sys, time
import pandas, pyulog, pymavlink.DFReader
from pymavlink.dialects.v20 import ardupilotmega
from quadfdd.logs.read import read_log
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
start = time.perf_counter()
log = read_log(sys.argv[1])
seconds = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": seconds, "peak_bytes": (peak - base) * 1024, "rows": len(log.frame)}))
"""


def measure(path: Path) -> dict:
    """Read `path` in a fresh process: {"seconds", "peak_bytes" (above the imports), "rows"}."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", MEASURE, str(path)], capture_output=True, text=True, env=env,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megabytes", type=float, default=25.0)
    parser.add_argument("--formats", nargs="+", default=["tlog", "ulog", "dataflash"])
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))
    import scale_logs
    from quadfdd.core.memory import LOG_PEAK_PER_BYTE

    print(f"{'format':10s} {'MB':>6s} {'read s':>7s} {'peak MB':>8s} {'x file':>7s} {'estimate x':>10s} {'rows':>8s}")
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in args.formats:
            path = Path(tmp) / f"long{scale_logs.SUFFIX[fmt]}"
            scale_logs.WRITERS[fmt](path, megabytes=args.megabytes)
            size = path.stat().st_size
            m = measure(path)
            print(f"{fmt:10s} {size / 1e6:6.1f} {m['seconds']:7.1f} {m['peak_bytes'] / 1e6:8.0f} "
                  f"{m['peak_bytes'] / size:7.2f} {LOG_PEAK_PER_BYTE[fmt]:10.1f} {m['rows']:8d}")
            path.unlink()


if __name__ == "__main__":
    main()
