"""Time reading the shared logs against the parsers a competent user would call, in the same run.

    PYTHONPATH=src python3 benchmarks/bench_log_readers.py [--repeat N]

For each file: its size; the reference (a .ulg: pyulog.ULog; a .BIN: pymavlink's DFReader reading the
messages the reader uses, ``recv_match`` over their types and each field by name, as its users write
it), and DFReader's pass over every message; the project's parsing alone (`read_raw`: a .BIN parsed
with numpy, `quadfdd.logs.dataflash_frames`) and `read_log` (parsing, resampling, mapping); the ratios
reference / parsing and reference / read_log. Best of `--repeat`, the load beside. Prints, asserts
nothing.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def dfreader_every_message(path: Path) -> None:
    """DFReader's pass over every message of a log (what ``mavlogdump`` does)."""
    from pymavlink import DFReader

    from quadfdd.logs.quiet import silenced_output

    with silenced_output():
        reader = DFReader.DFReader_binary(str(path))
        while reader.recv_msg() is not None:
            pass


def dfreader_fields(path: Path) -> dict:
    """The fields the DataFlash reader uses, read through DFReader as its users write it: each wanted
    message by ``recv_match``, each field by name, gathered into arrays."""
    import numpy as np
    from pymavlink import DFReader

    from quadfdd.logs.dataflash import FIELDS, INSTANCE, TEXT, WANTED
    from quadfdd.logs.quiet import silenced_output

    names = {k: [f if isinstance(f, str) else f[0] for f in fields] for k, fields in FIELDS.items()}
    names["RCOU"] = ["TimeUS", *(f"C{c}" for c in range(1, 15))]
    rows = {}
    with silenced_output():
        reader = DFReader.DFReader_binary(str(path))
        while (msg := reader.recv_match(type=list(WANTED))) is not None:
            kind = msg.get_type()
            rows.setdefault(kind, []).append([getattr(msg, f, 0 if f in INSTANCE else np.nan) for f in names[kind]])
    return {k: v if k in TEXT else np.asarray(v, dtype=float) for k, v in rows.items()}


def ulog_reference(path: Path) -> None:
    from pyulog import ULog

    ULog(str(path))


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
    from quadfdd.core.errors import QuadfddError
    from quadfdd.logs.formats import read_raw
    from quadfdd.logs.read import read_log

    files = sorted(p for sub in ("px4", "rflymad", "ardupilot_cutprop") for p in (DATA / sub).glob("*")
                   if p.suffix.lower() in (".ulg", ".bin"))
    if not files:
        print(f"no logs under {DATA}; nothing to time")
        return
    readable = []
    for path in files:  # a log read_log refuses (a VTOL, a fixed-wing) is named and left out of the timing
        try:
            read_log(path)
            readable.append(path)
        except QuadfddError as exc:
            print(f"not timed: {exc}")
    load0 = os.getloadavg()[0]
    print(f"{'file':45s} {'MB':>6s} {'reference s':>11s} {'every msg s':>11s} {'parse s':>8s} {'read_log s':>10s} "
          f"{'ref/parse':>9s} {'ref/read':>8s}")
    totals = {"bin": [0.0, 0.0, 0.0], "ulg": [0.0, 0.0, 0.0]}
    for path in readable:
        kind = "ulg" if path.suffix.lower() == ".ulg" else "bin"
        ref_s = best_of(lambda: (ulog_reference if kind == "ulg" else dfreader_fields)(path), args.repeat)
        every = "-" if kind == "ulg" else f"{best_of(lambda: dfreader_every_message(path), args.repeat):.3f}"
        parse_s = best_of(lambda: read_raw(path), args.repeat)
        read_s = best_of(lambda: read_log(path), args.repeat)
        for i, v in enumerate((ref_s, parse_s, read_s)):
            totals[kind][i] += v
        print(f"{str(path.relative_to(DATA)):45s} {path.stat().st_size / 1e6:6.2f} {ref_s:11.3f} {every:>11s} "
              f"{parse_s:8.3f} {read_s:10.3f} {ref_s / parse_s:9.1f} {ref_s / read_s:8.1f}")
    for kind, (ref_s, parse_s, read_s) in totals.items():
        if ref_s:
            ref = "pyulog.ULog" if kind == "ulg" else "DFReader reading the same fields"
            print(f"summary: .{kind} reference ({ref}) {ref_s:.2f} s, parsing {parse_s:.2f} s "
                  f"({ref_s / parse_s:.1f}x as fast), read_log {read_s:.2f} s ({ref_s / read_s:.1f}x as fast)")
    print(f"best of {args.repeat}; load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on "
          f"{os.cpu_count()} cores")


if __name__ == "__main__":
    main()
