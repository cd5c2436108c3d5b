"""A live MAVLink stream -> canonical samples, one per ATTITUDE message.

Messages used (common dialect):

- ``ATTITUDE`` roll, pitch, yaw (rad) and rollspeed, pitchspeed, yawspeed (rad/s, body rates);
- ``SERVO_OUTPUT_RAW`` (port 0) servo{i}_raw (PWM µs) -> normalised command of motor i over `pwm_range`
  (default 1000..2000 µs);
- ``SYS_STATUS`` voltage_battery (mV) or ``BATTERY_STATUS`` (id 0) the sum of its cell voltages (mV);
- ``HEARTBEAT`` from the autopilot: armed = base_mode & MAV_MODE_FLAG_SAFETY_ARMED;
- ``EXTENDED_SYS_STATE`` landed_state (1 = on ground) and, for up to four motors, ArduPilot's
  ``ESC_TELEMETRY_1_TO_4`` rpm, when sent;
- ``ATTITUDE_TARGET`` q (w, x, y, z) -> the attitude setpoint ``psi_ref theta_ref phi_ref`` (ZYX Euler
  angles, yaw and roll on the same turn as the measured angle), when sent.

Each sample is a dict with the columns of a `FlightLog` frame: ``t`` (s since the first ATTITUDE, from
its time_boot_ms), ``psi theta phi psi_dot theta_dot phi_dot``, ``V1..Vn`` (command × battery voltage),
``Omega1..Omegan`` (ESC telemetry, else the first-order `MotorLag` stepped sample by sample),
``battery_v``, ``armed`` and ``landed`` (None until a message has told), and the setpoints once an
ATTITUDE_TARGET has arrived. A sample is emitted only once
the motor outputs and the battery voltage are known.

A message whose values are not finite (NaN or inf angles, rates, setpoint) is skipped and counted
(`SampleAssembler.n_skipped`): it would otherwise poison the yaw and roll unwrapping of every later
sample.
"""

from __future__ import annotations

import time

import numpy as np

from quadfdd.errors import QuadfddError, require
from quadfdd.io.conversions import RPM_TO_RAD_S, nearest_turn, pwm_to_unit, quaternion_to_euler
from quadfdd.vehicle.motor import MotorLag

MESSAGES = ["ATTITUDE", "SERVO_OUTPUT_RAW", "SYS_STATUS", "BATTERY_STATUS", "HEARTBEAT",
            "EXTENDED_SYS_STATE", "ESC_TELEMETRY_1_TO_4", "ATTITUDE_TARGET"]
DEFAULT_PWM_RANGE = (1000.0, 2000.0)
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_LANDED_STATE_ON_GROUND = 1
UINT16_MAX = 65535
MAX_SERVO_CHANNELS = 16


def decode(msg, *, n_motors: int = 4, pwm_range=None) -> dict[str, dict]:
    """Canonical values one MAVLink message carries, by role (see `quadfdd.io.rawlog`); {} for none."""
    kind = msg.get_type()
    if kind == "ATTITUDE":
        return {"attitude": {"psi": msg.yaw, "theta": msg.pitch, "phi": msg.roll},
                "rates": {"psi_dot": msg.yawspeed, "theta_dot": msg.pitchspeed, "phi_dot": msg.rollspeed}}
    if kind == "SERVO_OUTPUT_RAW" and getattr(msg, "port", 0) == 0:
        lo, hi = pwm_range or DEFAULT_PWM_RANGE
        return {"motors": {f"u{i}": float(pwm_to_unit(getattr(msg, f"servo{i}_raw", 0) or 0, lo, hi))
                           for i in range(1, n_motors + 1)}}
    if kind == "SYS_STATUS" and msg.voltage_battery not in (0, UINT16_MAX):
        return {"battery": {"battery_v": msg.voltage_battery / 1000.0}}
    if kind == "BATTERY_STATUS" and msg.id == 0:
        cells = [v for v in msg.voltages if v != UINT16_MAX]
        if cells and sum(cells) > 0:
            return {"battery": {"battery_v": sum(cells) / 1000.0}}
    if kind == "HEARTBEAT" and msg.type != MAV_TYPE_GCS and msg.autopilot != MAV_AUTOPILOT_INVALID:
        return {"armed": {"armed": bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)}}
    if kind == "EXTENDED_SYS_STATE" and msg.landed_state:
        return {"landed": {"landed": msg.landed_state == MAV_LANDED_STATE_ON_GROUND}}
    if kind == "ATTITUDE_TARGET" and any(msg.q):
        psi, theta, phi = (float(a[0]) for a in quaternion_to_euler(np.asarray([msg.q], dtype=float)))
        return {"setpoint": {"psi_ref": psi, "theta_ref": theta, "phi_ref": phi}}
    if kind == "ESC_TELEMETRY_1_TO_4" and n_motors <= 4:
        return {"esc": {f"Omega{i + 1}": abs(msg.rpm[i]) * RPM_TO_RAD_S for i in range(n_motors)}}
    return {}


def check_motor_count(n_motors: int) -> None:
    """SERVO_OUTPUT_RAW carries 16 channels at most."""
    if not 1 <= n_motors <= MAX_SERVO_CHANNELS:
        raise QuadfddError(f"a MAVLink stream carries 1..{MAX_SERVO_CHANNELS} motor outputs, not {n_motors}")


class SampleAssembler:
    """Assembles canonical samples from MAVLink messages, keeping the latest value of each role.

    Parameters
    ----------
    n_motors : int
    pwm_range : (float, float) or None
        PWM µs mapped to commands 0 and 1; default 1000..2000.
    motor_model : MotorLag or None
        Estimates rotor speeds when no ESC telemetry arrives; default `MotorLag()`.
    battery_voltage : float or None
        Assumed battery voltage (V) while the stream reports none.
    """

    def __init__(self, n_motors: int = 4, pwm_range=None, motor_model=None, battery_voltage=None):
        check_motor_count(n_motors)
        self.n_motors = n_motors
        self.pwm_range = pwm_range
        self.motor_model = motor_model or MotorLag()
        self.battery_voltage = battery_voltage
        self.latest: dict[str, dict] = {}
        self._t0_ms = None
        self._last = None  # (t, psi, phi, omegas, volts) of the previous sample
        self.n_skipped = 0  # messages with non-finite values

    def add(self, msg) -> dict | None:
        """Take one message; return a sample when it is an ATTITUDE and the sample is complete."""
        decoded = decode(msg, n_motors=self.n_motors, pwm_range=self.pwm_range)
        if not all(np.isfinite(v) for values in decoded.values() for v in values.values()):
            self.n_skipped += 1
            return None
        for role, values in decoded.items():
            if role not in ("attitude", "rates"):
                self.latest[role] = values
        if "attitude" not in decoded or "motors" not in self.latest:
            return None
        battery = self.latest.get("battery", {}).get("battery_v", self.battery_voltage)
        if battery is None:
            return None
        if self._t0_ms is None:
            self._t0_ms = msg.time_boot_ms
        t = (msg.time_boot_ms - self._t0_ms) / 1000.0
        att = dict(decoded["attitude"])
        if self._last is not None:  # keep yaw and roll continuous through ±180°
            att["psi"] = float(nearest_turn(att["psi"], self._last[1]))
            att["phi"] = float(nearest_turn(att["phi"], self._last[2]))
        volts = [self.latest["motors"][f"u{i}"] * battery for i in range(1, self.n_motors + 1)]
        omega = self._rotor_speeds(t, volts)
        sample = {"t": t, **att, **decoded["rates"]}
        sample.update({f"V{i + 1}": v for i, v in enumerate(volts)})
        sample.update({f"Omega{i + 1}": w for i, w in enumerate(omega)})
        sample.update({"battery_v": battery, "armed": self.latest.get("armed", {}).get("armed"),
                       "landed": self.latest.get("landed", {}).get("landed")})
        if "setpoint" in self.latest:
            ref = self.latest["setpoint"]
            sample.update({"psi_ref": float(nearest_turn(ref["psi_ref"], att["psi"])), "theta_ref": ref["theta_ref"],
                           "phi_ref": float(nearest_turn(ref["phi_ref"], att["phi"]))})
        self._last = (t, att["psi"], att["phi"], omega, volts)
        return sample

    @property
    def estimated(self) -> list[str]:
        """Columns computed rather than measured (rotor speeds without ESC telemetry)."""
        return [] if "esc" in self.latest else [f"Omega{i}" for i in range(1, self.n_motors + 1)]

    def _rotor_speeds(self, t: float, volts: list[float]) -> list[float]:
        if "esc" in self.latest:
            return [self.latest["esc"][f"Omega{i}"] for i in range(1, self.n_motors + 1)]
        if self._last is None:
            return [float(w) for w in self.motor_model.steady_speed(volts)]
        # the previous sample's voltages were held until now (zero-order hold, as MotorLag.simulate)
        t_prev, _, _, omega_prev, volts_prev = self._last
        dt = max(t - t_prev, 0.0)
        return [float(self.motor_model.step(w, v, dt)) for w, v in zip(omega_prev, volts_prev)]


def mavlink_samples(url: str = "udpin:127.0.0.1:14550", *, timeout: float = 5.0, max_samples=None,
                    n_motors: int = 4, pwm_range=None, motor_model=None, battery_voltage=None):
    """Canonical samples from a live MAVLink stream, as they arrive.

    The connection is opened (the UDP port bound) when this function is called; the returned
    iterator then yields one dict per ATTITUDE message (see the module docstring).

    Parameters
    ----------
    url : str
        A pymavlink connection string: ``udpin:HOST:PORT`` listens, ``udpout:``, ``tcp:``, a serial
        device...
    timeout : float
        Stop when no message has arrived for this long (s).
    max_samples : int or None
        Stop after this many samples.

    Raises
    ------
    QuadfddError
        The connection cannot be opened, or (while iterating) no message at all arrived in `timeout` s.
    """
    mavutil = require("pymavlink.mavutil", "logs")
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise QuadfddError(f"timeout must be a positive number of seconds, got {timeout!r}")
    assembler = SampleAssembler(n_motors, pwm_range, motor_model, battery_voltage)
    try:
        conn = mavutil.mavlink_connection(url)
    except Exception as exc:  # pymavlink raises socket, serial and value errors alike
        raise QuadfddError(f"cannot open the MAVLink connection {url!r}: {exc}") from None
    return SampleStream(conn, url, assembler, timeout, max_samples)


class SampleStream:
    """The samples of an open MAVLink connection, as an iterable; `assembler` tells what was skipped."""

    def __init__(self, conn, url, assembler, timeout, max_samples):
        self.conn, self.url, self.assembler = conn, url, assembler
        self.timeout, self.max_samples = timeout, max_samples

    def __iter__(self):
        return _iterate(self.conn, self.url, self.assembler, self.timeout, self.max_samples)

    @property
    def n_skipped(self) -> int:
        """Messages skipped for non-finite values."""
        return self.assembler.n_skipped


def _iterate(conn, url, assembler, timeout, max_samples):
    n, got_any, last_seen = 0, False, time.monotonic()
    try:
        while max_samples is None or n < max_samples:
            remaining = timeout - (time.monotonic() - last_seen)
            if remaining <= 0:
                break
            msg = conn.recv_match(type=MESSAGES, blocking=True, timeout=min(remaining, 0.25))
            if msg is None:
                continue
            got_any, last_seen = True, time.monotonic()
            sample = assembler.add(msg)
            if sample is not None:
                n += 1
                yield sample
        if not got_any:
            raise QuadfddError(
                f"no MAVLink message arrived on {url} within {timeout:g} s; check that the vehicle or "
                f"simulator sends to this address and port"
            )
    finally:
        conn.close()
