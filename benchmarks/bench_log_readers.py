"""Time `read_log` on the shared logs against the bare parser it wraps, in the same run.

    PYTHONPATH=src python3 benchmarks/bench_log_readers.py [--repeat N]

For each file: size, the parser alone (pyulog.ULog / a DFReader pass over every message), read_log
(parser + resampling + mapping), and their ratio. Prints ratios, asserts nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def bare_parse(path: Path) -> None:
    if path.suffix.lower() == ".ulg":
        from pyulog import ULog

        ULog(str(path))
        return
    from pymavlink import DFReader

    with contextlib.redirect_stdout(io.StringIO()):
        reader = DFReader.DFReader_binary(str(path))
        while reader.recv_msg() is not None:
            pass


def best_of(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from quadfdd.logs.read import read_log

    files = sorted(p for sub in ("px4", "rflymad", "ardupilot_cutprop") for p in (DATA / sub).glob("*")
                   if p.suffix.lower() in (".ulg", ".bin"))
    if not files:
        print(f"no logs under {DATA}; nothing to time")
        return
    from quadfdd.core.errors import QuadfddError

    readable = []
    for path in files:  # a log read_log refuses (a VTOL, a fixed-wing) is named and left out of the timing
        try:
            read_log(path)
            readable.append(path)
        except QuadfddError as exc:
            print(f"not timed: {exc}")
    files = readable
    print(f"{'file':45s} {'MB':>6s} {'parser s':>9s} {'read_log s':>11s} {'ratio':>6s} {'samples':>8s}")
    total_parse = total_read = 0.0
    for path in files:
        parse_s = best_of(lambda: bare_parse(path), args.repeat)
        read_s = best_of(lambda: read_log(path), args.repeat)
        n = read_log(path).meta["n_samples"]
        total_parse, total_read = total_parse + parse_s, total_read + read_s
        print(f"{str(path.relative_to(DATA)):45s} {path.stat().st_size / 1e6:6.2f} {parse_s:9.3f} "
              f"{read_s:11.3f} {read_s / parse_s:6.2f} {n:8d}")
    print(f"{'all':45s} {'':6s} {total_parse:9.3f} {total_read:11.3f} {total_read / total_parse:6.2f}")
    print(f"summary: read_log on the {len(files)} shared .ulg/.BIN logs {total_read:.2f} s in all (best of "
          f"{args.repeat} each), {total_read / total_parse:.2f}x the bare parsers it wraps ({total_parse:.2f} s)")


if __name__ == "__main__":
    main()
