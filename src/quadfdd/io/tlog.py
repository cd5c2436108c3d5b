"""MAVLink telemetry log (.tlog) -> RawLog, with the same message decoding as the live stream.

A .tlog is what a ground station records: each MAVLink packet preceded by its arrival time (µs since
1970, big-endian). The clock is that arrival time, t = 0 at the first packet. The messages used are
those of `quadfdd.io.mavlink_stream`.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from quadfdd.errors import QuadfddError, require
from quadfdd.io.conversions import continuous_angle
from quadfdd.io.mavlink_stream import MESSAGES, check_motor_count, decode
from quadfdd.io.quiet import silenced_output
from quadfdd.io.rawlog import RawLog, Stream, rebase
from quadfdd.io.timeline.timebase import damaged_stamp_note, last_state_per_time, plausible_order

EXPECTED = {
    "attitude": ["ATTITUDE"],
    "rates": ["ATTITUDE"],
    "motors": ["SERVO_OUTPUT_RAW"],
    "battery": ["SYS_STATUS", "BATTERY_STATUS"],
}
_SOURCES = {"attitude": "ATTITUDE", "rates": "ATTITUDE", "motors": "SERVO_OUTPUT_RAW",
            "battery": "SYS_STATUS/BATTERY_STATUS", "armed": "HEARTBEAT", "landed": "EXTENDED_SYS_STATE",
            "esc": "ESC_TELEMETRY_1_TO_4", "setpoint": "ATTITUDE_TARGET"}


def read_tlog(path: Path, *, n_motors: int, pwm_range=None) -> RawLog:
    """Parse a MAVLink telemetry log into canonical streams."""
    mavutil = require("pymavlink.mavutil", "logs")
    check_motor_count(n_motors)
    samples, counts, t0 = defaultdict(list), defaultdict(int), None
    try:
        with silenced_output():
            conn = mavutil.mavlink_connection(str(path), notimestamps=False)
            try:
                while True:
                    msg = conn.recv_match(type=MESSAGES + ["BAD_DATA"])
                    if msg is None:
                        break
                    counts[msg.get_type()] += 1
                    if t0 is None:
                        t0 = msg._timestamp
                    for role, values in decode(msg, n_motors=n_motors, pwm_range=pwm_range).items():
                        samples[role].append((msg._timestamp - t0, values))
            finally:
                conn.close()
    except Exception as exc:  # pymavlink raises assorted errors on damaged files
        raise QuadfddError(f"{path.name}: cannot be parsed as a MAVLink telemetry log ({exc})") from None
    bad = counts.pop("BAD_DATA", 0)
    if not counts:
        raise QuadfddError(f"{path.name}: no MAVLink message found; the file is not a .tlog or is corrupt")
    notes = [f"{bad} unreadable MAVLink packets skipped"] if bad else []
    streams = {role: _stream(role, rows, notes) for role, rows in samples.items()}
    streams = {role: s for role, s in streams.items() if len(s)}
    rebase(streams, notes)
    lo, hi = pwm_range or (1000.0, 2000.0)
    notes.append(f"motor commands from SERVO_OUTPUT_RAW PWM normalised over {lo:g}..{hi:g} us")
    return RawLog(path.name, "tlog", streams, EXPECTED, sorted(counts), notes, {"pwm_range": [lo, hi]})


def _stream(role: str, rows: list, notes: list) -> Stream:
    t = np.array([r[0] for r in rows], dtype=float)
    names = list(rows[0][1])
    values = {k: np.array([r[1][k] for r in rows]) for k in names}
    if role in ("armed", "landed"):
        t, idx = last_state_per_time(t)
        values = {k: v[idx].astype(bool) for k, v in values.items()}
        return Stream(_SOURCES[role], t, values, discrete=True,
                      initial={k: bool(v[0]) for k, v in values.items()})
    idx, damaged = plausible_order(t)
    if damaged and role != "rates":  # rates come with the attitude, from the same stamps
        notes.append(damaged_stamp_note(_SOURCES[role], damaged))
    values = {k: v[idx].astype(float) for k, v in values.items()}
    for k in ("psi", "phi", "psi_ref", "phi_ref"):
        if k in values:
            values[k] = continuous_angle(values[k])
    return Stream(_SOURCES[role], t[idx], values)
