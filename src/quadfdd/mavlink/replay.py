"""A recorded flight as the MAVLink stream an autopilot sends, paced by the log's time stamps
(`quadfdd replay`).

Each row of a `FlightLog` frame (any format `quadfdd.logs.read.read_log` reads) becomes the messages that
`quadfdd.mavlink.stream` assembles back into that row, in the order an autopilot sends them:

- ``HEARTBEAT`` at the first row, every `HEARTBEAT_S` of log time and when the arming changes
  (base_mode armed flag from ``armed``; autopilot PX4 for a ULog, ArduPilot otherwise);
- ``SYS_STATUS`` voltage_battery (mV) from ``battery_v``;
- ``EXTENDED_SYS_STATE`` landed_state from ``landed``, when the log has a land detector;
- ``ESC_TELEMETRY_1_TO_4`` rpm from ``Omega1..4``, when the log measured them;
- ``SERVO_OUTPUT_RAW`` (port 0) PWM = 1000 + 1000 × V_i / battery_v µs (the stream reader's default
  range), time_usec the row's time;
- ``ATTITUDE_TARGET`` the setpoint's quaternion, when the log has one;
- ``ATTITUDE`` last (it completes the sample), time_boot_ms the row's ``t`` in ms.

What the wire rounds: PWM to 1 µs (0.1 % of the command range), the battery to 1 mV, time to 1 ms,
angles and rates to float32. The autopilot's clock is the log's ``t``, so the samples `quadfdd live`
assembles carry the log's times.

`send_flight` sends the rounds on a pymavlink connection (``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a
serial device), each at its log time divided by `speed` after the first (0: as fast as possible), one
write (over UDP one datagram) per round, and reads what comes back (the STATUSTEXT of ``quadfdd live --notify``) between rounds. `write_tlog` writes
the same packets to a MAVLink telemetry log instead, which ``quadfdd live`` reads as a recorded stream.
"""

from __future__ import annotations

import struct
import time

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError, require
from quadfdd.logs.conversions import RPM_TO_RAD_S
from quadfdd.mavlink.roles import DEFAULT_PWM_RANGE, MAX_SERVO_CHANNELS, UINT16_MAX
from quadfdd.mavlink.stream import UINT32

HEARTBEAT_S = 1.0
MAV_TYPE_BY_MOTORS = {4: 2, 6: 13, 8: 14}  # MAV_TYPE_QUADROTOR, HEXAROTOR, OCTOROTOR
MAV_TYPE_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4 = 3, 12
MAV_MODE_FLAG_SAFETY_ARMED, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 128, 1
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2


def _dialect():
    require("pymavlink.mavutil", "logs")
    from pymavlink.dialects.v20 import ardupilotmega

    return ardupilotmega


def quaternion(psi, theta, phi) -> list[float]:
    """Hamilton quaternion (w, x, y, z) of ZYX Euler angles (the inverse of `quaternion_to_euler`)."""
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    return [float(cr * cp * cy + sr * sp * sy), float(sr * cp * cy - cr * sp * sy),
            float(cr * sp * cy + sr * cp * sy), float(cr * cp * sy - sr * sp * cy)]


def _wrap(angle: float) -> float:
    return float(np.arctan2(np.sin(angle), np.cos(angle)))


def _given(value) -> bool:
    return value is not None and not (isinstance(value, float) and np.isnan(value))


def flight_rounds(log, *, autopilot=None):
    """(t, messages) for each row of `log` (a `FlightLog`), in time order; see the module docstring.

    The messages are unpacked pymavlink message objects: whoever sends them packs them, with its own
    system id and sequence numbers.
    """
    meta = log.meta
    esc = bool(meta.get("esc_rpm")) and "Omega1" not in meta.get("estimated", [])
    if autopilot is None:
        autopilot = MAV_AUTOPILOT_PX4 if meta.get("format") == "ulog" else MAV_AUTOPILOT_ARDUPILOTMEGA
    return frame_rounds(log.frame, log.airframe.n_motors, esc=esc, autopilot=autopilot)


def frame_rounds(frame, n_motors: int, *, esc: bool = False, autopilot: int = MAV_AUTOPILOT_ARDUPILOTMEGA):
    """(t, messages) for each row of a frame with the `FlightLog` columns (see `flight_rounds`)."""
    ml = _dialect()
    if not 1 <= n_motors <= MAX_SERVO_CHANNELS:
        raise QuadfddError(f"SERVO_OUTPUT_RAW carries 1..{MAX_SERVO_CHANNELS} motor outputs, not {n_motors}")
    esc = esc and n_motors <= 4
    lo, hi = DEFAULT_PWM_RANGE
    vehicle = MAV_TYPE_BY_MOTORS.get(n_motors, MAV_TYPE_GENERIC)
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    volts = np.column_stack([cols[v] for v in schema.voltages(n_motors)]).astype(float)
    battery = cols[schema.BATTERY_V].astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        commands = np.where(battery[:, None] > 0, volts / battery[:, None], 0.0)
    pwm = np.clip(np.rint(lo + (hi - lo) * np.nan_to_num(commands)), 0, UINT16_MAX - 1).astype(int)
    has_refs = all(r in cols for r in schema.REFS)
    last_beat, last_armed = None, None
    for k, t in enumerate(cols[schema.TIME].astype(float)):
        ms, usec = int(round(t * 1000)), int(round(t * 1e6)) % UINT32
        msgs = []
        armed = cols[schema.ARMED][k] if schema.ARMED in cols else True
        armed = bool(armed) if _given(armed) else True
        if last_beat is None or t - last_beat >= HEARTBEAT_S or armed != last_armed:
            mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            msgs.append(ml.MAVLink_heartbeat_message(vehicle, autopilot, mode, 0,
                                                     MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY, 3))
            last_beat, last_armed = t, armed
        if np.isfinite(battery[k]) and battery[k] > 0:
            mv = min(int(round(battery[k] * 1000)), UINT16_MAX - 1)
            msgs.append(ml.MAVLink_sys_status_message(0, 0, 0, 0, mv, -1, -1, 0, 0, 0, 0, 0, 0, 0, 0, 0))
        landed = cols[schema.LANDED][k] if schema.LANDED in cols else None
        if _given(landed):
            msgs.append(ml.MAVLink_extended_sys_state_message(
                0, MAV_LANDED_STATE_ON_GROUND if landed else MAV_LANDED_STATE_IN_AIR))
        if esc:
            rpm = [int(round(cols[f"Omega{i}"][k] / RPM_TO_RAD_S)) for i in range(1, n_motors + 1)]
            rpm += [0] * (4 - n_motors)
            msgs.append(ml.MAVLink_esc_telemetry_1_to_4_message([0] * 4, [0] * 4, [0] * 4, [0] * 4, rpm, [0] * 4))
        servos = [int(p) for p in pwm[k]] + [0] * (MAX_SERVO_CHANNELS - n_motors)
        msgs.append(ml.MAVLink_servo_output_raw_message(usec, 0, *servos))
        if has_refs:
            refs = [float(cols[r][k]) for r in schema.REFS]  # psi_ref, theta_ref, phi_ref
            if all(np.isfinite(refs)):
                thrust = float(np.clip(np.nanmean(commands[k]), 0.0, 1.0))
                msgs.append(ml.MAVLink_attitude_target_message(ms, 0, quaternion(*refs), 0.0, 0.0, 0.0, thrust))
        msgs.append(ml.MAVLink_attitude_message(
            ms, _wrap(cols["phi"][k]), float(cols["theta"][k]), _wrap(cols["psi"][k]),
            float(cols["p"][k]), float(cols["q"][k]), float(cols["r"][k])))
        yield float(t), msgs


def pack(msg, mav) -> bytes:
    """The bytes of `msg` from the sender `mav` (a pymavlink ``MAVLink``), advancing its sequence number
    as ``mav.send`` does."""
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return buf


def open_sender(url: str, system: int = 1):
    """A pymavlink connection to `url` that sends as `system`'s autopilot (component 1)."""
    mavutil = require("pymavlink.mavutil", "logs")
    if not (isinstance(system, int) and 1 <= system <= 255):
        raise QuadfddError(f"a MAVLink system id is 1..255, not {system!r}")
    try:
        return mavutil.mavlink_connection(url, source_system=system, source_component=1, input=False)
    except Exception as exc:  # pymavlink raises socket, serial and value errors alike
        raise QuadfddError(f"cannot open the MAVLink connection {url!r}: {exc}") from None


def send_flight(rounds, conn, *, speed: float = 1.0, on_message=None, clock=time.monotonic,
                sleep=time.sleep) -> dict:
    """Send `rounds` ((t, messages), see `flight_rounds`) on `conn`, paced by their times.

    Parameters
    ----------
    rounds : iterable of (float, list)
    conn
        A pymavlink connection (`open_sender`).
    speed : float
        Log seconds per wall-clock second; 0 sends as fast as possible.
    on_message : callable or None
        Called with each message received on `conn` while sending (e.g. STATUSTEXT back from
        ``quadfdd live --notify``).
    clock, sleep : callable
        The wall clock (s) and how to wait (for tests).

    Returns
    -------
    dict
        ``rounds``, ``messages`` sent, ``log_s`` (log time covered), ``wall_s``.
    """
    if not (np.isfinite(speed) and speed >= 0):
        raise QuadfddError(f"speed must be a number >= 0 (0: as fast as possible), got {speed}")
    start, t_first, n_rounds, n_msgs, t = clock(), None, 0, 0, None
    for t, msgs in rounds:
        if t_first is None:
            t_first = t
        if speed > 0:
            wait_until(conn, start + (t - t_first) / speed, on_message, clock, sleep)
        if msgs:  # one datagram per round, as an autopilot's telemetry bursts: a seventh of the datagrams to
            conn.write(b"".join(pack(msg, conn.mav) for msg in msgs))  # queue in the receiver's buffer
        n_rounds, n_msgs = n_rounds + 1, n_msgs + len(msgs)
        if on_message is not None:
            receive(conn, on_message)
    return {"rounds": n_rounds, "messages": n_msgs, "log_s": 0.0 if t is None else t - t_first,
            "wall_s": clock() - start}


def wait_until(conn, deadline: float, on_message=None, clock=time.monotonic, sleep=time.sleep) -> None:
    """Sleep until `deadline` (of `clock`), handing what arrives on `conn` to `on_message` meanwhile."""
    while True:
        left = deadline - clock()
        if left <= 0:
            return
        if on_message is not None:
            receive(conn, on_message)
        sleep(min(left, 0.02))


def receive(conn, on_message) -> None:
    """Hand every message waiting on `conn` to `on_message`, without blocking."""
    while True:
        msg = conn.recv_match(blocking=False)
        if msg is None:
            return
        if msg.get_type() != "BAD_DATA":
            on_message(msg)


def write_tlog(rounds, path, system: int = 1) -> dict:
    """Write `rounds` as a MAVLink telemetry log (each packet after its time, µs big-endian), the
    stream `quadfdd live` reads from a file; returns ``rounds`` and ``messages``."""
    ml = _dialect()
    mav = ml.MAVLink(None, srcSystem=system, srcComponent=1)
    n_rounds = n_msgs = 0
    with open(path, "wb") as fh:
        for t, msgs in rounds:
            stamp = struct.pack(">Q", int(round(t * 1e6)))
            for msg in msgs:
                fh.write(stamp + pack(msg, mav))
            n_rounds, n_msgs = n_rounds + 1, n_msgs + len(msgs)
    return {"rounds": n_rounds, "messages": n_msgs}
