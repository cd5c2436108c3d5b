"""Damaged shared logs scored against their clean verdict: a crash, a traceback, a changed verdict or an
unbounded run is a defect to look at (one damaged byte should cost a note, not a verdict).

Each shared log is scored clean and then under seeded mutations: cuts, zeroed blocks, random bytes, and
for DataFlash one byte of one field of one message (ATT, RATE, RCOU, BAT, EV, PARM; a DataFlash message has
no checksum). ArduPilot logs are scored by a model fitted on hover_good_prop_1, the others trained on their
own first seconds. Prints every mutation whose outcome differs from the clean verdict, then the counts (a cut
that ends a log before its fault's onset changes the verdict rightly: the fault is no longer in it).

    PYTHONPATH=src python benchmarks/fuzz_verdicts.py [--trials 40] [--seed 0] [--log NAME ...]
"""

from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
import traceback
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
#: log -> (folder, train seconds without a model); ArduPilot logs are scored by the hover model
LOGS = {"hover_good_prop_2.BIN": "ardupilot_cutprop", "hover_25mm_cut_1.BIN": "ardupilot_cutprop",
        "TestCase_1_2000000000.ulg": "rflymad", "sample_px4_events.ulg": "px4"}
TRAIN_S = {"sample_px4_events.ulg": 4.0}
#: DataFlash messages whose fields are damaged one byte at a time
FIELDS = ("ATT", "RATE", "RCOU", "BAT", "EV", "PARM")
_SIZES = dict(b=1, B=1, h=2, H=2, i=4, I=4, f=4, d=8, n=4, N=16, Z=64, c=2, C=2, e=4, E=4, L=4, M=1, q=8, Q=8, a=64)


def dataflash_fields(data: bytes) -> list[tuple[str, int, int]]:
    """(message, offset, size) of every field of every message of `FIELDS` in a DataFlash log."""
    formats, i = {}, 0
    while (i := data.find(b"\xa3\x95\x80", i)) >= 0:
        name = data[i + 5:i + 9].rstrip(b"\0").decode("latin1")
        formats[data[i + 3]] = (name, data[i + 4], data[i + 9:i + 25].rstrip(b"\0").decode("latin1"))
        i += 89
    out = []
    for type_id, (name, length, fmt) in formats.items():
        if name not in FIELDS or any(c not in _SIZES for c in fmt):
            continue
        offsets, at = [], 3
        for c in fmt:
            offsets.append((at, _SIZES[c]))
            at += _SIZES[c]
        i = 0
        while (i := data.find(b"\xa3\x95" + bytes([type_id]), i)) >= 0:
            if data[i + length:i + length + 2] in (b"\xa3\x95", b""):
                out += [(name, i + off, size) for off, size in offsets]
            i += 1
    return out


def mutations(data: bytes, fields, rng: random.Random, trials: int):
    """(label, bytes): cuts, zeroed blocks, random bytes and, with `fields`, one byte of one field."""
    kinds = ("cut", "zero", "random", "field") if fields else ("cut", "zero", "random")
    for k in range(trials):
        kind, out = kinds[k % len(kinds)], bytearray(data)
        if kind == "cut":
            at = rng.randrange(len(data) // 4, len(data))
            yield f"cut at {at}", bytes(out[:at])
        elif kind == "zero":
            at, size = rng.randrange(len(data)), rng.choice((16, 256, 4096))
            out[at:at + size] = bytes(len(out[at:at + size]))
            yield f"{size} bytes zeroed at {at}", bytes(out)
        elif kind == "random":
            where = [rng.randrange(len(data)) for _ in range(rng.choice((1, 4, 16, 64)))]
            for i in where:
                out[i] = rng.randrange(256)
            yield f"{len(where)} random byte(s) from {min(where)}", bytes(out)
        else:
            name, at, size = rng.choice(fields)
            i = at + rng.randrange(size)
            out[i] = rng.randrange(256)
            yield f"{name} field byte {i}: {data[i]:#04x} -> {out[i]:#04x}", bytes(out)


def verdict(path, model, train_s) -> str:
    from quadfdd.flight.model import diagnose_log

    score = diagnose_log(path, model) if model is not None else diagnose_log(path, train_seconds=train_s)
    row = score.row()
    return f"{row['verdict']} {row['motors']}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log", action="append", choices=sorted(LOGS))
    args = parser.parse_args()
    if not DATA.is_dir():
        print(f"no shared data at {DATA}")
        return 0
    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    hover = FlightFDD().fit([read_log(DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN")])
    counts = {"same": 0, "error": 0, "changed": 0, "traceback": 0}
    slowest = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.log or sorted(LOGS):
            source = DATA / LOGS[name] / name
            model = hover if name.endswith(".BIN") else None
            train_s = TRAIN_S.get(name, 10.0)
            clean = verdict(source, model, train_s)
            print(f"{name}: clean {clean}")
            data = source.read_bytes()
            fields = dataflash_fields(data) if name.endswith(".BIN") else []
            target = Path(tmp) / f"mutated{source.suffix}"
            for label, mutated in mutations(data, fields, random.Random(args.seed), args.trials):
                target.write_bytes(mutated)
                start = time.perf_counter()
                try:
                    got = verdict(target, model, train_s)
                    outcome = "same" if got == clean else "changed"
                except QuadfddError as exc:
                    got, outcome = f"error: {exc}", "error"
                except Exception as exc:  # noqa: BLE001 - what the campaign looks for
                    frame = traceback.extract_tb(exc.__traceback__)[-1]
                    got, outcome = f"{type(exc).__name__}: {exc} at {frame.filename}:{frame.lineno}", "traceback"
                slowest = max(slowest, time.perf_counter() - start)
                counts[outcome] += 1
                if outcome in ("changed", "traceback"):
                    print(f"  {label}: {outcome}: {got[:200]}")
    print(", ".join(f"{k} {v}" for k, v in counts.items()) + f"; slowest scoring {slowest:.1f} s")
    return 1 if counts["traceback"] else 0


if __name__ == "__main__":
    sys.exit(main())
