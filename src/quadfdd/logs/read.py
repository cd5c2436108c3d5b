"""Real flight logs -> one uniformly sampled frame in the dataset's canonical columns.

`read_log` reads a PX4 ULog (.ulg, through pyulog), an ArduPilot DataFlash log (.bin, through
pymavlink's DFReader) or a MAVLink telemetry log (.tlog); the format is recognised from the file's
first bytes (the suffix only names what was expected). Install the readers with
``pip install 'quadfdd[logs]'``.

The frame
---------
One row per instant of a uniform time base covering the span where attitude, rates and motor
outputs all exist (no extrapolation). Default rate: the attitude estimate's own median rate, rounded
to 1 Hz and capped at 250 Hz, so no attitude sample is invented; `rate_hz` overrides it. Continuous
signals are interpolated linearly, states (armed, landed, fault mode) take the previous value.

=====================  ===================================================================
column                 meaning
=====================  ===================================================================
t                      s since the log start (first time stamp of the file)
psi, theta, phi        yaw, pitch, roll (rad): ZYX Euler angles of the attitude estimate;
                       psi and phi are unwrapped (continuous through ±180°)
r, q, p                body angular rates (rad/s) about the body z, y, x axes, as the gyro
                       measures them: not the Euler-angle rates psi_dot, theta_dot, phi_dot (they
                       coincide only at level attitude), which a log does not carry
V1..Vn                 motor "voltage" = normalised command in [0, 1] × battery voltage (V)
Omega1..Omegan         rotor speed (rad/s): ESC rpm when logged, else estimated from V by the
                       first-order `MotorLag` (listed in ``meta["estimated"]``)
psi_ref, theta_ref,    attitude setpoint (rad), when logged
phi_ref
battery_v              battery voltage (V)
armed                  bool; from the arming topic / events, else inferred from the commands
landed                 bool, when the log has a land detector
repaired               bool: some monitored value (angles, rates, setpoints, motor commands,
                       battery, rotor speeds) was not measured near that time (bridged across a
                       gap, held across NaN, filled after CRC failures, reordered); what and where
                       in ``meta["repairs"]`` (`quadfdd.logs.timeline.repairs`)
fault, fault_kind,     labels, when the log carries them (RflyMAD ``rfly_ctrl_lxl``): ``fault`` is
fault_components,      "healthy" before the onset; ``fault_onset`` (s) is the same in every row
fault_severity,        (NaN if the fault never starts); severity = share of effectiveness lost
fault_onset
=====================  ===================================================================
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.logs.conversions import nearest_turn
from quadfdd.logs.flight_log import FlightLog
from quadfdd.logs.formats import read_raw
from quadfdd.logs.raw import REQUIRED_ROLES, RawLog, Stream
from quadfdd.logs.timeline.attitude_steps import set_aside_damaged
from quadfdd.logs.timeline.records import disarmed_while_running, landed_while_flying
from quadfdd.logs.timeline.repairs import merge_repairs, repair, set_aside_unphysical, stream_repairs
from quadfdd.logs.timeline.timebase import native_rate, resample_linear, resample_previous, uniform_grid
from quadfdd.vehicle.airframe import Airframe, airframe_preset, quad_x
from quadfdd.vehicle.motor import MotorLag

MAX_DEFAULT_RATE_HZ = 250.0
#: a command above this (normalised) counts as "motors running" when the log has no arming record
ARMED_COMMAND_THRESHOLD = 0.02
FAULT_LABEL_MOTOR_LOE = "motor_loe"


def read_log(path, *, rate_hz=None, airframe=None, pwm_range=None, motor_model=None,
             battery_voltage=None, system=None, max_memory=None) -> FlightLog:
    """Read a PX4 ULog, ArduPilot DataFlash or MAVLink telemetry log onto one time base.

    Parameters
    ----------
    path : str or Path
    rate_hz : float, optional
        Rate of the time base (Hz); default the attitude topic's own rate (see the module docstring).
    airframe : Airframe or str, optional
        The vehicle (or a preset name); default (or ``"auto"``) the one the log describes
        (ArduPilot's FRAME_CLASS / FRAME_TYPE, PX4's MAV_TYPE and rotor geometry, a tlog's HEARTBEAT:
        `quadfdd.vehicle.frames`), ``quad_x()`` when it names none. A log of a vehicle that is not a
        multirotor (helicopter, plane, VTOL, rover...) is refused by name, and so is an airframe
        whose motor count is not the log's.
    pwm_range : (float, float), optional
        PWM pulse widths (µs) that mean command 0 and 1. Default: ArduPilot's MOT_PWM_MIN/MAX (or
        RC3_MIN/MAX) from the log; 1000..2000 µs for PX4 and MAVLink.
    motor_model : MotorLag, optional
        Used to estimate rotor speeds when the log has no ESC rpm; default ``MotorLag()``.
    battery_voltage : float, optional
        Battery voltage (V) to assume when the log has none (``battery_v`` is then listed as estimated).
    system : int, optional
        MAVLink system id of the vehicle to read from a telemetry log that holds several (a ULog or
        DataFlash log holds one vehicle: ignored there, with a note).
    max_memory : int or str, optional
        Memory limit (bytes, or "8G"); a log whose estimated reading peak exceeds it is refused before
        reading (default ``$QUADFDD_MEMORY_LIMIT`` or 4 GB, see `quadfdd.core.memory`).

    Returns
    -------
    FlightLog

    Raises
    ------
    QuadfddError
        Missing file, unknown format, corrupt or truncated log, a needed topic missing (named), no
        overlap between attitude, rates and motor outputs.
    """
    airframe = _airframe(airframe)
    raw = read_raw(path, n_motors=None if airframe is None else airframe.n_motors, pwm_range=pwm_range,
                   system=system, max_memory=max_memory)
    return build_flight_log(raw, rate_hz=rate_hz, airframe=airframe, motor_model=motor_model,
                            battery_voltage=battery_voltage)


def build_flight_log(raw: RawLog, *, rate_hz=None, airframe=None, motor_model=None,
                     battery_voltage=None) -> FlightLog:
    """Resample a parsed log onto one time base and map it to the canonical columns."""
    airframe, vehicle_notes = vehicle_airframe(raw, _airframe(airframe))
    n = airframe.n_motors
    required = {role: raw.require(role) for role in REQUIRED_ROLES}
    _check_motor_outputs(raw, required["motors"], airframe)
    vehicle_notes += [note for s in raw.streams.values() if (note := set_aside_unphysical(s)) is not None]
    vehicle_notes += set_aside_damaged(required["attitude"], required["rates"], raw.streams.get("setpoint"))
    if "battery" not in raw.streams and battery_voltage is None:
        raw.require("battery", hint=", or give --battery-voltage (battery_voltage=) to assume one")
    rate = _rate(rate_hz, required["attitude"])
    t = _time_base(raw, required, rate)
    notes, estimated = list(raw.notes) + vehicle_notes, []
    repaired, repairs = _repairs(raw, required, t)
    notes += [r["note"] for r in repairs if r["note"] not in notes]

    cols = {schema.TIME: t, **_continuous(required["attitude"], t), **_continuous(required["rates"], t)}
    cols[schema.BATTERY_V], assumed = _battery(raw, t, battery_voltage)
    if assumed:
        estimated.append(schema.BATTERY_V)
        notes.append(f"battery voltage assumed constant at {float(battery_voltage):g} V")
    commands = _continuous(required["motors"], t)
    volts = np.column_stack([commands[f"u{i}"] for i in range(1, n + 1)]) * cols[schema.BATTERY_V][:, None]
    cols.update(zip(schema.voltages(n), volts.T))

    model = motor_model or MotorLag()
    esc = raw.streams.get("esc")
    if esc is not None:
        cols.update(_continuous(esc, t))
    else:
        cols.update(zip(schema.rotor_speeds(n), model.simulate(volts, 1.0 / rate).T))
        estimated += schema.rotor_speeds(n)
    if "setpoint" in raw.streams:
        cols.update(_setpoints(raw.streams["setpoint"], t, cols))
    cols[schema.ARMED], armed_source, armed_note = _armed(raw, t, volts / cols[schema.BATTERY_V][:, None])
    if armed_source.startswith("inferred"):
        notes.append(f"no arming record; armed {armed_source}")
    if armed_note:
        notes.append(armed_note)
    if "landed" in raw.streams:
        mean_command = (volts / cols[schema.BATTERY_V][:, None]).mean(axis=1)
        cols[schema.LANDED], landed_note = landed_while_flying(
            np.asarray(_discrete(raw.streams["landed"], t)["landed"], dtype=bool), mean_command,
            np.asarray(cols[schema.ARMED], dtype=bool), t, raw.streams["landed"].source,
            float(raw.streams["landed"].t[0]))
        if landed_note:
            notes.append(landed_note)
    fault_meta = None
    if "fault" in raw.streams:
        label_cols, fault_meta = _labels(raw.streams["fault"], t, n)
        cols.update(label_cols)
    cols[schema.REPAIRED] = repaired

    frame = pd.DataFrame({c: cols[c] for c in _column_order(n) if c in cols})
    _check_finite(frame, raw.path_name)
    meta = {
        "source": raw.path_name,
        "format": raw.format,
        "rate_hz": float(rate),
        "n_samples": int(len(t)),
        "start_s": float(t[0]),
        "stop_s": float(t[-1]),
        "duration_s": float(t[-1] - t[0]),
        "n_motors": int(n),
        "airframe": airframe.name,
        "vehicle": {"kind": raw.vehicle.kind, "evidence": raw.vehicle.evidence,
                    "airframe": None if raw.vehicle.airframe is None else raw.vehicle.airframe.name},
        "topics_used": {role: s.source for role, s in {**required, **raw.streams}.items()},
        "topics_present": list(raw.present),
        "estimated": estimated,
        "esc_rpm": esc is not None,
        "motor_model": None if esc is not None else model.to_dict(),
        "armed_source": armed_source,
        "fault_onset": None if fault_meta is None else fault_meta["onset_s"],
        "fault": fault_meta,
        "notes": notes,
        "format_info": raw.info,
        "repairs": repairs,
        "n_repaired": int(repaired.sum()),
        "repaired_share": float(repaired.mean()) if repaired.size else 0.0,
    }
    return FlightLog(frame, meta, airframe)


def _finite_span(stream: Stream) -> tuple[float, float]:
    """(first, last) time of the samples of `stream` whose values are all finite; (nan, nan) for none."""
    ok = np.ones(len(stream), dtype=bool)
    for v in stream.values.values():
        ok &= np.isfinite(np.asarray(v, dtype=float))
    if not ok.any():
        return float("nan"), float("nan")
    idx = np.flatnonzero(ok)
    return float(stream.t[idx[0]]), float(stream.t[idx[-1]])


def _time_base(raw: RawLog, required: dict, rate: float) -> np.ndarray:
    """The uniform grid over the span where every required stream has finite samples."""
    spans = {role: _finite_span(s) for role, s in required.items()}
    for role, (a, _) in spans.items():
        if not np.isfinite(a):
            raise QuadfddError(f"{raw.path_name}: no valid samples for the {role} ({required[role].source}): every "
                               "value is NaN or infinite; the log's values are missing or corrupt")
    start = max(a for a, _ in spans.values())
    stop = min(b for _, b in spans.values())
    if stop - start < 2.0 / rate:
        why = [n for n in raw.notes if any(n.startswith(f"{s.source}:") for s in required.values())]
        why += [r["note"] for r in raw.repairs if r["kind"] == "crc"]
        raise QuadfddError(f"{raw.path_name}: attitude, rates and motor outputs do not overlap in time "
                           f"({_spans_text(required, spans)})" + "".join(f"; {n}" for n in why))
    try:
        return uniform_grid(start, stop, rate)
    except QuadfddError as exc:
        raise QuadfddError(f"{raw.path_name}: {exc}") from None


def _spans_text(required: dict, spans: dict) -> str:
    """"vehicle_attitude 0.00..70.00 s, ..." for the overlap message; a stream whose finite samples
    cover less than its stamps says so, and one whose stamps go back says that too."""
    out = []
    for role, stream in required.items():
        a, b = spans[role]
        text = f"{stream.source} {a:.2f}..{b:.2f} s"
        if (a, b) != (float(stream.t[0]), float(stream.t[-1])):
            text += f" of finite values (stamped {stream.t[0]:.2f}..{stream.t[-1]:.2f} s)"
        out.append(text)
    return ", ".join(dict.fromkeys(out))


#: the roles whose values are monitored: a row where one of them was not measured is repaired
MONITORED_ROLES = ("attitude", "rates", "motors", "battery", "setpoint", "esc")


def _repairs(raw: RawLog, required: dict, t: np.ndarray) -> tuple[np.ndarray, list[dict]]:
    """(the ``repaired`` column, the repairs: the reader's and the time base's) of the frame on `t`."""
    repaired = np.zeros(t.size, dtype=bool)
    found = list(raw.repairs)
    for role in MONITORED_ROLES:
        stream = required.get(role) or raw.streams.get(role)
        if stream is None or stream.discrete or not len(stream):
            continue
        mask, more = stream_repairs(stream.source, stream.t, stream.values, t, received_share=raw.received_share,
                                    suspect=stream.suspect, ends=role not in required)
        repaired |= mask
        found += more
        if role in required:
            a, b = _finite_span(stream)
            step = float(t[1] - t[0]) if t.size > 1 else 0.0
            if b < float(stream.t[-1]) and t[-1] >= b - step:  # this stream's NaN tail ends the frame
                found.append(_ended(stream, b, "ends"))
            if a > float(stream.t[0]) and t[0] <= a + 1e-9:
                found.append(_ended(stream, a, "starts"))
    return repaired, merge_repairs(found)


def _ended(stream: Stream, at: float, how: str) -> dict:
    """The note of a frame cut short by a stream whose values turn NaN before its last stamp (or after its first)."""
    where = "after" if how == "ends" else "before"
    span = (at, float(stream.t[-1])) if how == "ends" else (float(stream.t[0]), at)
    return repair("nan", stream.source, span[0], span[1], 0,
                  f"the frame {how} at {at:.2f} s: {stream.source} has no finite value {where} it "
                  f"(stamped {stream.t[0]:.2f}..{stream.t[-1]:.2f} s)")


def _battery(raw: RawLog, t: np.ndarray, battery_voltage):
    """(battery voltage on the grid, whether it was assumed rather than logged)."""
    stream = raw.streams.get("battery")
    if stream is not None:
        volts = resample_linear(stream.t, stream.values["battery_v"], t)
        if np.isfinite(volts).any():
            return volts, False
    if battery_voltage is None:
        raise QuadfddError(f"{raw.path_name}: the battery voltage is never valid; give --battery-voltage (battery_voltage=) to assume one")
    return np.full(t.size, float(battery_voltage)), True


def _setpoints(stream: Stream, t: np.ndarray, cols: dict) -> dict:
    """Setpoints on the grid, yaw and roll put on the same turn as the measured angle."""
    refs = _continuous(stream, t)
    for ref, actual in (("psi_ref", "psi"), ("phi_ref", "phi")):
        if ref in refs:
            refs[ref] = refs[ref] + (nearest_turn(refs[ref][0], cols[actual][0]) - refs[ref][0])
    return refs


def _armed(raw: RawLog, t: np.ndarray, commands: np.ndarray):
    """(armed flag on the grid, where it came from, a note or None); inferred from the commands without a record,
    and where the record says disarmed while the motors run (`disarmed_while_running`)."""
    running = commands.max(axis=1) > ARMED_COMMAND_THRESHOLD
    stream = raw.streams.get("armed")
    if stream is None:
        return running, f"inferred: some motor command above {ARMED_COMMAND_THRESHOLD:g}", None
    armed, note = disarmed_while_running(np.asarray(_discrete(stream, t)["armed"], dtype=bool), running, t,
                                         stream.source, ARMED_COMMAND_THRESHOLD, float(stream.t[0]))
    return armed, stream.source, note


def _column_order(n: int) -> list[str]:
    return ([schema.TIME] + schema.ANGLES + schema.BODY_RATES + schema.voltages(n) + schema.rotor_speeds(n)
            + schema.REFS + [schema.BATTERY_V, schema.ARMED, schema.LANDED, schema.REPAIRED] + schema.LABEL_COLUMNS)


def vehicle_airframe(raw: RawLog, airframe: Airframe | None) -> tuple[Airframe, list[str]]:
    """(the airframe a log is read with, notes): `airframe` when given, else the one the log describes;
    a QuadfddError, one line, for a vehicle that is not a multirotor or a given airframe whose motor
    count is not the log's (see `quadfdd.vehicle.frames.VehicleKind`)."""
    vehicle = raw.vehicle
    refusal = vehicle.refusal
    layout_only = vehicle.kind == "multirotor" and vehicle.conflict is None  # a layout --airframe can give
    if refusal is not None and not (airframe is not None and layout_only):
        hint = "" if not layout_only else "; give --airframe (airframe=) with its motor order"
        raise QuadfddError(f"{raw.path_name}: {refusal}{hint}")
    if airframe is None:
        if vehicle.airframe is not None:
            return vehicle.airframe, [f"airframe {vehicle.airframe.name} ({vehicle.airframe.n_motors} motors), "
                                      f"from {vehicle.evidence}"]
        return quad_x(), [f"airframe taken as quad-x: {vehicle.evidence}; give --airframe (airframe=) for another"]
    if vehicle.n_motors is not None and vehicle.n_motors != airframe.n_motors:
        raise QuadfddError(f"{raw.path_name}: the log's vehicle has {vehicle.n_motors} motors "
                           f"({vehicle.evidence}) but the airframe {airframe.name} has {airframe.n_motors}; read it "
                           "with --airframe auto (airframe=None) or a model of a vehicle like it")
    if vehicle.airframe is not None and vehicle.airframe.name != airframe.name:
        return airframe, [f"airframe {airframe.name} as given; the log describes {vehicle.airframe.name} "
                          f"({vehicle.evidence})"]
    return airframe, []


def _check_motor_outputs(raw: RawLog, motors: Stream, airframe: Airframe) -> None:
    missing = [i for i in range(1, airframe.n_motors + 1) if f"u{i}" not in motors.values]
    if missing:
        raise QuadfddError(f"{raw.path_name}: the airframe {airframe.name} has {airframe.n_motors} motors but "
                           f"{motors.source} was read for {len(motors.values)}; read the log with this airframe")


def _airframe(airframe) -> Airframe | None:
    if airframe is None or (isinstance(airframe, str) and airframe == "auto"):
        return None
    if isinstance(airframe, str):
        return airframe_preset(airframe)
    if isinstance(airframe, Airframe):
        return airframe
    raise QuadfddError(f"airframe must be an Airframe or a preset name, got {type(airframe).__name__}")


def _rate(rate_hz, attitude: Stream) -> float:
    if rate_hz is None:
        native = native_rate(attitude.t)
        return float(min(max(round(native), 1.0), MAX_DEFAULT_RATE_HZ))
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        rate = float("nan")
    if not (np.isfinite(rate) and rate > 0):
        raise QuadfddError(f"rate_hz must be a positive number, got {rate_hz!r}")
    return rate


def _continuous(stream: Stream, t: np.ndarray) -> dict:
    return {k: resample_linear(stream.t, v, t) for k, v in stream.values.items()}


def _discrete(stream: Stream, t: np.ndarray) -> dict:
    return {k: resample_previous(stream.t, v, t, stream.initial.get(k, v[0])) for k, v in stream.values.items()}


def _labels(stream: Stream, t: np.ndarray, n_motors: int):
    """Per-row label columns and the label metadata from a fault-mode stream (RflyMAD rfly_ctrl_lxl)."""
    active_src = np.asarray(stream.values["active"], dtype=bool)
    active = _discrete(stream, t)["active"]
    if not active_src.any():  # labelled log, healthy throughout
        cols = {schema.FAULT: np.full(t.size, "healthy"), schema.FAULT_KIND: np.full(t.size, ""),
                schema.FAULT_COMPONENTS: np.full(t.size, ""), schema.FAULT_SEVERITY: np.zeros(t.size),
                schema.FAULT_ONSET: np.full(t.size, np.nan)}
        return cols, {"source": stream.source, "label": None, "kind": None, "onset_s": None,
                      "components": "", "efficiency": [1.0] * n_motors, "severity": 0.0}
    onset = float(stream.t[np.argmax(active_src)])
    # efficiencies are logged as float32 (0.2 arrives as 0.20000000298); their median over the fault's
    # samples, so that one damaged sample (a log without checksums) does not name another motor
    efficiency = [_median_efficiency(stream.values.get(f"efficiency{i}"), active_src) for i in range(1, n_motors + 1)]
    faulty = [i + 1 for i, e in enumerate(efficiency) if e < 1.0 - 1e-6]
    components = ",".join(str(i) for i in faulty)
    severity = round(1.0 - min(efficiency[i - 1] for i in faulty), 6) if faulty else 0.0
    label = FAULT_LABEL_MOTOR_LOE if faulty else "fault"
    kind = "motor" if faulty else "unknown"
    cols = {
        schema.FAULT: np.where(active, label, "healthy"),
        schema.FAULT_KIND: np.where(active, kind, ""),
        schema.FAULT_COMPONENTS: np.where(active, components, ""),
        schema.FAULT_SEVERITY: np.where(active, severity, 0.0),
        schema.FAULT_ONSET: np.full(t.size, onset),
    }
    meta = {"source": stream.source, "label": label, "kind": kind, "onset_s": onset,
            "components": components, "efficiency": efficiency, "severity": float(severity)}
    return cols, meta


def _median_efficiency(values, active: np.ndarray) -> float:
    """The median of a motor's finite logged efficiencies while the fault is active (1.0 without any)."""
    finite = np.asarray(values, dtype=float)[active] if values is not None else np.empty(0)
    finite = finite[np.isfinite(finite)]
    return round(float(np.median(finite)), 6) if finite.size else 1.0


def _check_finite(frame: pd.DataFrame, name: str) -> None:
    numeric = frame.select_dtypes(include=[np.number]).drop(columns=[schema.FAULT_ONSET], errors="ignore")
    bad = [c for c in numeric if not np.isfinite(numeric[c].to_numpy()).all()]
    if bad:
        raise QuadfddError(f"{name}: no valid samples for {', '.join(bad)}; the log's values are missing or corrupt")
