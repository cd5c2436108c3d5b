"""Damaged shared logs scored against their clean verdict: a crash, a traceback, a changed verdict or an
unbounded run is a defect to look at (one damaged byte should cost a note, not a verdict).

Each shared log is scored clean and then under seeded mutations: cuts, zeroed blocks, random bytes, and one
byte of what no checksum protects: for DataFlash one field of one message (ATT, RATE, RCOU, BAT, EV, PARM),
for a ULog one data message of the topics read (`ULOG_TOPICS`), for a tlog one packet's arrival time. Every reader is covered: DataFlash, PX4 ULog, RflyMAD's ULog and a MAVLink tlog (the shared
data hold none: hover_good_prop_2 replayed into one by `quadfdd replay`). ArduPilot logs and the tlog are
scored by a model fitted on hover_good_prop_1, the others trained on their own first seconds. Prints every
mutation whose outcome differs from the clean verdict, then the counts (a cut that ends a log before its
fault's onset changes the verdict rightly: the fault is no longer in it); a scoring that takes longer than
--limit seconds is a hang.

    PYTHONPATH=src python benchmarks/fuzz_verdicts.py [--trials 40] [--seed 0] [--log NAME ...] [--limit 120]
"""

from __future__ import annotations

import argparse
import random
import signal
import sys
import tempfile
import time
import traceback
from pathlib import Path

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
#: log -> (folder, train seconds without a model); ArduPilot logs are scored by the hover model
LOGS = {"hover_good_prop_2.BIN": "ardupilot_cutprop", "hover_25mm_cut_1.BIN": "ardupilot_cutprop",
        "TestCase_1_2000000000.ulg": "rflymad", "sample_px4_events.ulg": "px4", "hover_good_prop_2.tlog": None}
#: logs written for the campaign (name -> the shared log replayed into it)
REPLAYED = {"hover_good_prop_2.tlog": ("ardupilot_cutprop", "hover_good_prop_2.BIN")}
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


#: ULog topics whose data messages are damaged one byte at a time (a ULog message has no checksum)
ULOG_TOPICS = ("vehicle_attitude", "vehicle_angular_velocity", "actuator_outputs", "actuator_motors",
               "battery_status", "vehicle_status", "actuator_armed", "vehicle_land_detected",
               "vehicle_attitude_setpoint", "esc_status", "rfly_ctrl_lxl")


def ulog_fields(data: bytes) -> list[tuple[str, int, int]]:
    """(topic, offset, size) of the payload of every data message of `ULOG_TOPICS` in a ULog (after its 16-byte
    header, each message is a uint16 size, a type byte and the payload; 'A' subscribes a topic to an id,
    'D' carries the id and the topic's bytes)."""
    ids, out, i = {}, [], 16
    while i + 3 <= len(data):
        size, kind = int.from_bytes(data[i:i + 2], "little"), data[i + 2]
        body = data[i + 3:i + 3 + size]
        if kind == ord("A") and len(body) >= 3:
            name = body[3:].decode("latin1")
            if name in ULOG_TOPICS:
                ids[int.from_bytes(body[1:3], "little")] = name
        elif kind == ord("D") and len(body) > 2 and int.from_bytes(body[:2], "little") in ids:
            out.append((ids[int.from_bytes(body[:2], "little")], i + 5, size - 2))
        i += 3 + size
    return out


def tlog_stamps(data: bytes) -> list[tuple[str, int, int]]:
    """("arrival", offset, 8) of every packet's arrival time in a tlog (8 bytes, big-endian µs, before each
    MAVLink v1 or v2 packet): the one part of a tlog its packets' CRC does not check."""
    out, i = [], 0
    while i + 10 <= len(data):
        magic = data[i + 8]
        if magic == 0xFD:
            length = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE:
            length = 8 + data[i + 9]
        else:
            break
        out.append(("arrival", i, 8))
        i += 8 + length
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


class Hang(Exception):
    """A scoring that took longer than the campaign's limit."""


def _alarm(signum, frame):
    raise Hang()


def replayed(name: str, folder: Path) -> Path:
    """The tlog `name` written from its shared log by `quadfdd replay` (as fast as possible)."""
    from click.testing import CliRunner

    from quadfdd.cli import main as cli

    where, source = REPLAYED[name]
    target = folder / name
    got = CliRunner().invoke(cli, ["replay", str(DATA / where / source), str(target), "--speed", "0"])
    if got.exit_code != 0:
        raise SystemExit(f"replay of {source} failed: {got.output}")
    return target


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
    parser.add_argument("--limit", type=float, default=120.0, help="seconds a scoring may take (else a hang)")
    parser.add_argument("--show-errors", action="store_true", help="print every refusal's message too")
    args = parser.parse_args()
    if not DATA.is_dir():
        print(f"no shared data at {DATA}")
        return 0
    from quadfdd.core.errors import QuadfddError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    hover = FlightFDD().fit([read_log(DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN")])
    counts = {"same": 0, "error": 0, "changed": 0, "traceback": 0, "hang": 0}
    slowest = 0.0
    signal.signal(signal.SIGALRM, _alarm)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.log or sorted(LOGS):
            source = replayed(name, Path(tmp)) if name in REPLAYED else DATA / LOGS[name] / name
            model = hover if name.endswith((".BIN", ".tlog")) else None
            train_s = TRAIN_S.get(name, 10.0)
            clean = verdict(source, model, train_s)
            print(f"{name}: clean {clean}")
            data = source.read_bytes()
            fields = {".BIN": dataflash_fields, ".ulg": ulog_fields, ".tlog": tlog_stamps}[source.suffix](data)
            target = Path(tmp) / f"mutated{source.suffix}"
            for label, mutated in mutations(data, fields, random.Random(args.seed), args.trials):
                target.write_bytes(mutated)
                start = time.perf_counter()
                signal.setitimer(signal.ITIMER_REAL, args.limit)
                try:
                    got = verdict(target, model, train_s)
                    outcome = "same" if got == clean else "changed"
                except Hang:
                    got, outcome = f"no verdict after {args.limit:g} s", "hang"
                except QuadfddError as exc:
                    got, outcome = f"error: {exc}", "error"
                except Exception as exc:  # noqa: BLE001 - what the campaign looks for
                    frame = traceback.extract_tb(exc.__traceback__)[-1]
                    got, outcome = f"{type(exc).__name__}: {exc} at {frame.filename}:{frame.lineno}", "traceback"
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
                slowest = max(slowest, time.perf_counter() - start)
                counts[outcome] += 1
                if outcome in ("changed", "traceback", "hang") or (args.show_errors and outcome == "error"):
                    print(f"  {label}: {outcome}: {got[:200]}")
    print(", ".join(f"{k} {v}" for k, v in counts.items()) + f"; slowest scoring {slowest:.1f} s")
    return 1 if counts["traceback"] or counts["hang"] else 0


if __name__ == "__main__":
    sys.exit(main())
