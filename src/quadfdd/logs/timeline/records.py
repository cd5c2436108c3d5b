"""Arming and landing records the motors contradict: damaged events, not the vehicle's state.

A DataFlash EV or a ULog state message has no checksum: one byte turned AUTO_ARMED into DISARMED at take-off,
and the whole flight read as disarmed (``log`` said it has no airborne sample); one byte turned NOT_LANDED
into LAND_COMPLETE, and the flight read as landed (``log`` then blamed another vehicle for the hover thrust it
never saw). The motors say what the vehicle does:

- a disarmed vehicle's motors stop within one output period: a disarmed stretch in which a motor still runs
  `DISARM_STOP_S` after it began is damaged, and armed is taken from the motor commands there;
- a landed vehicle does not hold flying thrust: the land detectors (ArduPilot's, PX4's) leave landed within
  a second of the thrust rising to lift off, so a landed stretch whose mean command stays at
  `FLYING_SHARE` or more of the flight's high thrust for `LANDED_FLYING_S` or longer is damaged, and landed is
  taken there as a mean command below that level.

A stretch the log starts in is kept as it is when the record says so from the start (before arming or take-off
the motors may run: a motor test, a log that starts so); when the record begins later, the state before its
first event is an inference (the opposite of that event's), and is held to the motors too, when they run for
`INFERRED_RUNNING_S` or longer there (a log that starts a moment before its ARMED event stays as it is): one
byte turned a landing's LAND event into ARMED, and the whole flight before it read as disarmed. Each returns the corrected flag
and a note, or None when nothing is contradicted.
"""

from __future__ import annotations

import numpy as np

#: a disarmed vehicle's motors stop within one output period: a motor still running this long (s) after the
#: arming record says disarmed contradicts the record
DISARM_STOP_S = 0.5
#: before an arming record's first event (an inferred state), the motors must run this long (s) to contradict it
INFERRED_RUNNING_S = 3.0
#: the share of the flight's high thrust (the 90th percentile of the armed mean command) a landed vehicle never
#: holds: every shared log's landed stretches stay at or below 0.52 of it (RflyMAD's idle), ArduPilot's at 0.37
FLYING_SHARE = 0.8
#: flying thrust held this long (s) while recorded landed contradicts the record (a land detector leaves landed
#: within about a second of lift-off)
LANDED_FLYING_S = 3.0


def _stretches(flag: np.ndarray, t: np.ndarray, recorded_from: float):
    """(first, past the last) row of each run of True in `flag`, but the one that starts the log when the record
    says so from its start (its first event at `recorded_from`, s, within `DISARM_STOP_S` of the first row)."""
    edges = np.diff(np.r_[0, flag.astype(np.int8), 0])
    inferred_start = recorded_from > t[0] + DISARM_STOP_S
    return [(a, b) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)) if a > 0 or inferred_start]


def _spans(spans) -> str:
    return ", ".join(f"{x:.2f}..{y:.2f} s" for x, y in spans[:3]) + (f" and {len(spans) - 3} more"
                                                                     if len(spans) > 3 else "")


def disarmed_while_running(armed: np.ndarray, running: np.ndarray, t: np.ndarray, source: str,
                           threshold: float, recorded_from: float = -np.inf):
    """(`armed` with every disarmed stretch in which a motor still runs `DISARM_STOP_S` after its start taken from
    the motor commands `running` (some command above `threshold`), the note or None; the record's first event at
    `recorded_from` (s); module docstring)."""
    out, spans = armed.copy(), []
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    for a, b in _stretches(~armed, t, recorded_from):  # rows a..b-1 disarmed
        late = running[a:b] & (t[a:b] >= t[a] + DISARM_STOP_S)
        if late.any() and (a > 0 or late.sum() * dt >= INFERRED_RUNNING_S):
            out[a:b] = running[a:b]
            spans.append((float(t[a]), float(t[b - 1])))
    if not spans:
        return out, None
    return out, (f"{source}: the vehicle is recorded disarmed ({_spans(spans)}) while its motors run (a command "
                 f"above {threshold:g} more than {DISARM_STOP_S:g} s after it says so): a disarmed vehicle's motors "
                 "stop, so the arming record is damaged there; armed is taken from the motor commands in those "
                 "stretches")


def landed_while_flying(landed: np.ndarray, command: np.ndarray, armed: np.ndarray, t: np.ndarray, source: str,
                        recorded_from: float = -np.inf):
    """(`landed` with every landed stretch whose mean motor command `command` holds `FLYING_SHARE` of the flight's
    high thrust for `LANDED_FLYING_S` taken as the command below that level, the note or None; the record's first
    event at `recorded_from` (s); module docstring)."""
    flying_rows = armed & np.isfinite(command)
    if not flying_rows.any() or t.size < 2:
        return landed, None
    level = FLYING_SHARE * float(np.quantile(command[flying_rows], 0.9))
    dt = float(np.median(np.diff(t)))
    out, spans = landed.copy(), []
    for a, b in _stretches(landed, t, recorded_from):  # rows a..b-1 landed
        high = np.nan_to_num(command[a:b], nan=0.0) >= level
        if high.sum() * dt >= LANDED_FLYING_S:
            out[a:b] = ~high
            spans.append((float(t[a]), float(t[b - 1])))
    if not spans:
        return out, None
    return out, (f"{source}: the vehicle is recorded landed ({_spans(spans)}) while its motors hold flying thrust "
                 f"(a mean command of {level:.2f} or more, {FLYING_SHARE:g} of the flight's high thrust, for "
                 f"{LANDED_FLYING_S:g} s or longer): no land detector stays landed so, so the landing record is damaged "
                 "there; landed is taken as the mean command below that level in those stretches")
