"""A flight-log file parsed by the reader its first bytes call for: PX4 ULog (`quadfdd.logs.ulog`), ArduPilot
DataFlash (`quadfdd.logs.dataflash`) or MAVLink telemetry (`quadfdd.logs.tlog`), each signal on its own
clock (`quadfdd.logs.raw.RawLog`); `quadfdd.logs.read` puts it on one time base."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.core.terminal import printable
from quadfdd.logs.raw import REQUIRED_ROLES, ROLE_WORDS, RawLog

ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_MAGIC = b"\xa3\x95"
MAVLINK_STX = (0xFE, 0xFD)


def read_raw(path, *, n_motors: int | None = None, pwm_range=None, system=None, max_memory=None) -> RawLog:
    """The parsed log (signals on their own clocks) that `read_log` resamples; `logs-info` describes it
    even when it lacks what a frame needs. `n_motors` None reads the motors of the vehicle the log
    describes."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"log file not found: {path}" if not path.exists() else
                         f"{path} is not a regular file (a folder, FIFO or device); give a flight log file")
    fmt = detect_format(path)
    _check_pwm_range(pwm_range)
    from quadfdd.core.memory import check_memory, log_estimate

    check_memory(f"reading {path.name} ({path.stat().st_size / 1e6:.1f} MB {fmt})", log_estimate(path, fmt),
                 max_memory)
    if system is not None:
        try:
            system = int(system)
        except (TypeError, ValueError):
            raise UsageError(f"system must be a MAVLink system id (1..255), got {system!r}") from None
    if fmt == "tlog":
        from quadfdd.logs.tlog import read_tlog as reader
    elif fmt == "ulog":
        from quadfdd.logs.ulog import read_ulog as reader
    else:
        from quadfdd.logs.dataflash import read_dataflash as reader
    options = {"system": system} if fmt == "tlog" else {}
    try:
        raw = reader(path, n_motors=n_motors, pwm_range=pwm_range, **options)
    except MemoryError:  # the estimate was too low for this machine: say so, not a traceback
        raise QuadfddError(f"{path.name}: ran out of memory while reading ({path.stat().st_size / 1e6:.1f} MB {fmt}, "
                           f"estimated {log_estimate(path, fmt) / 1e6:.0f} MB); free memory or read a shorter "
                           "log") from None
    if fmt == "tlog":
        return raw
    if system is not None:
        raw.notes.append(f"system={system} ignored: a {fmt} log holds one vehicle")
    return raw


def describe_raw(raw: RawLog) -> dict:
    """What a parsed log holds, for a log that cannot become a frame: JSON-able, with a ``text`` for people."""
    roles = {role: s.source for role, s in raw.streams.items()}
    missing = {role: " or ".join(raw.expected[role]) for role in (*REQUIRED_ROLES, "battery") if role not in roles}
    lines = [f"{raw.path_name} ({raw.format}): topics present: {', '.join(raw.present) or 'none'}",
             "read: " + (", ".join(f"{role}={src}" for role, src in roles.items()) or "nothing"),
             "missing: " + (", ".join(f"{ROLE_WORDS.get(role, role)} (needs {need})" for role, need in missing.items())
                            or "nothing")]
    lines += [f"note: {n}" for n in raw.notes]
    return {"source": raw.path_name, "format": raw.format, "topics_present": list(raw.present), "read": roles,
            "missing": missing, "notes": list(raw.notes), "format_info": raw.info, "text": "\n".join(printable(line) for line in lines)}


def detect_format(path: Path) -> str:
    """``"ulog"``, ``"dataflash"`` or ``"tlog"`` from the file's first bytes, else a QuadfddError."""
    with open(path, "rb") as fh:
        head = fh.read(16)
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    if head.startswith(DATAFLASH_MAGIC):
        return "dataflash"
    suffix = path.suffix.lower()
    if suffix == ".tlog" and len(head) > 8 and head[8] in MAVLINK_STX:
        return "tlog"
    if not head:
        raise QuadfddError(f"{path.name} is empty; give a PX4 .ulg, ArduPilot .bin or MAVLink .tlog log")
    expected = {".ulg": "PX4 ULog", ".bin": "ArduPilot DataFlash log",
                ".tlog": "MAVLink telemetry log"}.get(suffix)
    if expected:
        raise QuadfddError(
            f"{path.name} is not a valid {expected}: its first bytes are {head[:8].hex(' ')}; the file is "
            f"corrupt, truncated or of another kind"
        )
    model = "; a quadfdd model (a zip) is given with --model" if head.startswith(b"PK\x03\x04") else ""
    raise QuadfddError(
        f"{path.name} is not a recognised flight log (first bytes {head[:8].hex(' ')}); "
        f"give a PX4 .ulg, ArduPilot .bin or MAVLink .tlog file{model}"
    )


def _check_pwm_range(pwm_range) -> None:
    if pwm_range is None:
        return
    try:
        lo, hi = (float(v) for v in pwm_range)
    except (TypeError, ValueError):
        raise QuadfddError(f"pwm_range must be two numbers (min, max) in µs, got {pwm_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo):
        raise QuadfddError(f"pwm_range must satisfy min < max, got {pwm_range!r}")
