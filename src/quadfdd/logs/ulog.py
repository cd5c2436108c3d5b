"""PX4 ULog (.ulg) -> RawLog, through pyulog.

Topics read (instance 0 unless said otherwise):

- ``vehicle_attitude`` q (w, x, y, z) -> psi, theta, phi (ZYX Euler, psi and phi unwrapped);
- ``vehicle_angular_velocity`` xyz -> body rates p, q, r (fallback ``sensor_combined`` gyro_rad);
- ``actuator_motors`` control[i] (normalised, NaN = stopped -> 0), or else ``actuator_outputs``
  output[i] (PWM µs, normalised over `pwm_range`, default 1000..2000 µs; output i is motor i + 1
  unless the ``PWM_MAIN_FUNCn`` parameters say otherwise);
- ``battery_status`` voltage_v (the instance with a valid voltage);
- ``esc_status`` esc[k].esc_rpm, assigned to motors by ``actuator_function`` (101 = motor 1) when set;
- ``actuator_armed`` armed (fallback ``vehicle_status`` arming_state == 2), ``vehicle_land_detected``
  landed, ``vehicle_attitude_setpoint`` roll/pitch/yaw_body;
- ``rfly_ctrl_lxl`` (RflyMAD labels): mode > 0.5 marks the fault as active, controls[i] is motor i + 1's
  efficiency once it is.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadfdd.core.errors import QuadfddError, require
from quadfdd.logs.conversions import RPM_TO_RAD_S, continuous_angle, pwm_to_unit, quaternion_to_euler
from quadfdd.logs.quiet import silenced_output
from quadfdd.logs.raw import RawLog, Stream, built, seconds_since
from quadfdd.logs.timeline.repairs import repair
from quadfdd.logs.timeline.timebase import (
    clock_note,
    damaged_stamp_note,
    last_state_per_time,
    plausible_order,
    unwrap_clocks,
)
from quadfdd.vehicle.frames import px4_vehicle

DEFAULT_PWM_RANGE = (1000.0, 2000.0)
MOTOR_FUNCTION_BASE = 100  # PX4 output function 101 is Motor 1

EXPECTED = {
    "attitude": ["vehicle_attitude"],
    "rates": ["vehicle_angular_velocity", "sensor_combined"],
    "motors": ["actuator_motors", "actuator_outputs"],
    "battery": ["battery_status"],
}


def read_ulog(path: Path, *, n_motors: int | None, pwm_range=None) -> RawLog:
    """Parse a PX4 ULog into canonical streams (see the module docstring); `n_motors` None reads the
    motors of the vehicle its parameters describe (`quadfdd.vehicle.frames.px4_vehicle`)."""
    pyulog = require("pyulog", "logs")
    try:
        with silenced_output():  # pyulog prints its corruption warnings
            ulog = pyulog.ULog(str(path))
    except Exception as exc:  # pyulog signals damage with several exception types
        raise QuadfddError(
            f"{path.name}: cannot be parsed as a PX4 ULog ({exc}); the file is corrupt or truncated"
        ) from None
    topics = _Topics(ulog)
    if not topics.present:
        raise QuadfddError(
            f"{path.name}: the ULog holds no logged data (only {path.stat().st_size} bytes of header and "
            f"definitions); the file is truncated or the logger stopped before writing data"
        )
    notes = []
    if ulog.file_corruption:
        notes.append("pyulog reported file corruption; damaged messages were skipped")
    if topics.untimed:
        notes.append("topic(s) without a timestamp field skipped (damaged definitions): "
                     + ", ".join(sorted(topics.untimed)))
    params = {k: v for k, v in ulog.initial_parameters.items()  # a damaged value is not a setting
              if isinstance(v, (int, float)) and np.isfinite(v)}
    vehicle = px4_vehicle(params)
    n_motors = n_motors or vehicle.motors_to_read
    builders = {
        "attitude": lambda: _attitude(topics),
        "rates": lambda: _rates(topics, notes),
        "motors": lambda: _motors(topics, params, n_motors, pwm_range, notes),
        "battery": lambda: _battery(topics),
        "esc": lambda: _esc(topics, n_motors, notes),
        "armed": lambda: _armed(topics),
        "landed": lambda: _flag(topics, "vehicle_land_detected", "landed", "landed"),
        "setpoint": lambda: _setpoint(topics),
        "fault": lambda: _rfly_labels(topics, n_motors, notes),
    }
    streams = {role: built(role, build, notes) for role, build in builders.items()}
    notes += [damaged_stamp_note(name, n) for name, n in sorted(topics.damaged.items()) if n]
    notes += [f"{name}: {n} of {of} samples go back in time (their stamps are out of order"
              + (", most of them: the stamps run backwards" if n > of / 2 else "") + ") and were dropped"
              for name, (n, of) in sorted(topics.backwards.items())]
    notes += topics.notes
    repairs = []
    for kind, (name, multi_id), _, before, after, shift in topics.clock_events:
        label = name if multi_id == 0 else f"{name} instance {multi_id}"
        note = clock_note(kind, label, before, after, shift)
        notes.append(note)
        repairs.append(repair(kind, label, before, after + shift, 1, note))
    info = {
        "sys_name": str(ulog.msg_info_dict.get("sys_name", "")),
        "ver_hw": str(ulog.msg_info_dict.get("ver_hw", "")),
        "ver_sw": str(ulog.msg_info_dict.get("ver_sw", "")),
        "start_timestamp_us": int(ulog.start_timestamp),
        "file_corruption": bool(ulog.file_corruption),
        **{key.lower(): params[key] for key in ("MAV_TYPE", "CA_ROTOR_COUNT", "SYS_AUTOSTART") if key in params},
    }
    labels = topics.get("rfly_ctrl_lxl")
    if labels is not None and "id" in labels:
        info["rfly_fault_ids"] = sorted({int(i) for i in labels["id"] if i})
    return RawLog(path.name, "ulog", {k: v for k, v in streams.items() if v is not None}, EXPECTED,
                  sorted(topics.present), notes, info, repairs=repairs, vehicle=vehicle)


class _Topics:
    """Access to a parsed ULog's topics by name and instance, with times in s since the log start."""

    def __init__(self, ulog):
        self._start = ulog.start_timestamp
        timed = [d for d in ulog.data_list if "timestamp" in d.data]
        self.untimed = {d.name for d in ulog.data_list if "timestamp" not in d.data}
        self._data = {(d.name, d.multi_id): d.data for d in timed if len(d.data["timestamp"])}
        self.present = {name for name, _ in self._data}
        stamps = {key: seconds_since(d["timestamp"], self._start, 1e-6) for key, d in self._data.items()}
        fixed, self.clock_events = unwrap_clocks(stamps)
        self._seconds = {id(self._data[key]): t for key, t in fixed.items()}
        self.damaged: dict[str, int] = {}  # topic -> samples dropped for a damaged time stamp
        self.backwards: dict[str, tuple[int, int]] = {}  # topic -> (samples dropped going back in time, of)
        self.notes: list[str] = []

    def get(self, name: str, instance: int = 0):
        """The topic's instance `instance`; for instance 0, the lowest one logged when 0 is not (noted)."""
        data = self._data.get((name, instance))
        if data is None and instance == 0:
            others = sorted(i for n, i in self._data if n == name)
            if others:
                note = f"{name}: instance {others[0]} read (instance 0 is not logged)"
                if note not in self.notes:
                    self.notes.append(note)
                return self._data[(name, others[0])]
        return data

    def instances(self, name: str) -> list:
        return [data for (n, _), data in sorted(self._data.items(), key=lambda kv: kv[0][1]) if n == name]

    def times(self, data, discrete: bool = False):
        """(t, index): continuous signals drop samples stamped before the log start (PX4 writes 0 for
        "never published"); discrete states keep them, clamped to t = 0, as the initial state."""
        t = self._seconds[id(data)]
        if discrete:
            return last_state_per_time(np.maximum(t, 0.0))
        keep = np.flatnonzero(t >= 0.0)
        order, damaged = plausible_order(t[keep])
        name = next((n for (n, _), d in self._data.items() if d is data), "?")
        self.damaged[name] = self.damaged.get(name, 0) + damaged
        back = keep.size - damaged - order.size
        if back:
            self.backwards[name] = (back, keep.size)
        return t[keep[order]], keep[order]


def _attitude(topics: _Topics):
    data = topics.get("vehicle_attitude")
    if data is None:
        return None
    t, idx = topics.times(data)
    q = np.column_stack([data[f"q[{i}]"][idx] for i in range(4)]).astype(float)
    # a NaN or degenerate quaternion is no measurement: NaN angles, which the time base marks repaired
    with np.errstate(invalid="ignore"):
        q[~(np.all(np.isfinite(q), axis=1) & (np.linalg.norm(q, axis=1) > 0.5))] = np.nan
    psi, theta, phi = quaternion_to_euler(q)
    return Stream("vehicle_attitude", t, {
        "psi": continuous_angle(psi), "theta": theta, "phi": continuous_angle(phi)})


def _rates(topics: _Topics, notes: list):
    for name, fmt in (("vehicle_angular_velocity", "xyz[{}]"), ("sensor_combined", "gyro_rad[{}]")):
        data = topics.get(name)
        if data is not None and fmt.format(0) in data:
            t, idx = topics.times(data)
            if name != "vehicle_angular_velocity":
                notes.append(f"body rates from {name} (raw gyro): vehicle_angular_velocity is not logged")
            return Stream(name, t, {
                "p": data[fmt.format(0)][idx].astype(float),
                "q": data[fmt.format(1)][idx].astype(float),
                "r": data[fmt.format(2)][idx].astype(float)})
    return None


def _motors(topics: _Topics, params: dict, n_motors: int, pwm_range, notes: list):
    data = topics.get("actuator_motors")
    if data is not None and f"control[{n_motors - 1}]" in data:
        t, idx = topics.times(data)
        u = {f"u{i + 1}": np.clip(np.nan_to_num(data[f"control[{i}]"][idx].astype(float), nan=0.0), 0.0, 1.0)
             for i in range(n_motors)}
        return Stream("actuator_motors", t, u)
    data = topics.get("actuator_outputs")
    if data is None:
        return None
    channels = _motor_channels(params, n_motors)
    missing = [c for c in channels if f"output[{c}]" not in data]
    if missing:
        raise QuadfddError(
            f"actuator_outputs has no output[{missing[0]}] but the airframe has {n_motors} motors; "
            f"choose an airframe with fewer motors"
        )
    lo, hi = pwm_range or DEFAULT_PWM_RANGE
    t, idx = topics.times(data)
    u = {f"u{i + 1}": pwm_to_unit(data[f"output[{c}]"][idx], lo, hi) for i, c in enumerate(channels)}
    notes.append(f"motor commands from actuator_outputs PWM normalised over {lo:g}..{hi:g} us "
                 f"(channels {[c + 1 for c in channels]})")
    return Stream("actuator_outputs", t, u)


def _motor_channels(params: dict, n_motors: int) -> list[int]:
    """Output channel (0-based) of each motor: from PWM_MAIN_FUNCn when all motors are assigned, else i."""
    by_motor = {}
    for key, value in params.items():
        if key.startswith("PWM_MAIN_FUNC") and key[13:].isdigit():
            motor = int(value) - MOTOR_FUNCTION_BASE
            if 1 <= motor <= n_motors:
                by_motor.setdefault(motor, int(key[13:]) - 1)
    if len(by_motor) == n_motors:
        return [by_motor[m] for m in range(1, n_motors + 1)]
    return list(range(n_motors))


def _battery(topics: _Topics):
    for data in topics.instances("battery_status"):
        v = data["voltage_v"].astype(float)
        if np.nanmax(v, initial=0.0) > 0.5:  # an unused instance reports 0 V
            t, idx = topics.times(data)
            volts = v[idx]
            volts[volts <= 0.5] = np.nan
            return Stream("battery_status", t, {"battery_v": volts})
    return None


def _esc(topics: _Topics, n_motors: int, notes: list):
    data = topics.get("esc_status")
    if data is None:
        return None
    count = int(np.max(data["esc_count"]))
    if count < n_motors:
        notes.append(f"esc_status reports {count} ESCs for {n_motors} motors; rotor speeds estimated")
        return None
    t, idx = topics.times(data)
    function = [int(np.max(data.get(f"esc[{k}].actuator_function", [0]))) for k in range(count)]
    by_motor = {f - MOTOR_FUNCTION_BASE: k for k, f in enumerate(function)
                if 1 <= f - MOTOR_FUNCTION_BASE <= n_motors}
    if len(by_motor) != n_motors:
        by_motor = {m: m - 1 for m in range(1, n_motors + 1)}
    omega = {f"Omega{m}": np.abs(data[f"esc[{k}].esc_rpm"][idx].astype(float)) * RPM_TO_RAD_S
             for m, k in sorted(by_motor.items())}
    if not any(np.any(v > 0) for v in omega.values()):
        notes.append("esc_status is logged but reports no rpm; rotor speeds estimated")
        return None
    return Stream("esc_status", t, omega)


def _armed(topics: _Topics):
    stream = _flag(topics, "actuator_armed", "armed", "armed")
    if stream is not None:
        return stream
    data = topics.get("vehicle_status")
    if data is None or "arming_state" not in data:
        return None
    t, idx = topics.times(data, discrete=True)
    armed = data["arming_state"][idx] == 2  # vehicle_status ARMING_STATE_ARMED
    return Stream("vehicle_status", t, {"armed": armed}, discrete=True, initial={"armed": bool(armed[0])})


def _flag(topics: _Topics, topic: str, field: str, name: str):
    data = topics.get(topic)
    if data is None or field not in data:
        return None
    t, idx = topics.times(data, discrete=True)
    state = data[field][idx].astype(bool)
    return Stream(topic, t, {name: state}, discrete=True, initial={name: bool(state[0])})


def _setpoint(topics: _Topics):
    data = topics.get("vehicle_attitude_setpoint")
    if data is None or "yaw_body" not in data:
        return None
    t, idx = topics.times(data)
    return Stream("vehicle_attitude_setpoint", t, {
        "psi_ref": continuous_angle(data["yaw_body"][idx].astype(float)),
        "theta_ref": data["pitch_body"][idx].astype(float),
        "phi_ref": data["roll_body"][idx].astype(float)})


def _rfly_labels(topics: _Topics, n_motors: int, notes: list):
    data = topics.get("rfly_ctrl_lxl")
    if data is None or "mode" not in data:
        return None
    t, idx = topics.times(data, discrete=True)
    mode = data["mode"][idx]
    # RflyMAD's mode goes 0 -> 1 once, at the injection, and a ULog has no checksum: a sample whose mode
    # is neither, or unlike the label samples on both its sides, is damaged (one byte would move the onset)
    valid = np.flatnonzero((mode == 0) | (mode == 1))
    on = mode[valid] == 1
    lone = np.zeros(on.size, dtype=bool)
    lone[1:-1] = (on[1:-1] != on[:-2]) & (on[1:-1] != on[2:])
    keep = idx[valid[~lone]]
    if keep.size < idx.size:
        notes.append(f"rfly_ctrl_lxl: {idx.size - keep.size} of {idx.size} label samples set aside as damaged "
                     "(a mode other than 0 or 1, or unlike the samples on both its sides)")
    t, idx = t[valid[~lone]], keep
    values = {"active": data["mode"][idx] == 1}
    for i in range(n_motors):
        key = f"controls[{i}]"
        if key in data:
            values[f"efficiency{i + 1}"] = data[key][idx].astype(float)
    return Stream("rfly_ctrl_lxl", t, values, discrete=True,
                  initial={k: (False if k == "active" else 1.0) for k in values})
