"""ArduPilot DataFlash (.bin) -> RawLog: the messages found and decoded by `quadfdd.logs.dataflash_frames`
(with numpy; pymavlink's DFReader is the reference the tests compare it with).

Messages read (``TimeUS`` is the clock; t = 0 at the first time-stamped message):

- ``ATT`` Roll, Pitch, Yaw (deg) -> phi, theta, psi (rad; psi and phi unwrapped); DesRoll, DesPitch,
  DesYaw -> setpoints; without ATT, the EKF's attitude ``XKF1`` (EKF3, core 0) or ``NKF1`` (EKF2,
  ArduCopter 3.4 and later) or the secondary ``AHR2``, with a note;
- ``RATE`` R, P, Y (deg/s, body rates) -> p, q, r (fallback ``IMU`` GyrX/Y/Z, rad/s);
- ``RCOU`` C1..C14 (PWM µs): motor m is the channel whose ``SERVOn_FUNCTION`` is 32 + m (else Cm),
  normalised over MOT_PWM_MIN..MOT_PWM_MAX, or RC3_MIN..RC3_MAX when those are 0 (ArduPilot's own
  rule), or `pwm_range` when given;
- ``BAT`` Volt (instance 0), or ``CURR`` Volt (ArduCopter 3.4 and earlier);
- ``ESC`` RPM per instance (instance i is motor i + 1), when logged;
- ``EV`` 10 ARMED / 11 DISARMED and ``ARM`` ArmState -> armed; ``EV`` 28 NOT_LANDED / 18 LAND_COMPLETE
  -> landed. The state before the first such event is taken as the opposite of that event's.

Fields are found by their FMT names, in the layout of every ArduCopter release since 3.4 (`FIELDS`): a
message whose format has no instance field (BAT of 3.5-3.6, IMU before 4.0) is instance 0.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.logs.conversions import RPM_TO_RAD_S, continuous_angle, pwm_to_unit
from quadfdd.logs.dataflash_frames import Frames, text, values
from quadfdd.logs.raw import RawLog, Stream, built, event_stream, rebase, seconds_since
from quadfdd.logs.timeline.repairs import repair
from quadfdd.logs.timeline.timebase import clock_note, damaged_stamp_note, increasing, time_outliers, unwrap_clocks
from quadfdd.vehicle.frames import ardupilot_vehicle

DEFAULT_PWM_RANGE = (1000.0, 2000.0)
#: RCn_MIN / RCn_MAX's own range (µs), and ArduPilot's arming check of the roll, pitch, throttle and yaw channels
#: (AP_Arming::rc_checks_copter_sub: "radio min too high" above 1300, "radio max too low" below 1700)
RC_RANGE, ARMING_RC = (800.0, 2200.0), (1300.0, 1700.0)
MOTOR_FUNCTION_BASE = 32  # SERVOn_FUNCTION 33 is Motor 1
EV_ARMED, EV_DISARMED, EV_LAND_COMPLETE, EV_NOT_LANDED = 10, 11, 18, 28
WANTED = ("ATT", "RATE", "RCOU", "BAT", "ESC", "IMU", "EV", "ARM", "PARM", "MSG")
#: read only when the message before them is absent (they are large): type -> the one it stands in for
FALLBACKS = {"IMU": "RATE", "XKF1": "ATT", "NKF1": "ATT", "AHR2": "ATT", "CURR": "BAT"}
#: messages sampled periodically: their time stamps are checked for damage (events are not periodic)
PERIODIC = ("ATT", "RATE", "RCOU", "BAT", "ESC", "IMU", "XKF1", "NKF1", "AHR2", "CURR")
#: the firmware is named in the first MSG messages of a log
FIRMWARE_LINES = 10
#: attitude sources, best first
ATTITUDE_SOURCES = ("ATT", "XKF1", "NKF1", "AHR2")

EXPECTED = {
    "attitude": list(ATTITUDE_SOURCES),
    "rates": ["RATE", "IMU"],
    "motors": ["RCOU"],
    "battery": ["BAT", "CURR"],
}


def read_dataflash(path: Path, *, n_motors: int | None, pwm_range=None) -> RawLog:
    """Parse an ArduPilot DataFlash log into canonical streams (see the module docstring); `n_motors`
    None reads the motors of the vehicle the log describes (`quadfdd.vehicle.frames.ardupilot_vehicle`)."""
    rows, counts, t0, cuts, (skipped, places) = _collect(path)
    field_types = rows.pop("_types")
    params, damaged = _params(rows.pop("PARM", []))
    texts = [str(m[0]) for m in rows.pop("MSG", [])]
    vehicle = ardupilot_vehicle(params, texts[:FIRMWARE_LINES], damaged)
    n_motors = n_motors or vehicle.motors_to_read
    present = sorted(k for k, v in counts.items() if v)
    if t0 is None:
        raise QuadfddError(
            f"{path.name}: the DataFlash log holds no time-stamped messages; the file is truncated or corrupt"
        )
    notes, repairs = [], []
    if damaged:  # a DataFlash PARM has no checksum
        notes.append(f"parameter(s) {', '.join(damaged)}: not a number (a damaged parameter), not used")
    for unread, name, note in cuts:  # n: the bytes not read
        notes.append(note)
        repairs.append(repair("format_change", name, None, None, unread, note))
    if skipped:
        notes.append(f"{skipped:,} byte(s) in {places:,} place(s) start no message (damaged or overwritten): "
                     "skipped, the reading resumed at the next message")
    _unwrap_clock(rows, t0, notes, repairs)
    for kind in PERIODIC:
        if _has(rows, kind):
            rows[kind] = _plausible_rows(kind, rows[kind], notes)
    lo, hi, range_source = _pwm_range(params, pwm_range)
    builders = {
        "attitude": lambda: _attitude(rows, t0, notes),
        "setpoint": lambda: _setpoint(rows.get("ATT"), t0),
        "rates": lambda: _rates(rows, t0, notes),
        "motors": lambda: _motors(rows.get("RCOU"), t0, params, n_motors, lo, hi, notes),
        "battery": lambda: _battery(rows, t0, notes, field_types),
        "esc": lambda: _esc(rows.get("ESC"), t0, n_motors),
        "armed": lambda: _armed(rows, t0),
        "landed": lambda: _events(rows.get("EV"), t0, "landed", {EV_LAND_COMPLETE: True, EV_NOT_LANDED: False}),
    }
    streams = {role: built(role, build, notes) for role, build in builders.items()}
    shift = rebase(streams, notes)
    if streams["motors"] is not None:
        notes.append(f"motor commands from RCOU PWM normalised over {lo:g}..{hi:g} us ({range_source})")
    info = {"pwm_range": [lo, hi], "pwm_range_source": range_source, "time_origin_us": int(t0 - shift * 1e6),
            **{key.lower(): params[key] for key in ("FRAME_CLASS", "FRAME_TYPE") if key in params}}
    return RawLog(path.name, "dataflash", {k: v for k, v in streams.items() if v is not None}, EXPECTED,
                  present, notes, info, repairs=repairs, vehicle=vehicle)


#: the names of the field that numbers a message's instance (the EKF core of XKF1), across layouts
INSTANCE = ("Instance", "Inst", "I", "C")
#: the fields read of each message, in FMT column names. A tuple lists the names one field had across
#: ArduCopter releases (3.4 to 4.x, AP_Logger/LogStructure.h): BAT's instance was ``Instance`` (4.0) then
#: ``Inst`` (4.4); a layout without an instance field (BAT 3.5-3.6, IMU before 4.0, XKF1 before its ``C``) logs each instance as a message of its own (BAT2, IMU2, XKF6), so the one read is instance
#: 0
FIELDS = {
    "ATT": ("TimeUS", "Roll", "Pitch", "Yaw", "DesRoll", "DesPitch", "DesYaw"),
    "RATE": ("TimeUS", "R", "P", "Y"),
    "IMU": ("TimeUS", "GyrX", "GyrY", "GyrZ", INSTANCE),
    "BAT": ("TimeUS", "Volt", INSTANCE),
    "CURR": ("TimeUS", "Volt"),
    "XKF1": ("TimeUS", "Roll", "Pitch", "Yaw", INSTANCE),
    "NKF1": ("TimeUS", "Roll", "Pitch", "Yaw"),
    "AHR2": ("TimeUS", "Roll", "Pitch", "Yaw"),
    "ESC": ("TimeUS", "RPM", INSTANCE),
    "EV": ("TimeUS", "Id"),
    "ARM": ("TimeUS", "ArmState"),
    "PARM": ("Name", "Value"),
    "MSG": ("Message",),
}
#: messages whose fields are text, kept as tuples
TEXT = ("PARM", "MSG")


def field_reader(kind: str, columns) -> list:
    """How to read each of `FIELDS[kind]` from a message whose format has `columns`: the name it has in
    this layout, or a constant (the instance of a layout without an instance field, NaN for a field the
    layout lacks)."""
    columns = set(columns)
    out = []
    for field in FIELDS[kind]:
        names = field if isinstance(field, tuple) else (field,)
        name = next((n for n in names if n in columns), None)
        out.append(name if name is not None else 0 if field is INSTANCE else np.nan)
    return out


def _collect(path: Path):
    """Rows of the wanted messages, message counts by type, the first TimeUS of the log, the notes of
    reading it (a format redefined mid-file ends the reading there) and the bytes skipped."""
    size = path.stat().st_size
    if size == 0:
        raise QuadfddError(f"{path.name}: the DataFlash log is empty")
    frames = Frames(np.fromfile(path, dtype=np.uint8))
    redefined = frames.redefined
    rows, counts, t0, skipped = _collect_frames(frames)
    cuts = []
    if redefined is not None:
        offset, name, old, new = redefined
        note = (f"the format of {name} is redefined at byte {offset:,} of {size:,} ({old!r} -> {new!r}): the log is "
                f"read up to there; the last {size - offset:,} bytes ({(size - offset) / size:.0%}) are not read (a "
                "log whose formats change mid-file is damaged or spliced; its later messages cannot be told apart)")
        cuts.append((size - offset, name, note))
    return rows, counts, t0, cuts, skipped


def _collect_frames(frames: Frames):
    """`_collect` of the messages `frames` found."""
    counts = frames.counts()
    t0 = frames.first_time_us()
    rows = _rows(frames, [k for k in WANTED if k not in FALLBACKS])
    # raw gyro, EKF attitude, old battery message: only as fallbacks, they are large or redundant
    for kind, instead in FALLBACKS.items():
        if counts.get(kind) and not _has(rows, instead) and kind not in rows:
            if instead == "ATT" and any(_has(rows, k) for k in ATTITUDE_SOURCES):
                continue
            rows.update(_rows(frames, [kind]))
    counts.pop("FMT", None)
    # the type letter of each field (CURR's Volt is centivolts in an int16 in ArduCopter 3.4)
    rows["_types"] = {f.name: dict(zip(f.columns, f.format)) for f in frames.formats.values()}
    return rows, counts, t0, frames.skipped


def _rows(frames: Frames, types):
    """The FIELDS of each message of `types`: a float array of shape (n, fields + 1) per type, its last
    column the byte offset where the message ends (the clock's order across types), or a list of tuples
    for PARM and MSG, whose fields are text. A type whose messages cannot be decoded is left out."""
    out = {}
    for kind in types:
        type_id = frames.type_id(kind)
        decoded = None if type_id is None else frames.table(type_id)
        if decoded is None or not len(decoded[0]):
            continue
        table, ends = decoded
        fmt = frames.formats[type_id]
        if kind in TEXT:
            out[kind] = list(zip(*(_text_or_numbers(fmt, table, f) for f in FIELDS[kind])))
            continue
        fields = (["TimeUS", *(f"C{c}" for c in range(1, 15))] if kind == "RCOU"
                  else field_reader(kind, fmt.columns))
        cols = [values(fmt, table, f) if isinstance(f, str) and fmt.field(f) is not None
                else np.full(len(table), f if not isinstance(f, str) else np.nan, dtype=float) for f in fields]
        out[kind] = np.column_stack([*cols, ends.astype(float)])
    return out


def _text_or_numbers(fmt, table, field) -> list:
    """A field of text messages (PARM, MSG): text as str, numbers as float, NaN where the layout lacks it."""
    i = fmt.field(field)
    if i is None:
        return [np.nan] * len(table)
    if fmt.format[i] in "nNZ":
        return [text(v) for v in table[f"f{i}"].tolist()]
    return values(fmt, table, field).tolist()


def _has(rows: dict, kind: str) -> bool:
    """Whether `rows` holds messages of `kind`."""
    return rows.get(kind) is not None and len(rows[kind]) > 0


def _params(rows) -> tuple[dict, list[str]]:
    """PARM name -> value, leaving out damaged entries (a non-finite value, a name that is not text); and the
    names whose every value is not a finite number (a damaged parameter: named, not used)."""
    params, damaged = {}, set()
    for name, value in rows:
        if not isinstance(name, (bytes, str)):
            continue
        name = name.decode(errors="replace") if isinstance(name, bytes) else name
        try:
            value = float(value)
        except (TypeError, ValueError):
            value = np.nan
        if np.isfinite(value):
            params[name] = value
        else:
            damaged.add(name)
    return params, sorted(damaged - set(params))


def _stamps(rows) -> np.ndarray:
    """TimeUS of a message type's rows (s ×1e6, NaN where a damaged row has no number)."""
    return np.asarray(rows, dtype=float)[:, 0]


def _unwrap_clock(rows, t0, notes, repairs):
    """Undo TimeUS resets and wraps (`quadfdd.logs.timeline.timebase.unwrap_clocks`) in every time-stamped
    message type, in place, with a note and a repair for each."""
    kinds = [k for k in rows if k != "PARM" and _has(rows, k)]
    stamps = {k: _stamps(rows[k]) * 1e-6 for k in kinds}
    fixed, events = unwrap_clocks(stamps, {k: k in PERIODIC for k in kinds},
                                  {k: np.asarray(rows[k], dtype=float)[:, -1] for k in kinds})
    for kind, name, _, before, after, shift in events:
        origin = t0 * 1e-6
        note = clock_note(kind, name, before, after, shift, origin)
        notes.append(note)
        repairs.append(repair(kind, name, before - origin, after + shift - origin, 1, note))
    for k in kinds:
        if fixed[k] is not stamps[k]:
            rows[k] = np.array(rows[k], dtype=float)
            rows[k][:, 0] = fixed[k] * 1e6


def _plausible_rows(kind, rows, notes):
    """`rows` of one message type without those whose TimeUS is damaged (see `quadfdd.logs.timeline.timebase`),
    ATT's angles out of the range ArduPilot writes them in set aside (`_att_out_of_range`)."""
    damaged = time_outliers(_stamps(rows))  # in file order; `_table` sorts what is left
    if damaged.any():
        notes.append(damaged_stamp_note(kind, int(damaged.sum())))
        rows = rows[~damaged]
    return _att_out_of_range(rows, notes) if kind == "ATT" else rows


def _att_out_of_range(rows, notes):
    """ATT rows with a roll (or its setpoint) beyond ±180° or a heading (or its setpoint) outside 0..360°, the
    ranges ArduPilot writes (wrap_180_cd, wrap_360_cd), hold a damaged byte (a DataFlash message has no
    checksum): their angles are set aside as NaN (the message damaged whole), the rows marked repaired."""
    arr = np.array(rows, dtype=float)
    if arr.ndim != 2 or arr.shape[1] < 7:
        return rows
    roll, yaw = arr[:, [1, 4]], arr[:, [3, 6]]  # Roll, DesRoll; Yaw, DesYaw (FIELDS["ATT"])
    with np.errstate(invalid="ignore"):
        bad = (np.abs(roll) > 180.0).any(axis=1) | ((yaw < 0.0) | (yaw > 360.0)).any(axis=1)
    if not bad.any():
        return rows
    arr[bad, 1:] = np.nan
    notes.append(f"ATT: {int(bad.sum())} message(s) with a roll beyond ±180° or a heading outside 0..360° (no "
                 "ArduPilot log writes one: a damaged byte) set aside as damaged and bridged as missing samples")
    return arr


def _table(rows, t0):
    """(t, columns, moved) of rows whose first entry is TimeUS, sorted in time; `moved` marks the
    samples that came earlier in time than one written before them (the sorting moved them)."""
    arr = np.asarray(rows, dtype=float)
    t = seconds_since(arr[:, 0], t0, 1e-6)
    order = np.argsort(t, kind="stable")
    keep = order[increasing(t[order])]
    late = np.zeros(t.size, dtype=bool)
    late[1:] = t[1:] < np.maximum.accumulate(t)[:-1]
    return t[keep], arr[keep, 1:], late[keep]


def _reordered(kind: str, moved: np.ndarray, notes: list):
    """`moved` as a Stream's suspect samples (None when none moved); `build_flight_log` notes them as a
    ``reordered`` repair."""
    return moved if moved.any() else None


def _attitude(rows, t0, notes):
    kind = next((k for k in ATTITUDE_SOURCES if _has(rows, k)), None)
    if kind is None:
        return None
    picked = rows[kind]
    if kind == "XKF1":
        picked = picked[picked[:, 4] == 0]  # core 0
        if not len(picked):
            return None
    t, a, moved = _table(picked, t0)
    rad = np.radians(a)
    if kind != "ATT":
        what = {"XKF1": "the EKF3 estimate (core 0)", "NKF1": "the EKF2 estimate", "AHR2": "the secondary AHRS"}
        notes.append(f"attitude from {kind}, {what[kind]}: ATT is not logged (no attitude setpoints)")
    return Stream(kind, t, {"phi": continuous_angle(rad[:, 0]), "theta": rad[:, 1],
                            "psi": continuous_angle(rad[:, 2])}, suspect=_reordered(kind, moved, notes))


def _setpoint(rows, t0):
    if rows is None or not len(rows):
        return None
    t, a, moved = _table(rows, t0)
    rad = np.radians(a)
    return Stream("ATT", t, {"phi_ref": continuous_angle(rad[:, 3]), "theta_ref": rad[:, 4],
                             "psi_ref": continuous_angle(rad[:, 5])})


def _rates(rows, t0, notes):
    if _has(rows, "RATE"):
        t, a, moved = _table(rows["RATE"], t0)
        rad = np.radians(a)
        return Stream("RATE", t, {"p": rad[:, 0], "q": rad[:, 1], "r": rad[:, 2]},
                      suspect=_reordered("RATE", moved, notes))
    imu = rows["IMU"][rows["IMU"][:, 4] == 0] if _has(rows, "IMU") else []  # instance 0
    if not len(imu):
        return None
    notes.append("body rates from IMU (raw gyro): RATE is not logged")
    t, a, moved = _table(imu, t0)
    return Stream("IMU", t, {"p": a[:, 0], "q": a[:, 1], "r": a[:, 2]},
                  suspect=_reordered("IMU", moved, notes))


def _pwm_range(params, pwm_range):
    if pwm_range is not None:
        return float(pwm_range[0]), float(pwm_range[1]), "given"
    lo, hi = params.get("MOT_PWM_MIN", 0.0), params.get("MOT_PWM_MAX", 0.0)
    if lo > 0 and hi > lo:
        return lo, hi, "MOT_PWM_MIN/MAX"
    lo, hi = params.get("RC3_MIN", 0.0), params.get("RC3_MAX", 0.0)
    if RC_RANGE[0] <= lo <= ARMING_RC[0] and ARMING_RC[1] <= hi <= RC_RANGE[1]:
        return lo, hi, "RC3_MIN/MAX (MOT_PWM_MIN/MAX are 0)"
    if lo > 0 or hi > 0:  # a range no vehicle armed with: a damaged parameter (a DataFlash log has no checksum)
        return DEFAULT_PWM_RANGE[0], DEFAULT_PWM_RANGE[1], (
            f"default: RC3_MIN/MAX {lo:g}..{hi:g} us fails ArduPilot's RC arming check (RCn_MIN at most "
            f"{ARMING_RC[0]:g}, RCn_MAX at least {ARMING_RC[1]:g}, both within {RC_RANGE[0]:g}..{RC_RANGE[1]:g}): a "
            "damaged parameter")
    return DEFAULT_PWM_RANGE[0], DEFAULT_PWM_RANGE[1], "default"


def _motor_channels(params, n_motors):
    """1-based RCOU channel of each motor, from SERVOn_FUNCTION when all motors are assigned, else m."""
    by_motor = {}
    for key, value in params.items():
        if key.startswith("SERVO") and key.endswith("_FUNCTION") and key[5:-9].isdigit():
            motor = int(value) - MOTOR_FUNCTION_BASE
            if 1 <= motor <= n_motors:
                by_motor.setdefault(motor, int(key[5:-9]))
    if len(by_motor) == n_motors:
        return [by_motor[m] for m in range(1, n_motors + 1)]
    return list(range(1, n_motors + 1))


def _motors(rows, t0, params, n_motors, lo, hi, notes):
    if rows is None or not len(rows):
        return None
    channels = _motor_channels(params, n_motors)
    if max(channels) > 14:
        raise QuadfddError(f"RCOU logs 14 channels but motor outputs are mapped to channel {max(channels)}")
    t, a, moved = _table(rows, t0)
    # a channel the format record does not name is NaN (`_rows`): no motor command is made up for it
    unlogged = [(m + 1, c) for m, c in enumerate(channels) if not np.isfinite(a[:, c - 1]).any()]
    if unlogged:
        which = ", ".join(f"C{c} (motor {m})" for m, c in unlogged)
        raise ValueError(f"RCOU logs no {which}: its format record names no such field (a damaged byte, or a log "
                         "of fewer channels than the motors are mapped to)")  # the role absent, with a note (`built`)
    return Stream("RCOU", t, {f"u{m + 1}": pwm_to_unit(a[:, c - 1], lo, hi) for m, c in enumerate(channels)},
                  suspect=_reordered("RCOU", moved, notes))


#: DataFlash type letters of plain integers (no multiplier)
INTEGER_TYPES = "bBhHiIqQ"


def _battery(rows, t0, notes, field_types):
    kind = "BAT"
    picked = rows["BAT"][rows["BAT"][:, 2] == 0] if _has(rows, "BAT") else []  # instance 0
    scale = 1.0
    if not len(picked) and _has(rows, "CURR"):
        kind, picked = "CURR", rows["CURR"]
        centi = field_types.get("CURR", {}).get("Volt", "f") in INTEGER_TYPES
        scale = 0.01 if centi else 1.0
        notes.append("battery voltage from CURR (ArduCopter 3.4 and earlier): BAT is not logged"
                     + ("; its Volt is an integer of centivolts" if centi else ""))
    if not len(picked):
        return None
    t, a, moved = _table(picked, t0)
    volts = a[:, 0] * scale
    volts[volts <= 0.5] = np.nan
    return Stream(kind, t, {"battery_v": volts}, suspect=_reordered(kind, moved, notes))


def _esc(rows, t0, n_motors):
    if rows is None or not len(rows):
        return None
    by_instance = defaultdict(list)
    for r in rows:
        by_instance[int(r[2])].append(r[:2])
    if not all(i in by_instance for i in range(n_motors)):
        return None
    # ESC instances report at their own times: put them on the clock of instance 0
    t_ref, _, _ = _table(by_instance[0], t0)
    omega = {}
    for i in range(n_motors):
        t, a, moved = _table(by_instance[i], t0)
        omega[f"Omega{i + 1}"] = np.interp(t_ref, t, np.abs(a[:, 0]) * RPM_TO_RAD_S)
    return Stream("ESC", t_ref, omega)


def _armed(rows, t0):
    times, states = [], []
    for r in rows.get("EV", ()):
        if r[1] in (EV_ARMED, EV_DISARMED):
            times.append(r[0])
            states.append(r[1] == EV_ARMED)
    for r in rows.get("ARM", ()):
        times.append(r[0])
        states.append(bool(r[1]))
    if not times:
        return None
    source = "EV/ARM" if _has(rows, "ARM") else "EV"
    return event_stream(source, "armed", seconds_since(times, t0, 1e-6), states)


def _events(rows, t0, name, meaning):
    picked = [(r[0], meaning[int(r[1])]) for r in (rows if rows is not None else ()) if np.isfinite(r[1])
              and int(r[1]) in meaning]
    if not picked:
        return None
    times, states = zip(*picked)
    return event_stream("EV", name, seconds_since(times, t0, 1e-6), states)
