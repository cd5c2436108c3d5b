"""The canonical values each MAVLink message the live stream and the telemetry-log reader use carries, by
role (see `quadfdd.logs.raw`): one function per message type (`ROLE_DECODERS`), the one conversion of each
field for `quadfdd.mavlink.stream.SampleAssembler` and `quadfdd.logs.tlog`.

Messages used (common dialect): ``ATTITUDE`` (attitude and body rates), ``SERVO_OUTPUT_RAW`` (port 0: the
motors' PWM -> commands over `pwm_range`, default 1000..2000 µs), ``SYS_STATUS`` or ``BATTERY_STATUS``
(id 0: the battery voltage), ``HEARTBEAT`` from an autopilot (armed), ``EXTENDED_SYS_STATE`` (landed),
ArduPilot's ``ESC_TELEMETRY_1_TO_4`` (rotor speeds of up to four motors) and ``ATTITUDE_TARGET`` (the
attitude setpoint as ZYX Euler angles).

Also the rules of the sample assembly that both its implementations share, the plain `SampleAssembler`
(`quadfdd.mavlink.stream`, the reference) and the fleet's compiled one (`quadfdd.mavlink.fleet_assembly`):
their constants, and the parts that stay in Python (the vehicle's kind checked at its first HEARTBEAT, the
error of a stream with no setpoint, what is missing, the rate).
"""

from __future__ import annotations

from operator import attrgetter

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.logs.conversions import RPM_TO_RAD_S, pwm_to_unit, quaternion_to_euler
from quadfdd.mavlink.systems import heartbeat_is_autopilot
from quadfdd.vehicle.frames import mav_type_kind

MESSAGES = ["ATTITUDE", "SERVO_OUTPUT_RAW", "SYS_STATUS", "BATTERY_STATUS", "HEARTBEAT",
            "EXTENDED_SYS_STATE", "ESC_TELEMETRY_1_TO_4", "ATTITUDE_TARGET"]
DEFAULT_PWM_RANGE = (1000.0, 2000.0)
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_LANDED_STATE_ON_GROUND = 1
UINT16_MAX = 65535
MAX_SERVO_CHANNELS = 16
_SERVOS = tuple(f"servo{i}_raw" for i in range(1, MAX_SERVO_CHANNELS + 1))
_COMMANDS = tuple(f"u{i}" for i in range(1, MAX_SERVO_CHANNELS + 1))
_SERVO_FIELDS = {n: attrgetter("port", *_SERVOS[:n]) for n in range(1, MAX_SERVO_CHANNELS + 1)}
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
#: intervals between ATTITUDE time stamps whose median is the stream's rate, and how many it needs
RATE_WINDOW, RATE_MIN_INTERVALS = 64, 16
#: a setpoint is held this long (s, autopilot time) for the samples after it (setpoints at 5 Hz, some lost)
SETPOINT_HOLD_S = 1.0
#: a model that needs setpoints waits this long (s of complete samples) for the first one
SETPOINT_WAIT_S = 10.0
UINT32 = 1 << 32
#: ATTITUDE time stamps this far (ms) behind the last one, twice in a row, are a restarted autopilot clock
CLOCK_RESET_MS = 1000
#: the roles whose age a sample is checked for (a value held past its stream's gap rule is repaired)
AGED_ROLES = ("motors", "battery", "setpoint", "esc")
#: a message whose last update is this many of its usual intervals old has lost one (the live monitor
#: bridges a step of ATTITUDE this long the same way); between 1 (jitter) and 2 (a second loss)
LOST_PERIODS = 1.5


#: ATTITUDE's angles psi theta phi (rad) and body rates r q p (rad/s), as a tuple (one call)
attitude_values = attrgetter("yaw", "pitch", "roll", "yawspeed", "pitchspeed", "rollspeed")


def _attitude(msg, n_motors, pwm_range):
    psi, theta, phi, r, q, p = attitude_values(msg)
    return {"attitude": {"psi": psi, "theta": theta, "phi": phi}, "rates": {"r": r, "q": q, "p": p}}


def _motors(msg, n_motors, pwm_range):
    try:  # the port and the motors' channels in one call
        fields = _SERVO_FIELDS[n_motors](msg)
    except AttributeError:  # a message without some of them (MAVLink 1 before the port, or a stand-in)
        fields = (getattr(msg, "port", 0), *(getattr(msg, servo, 0) for servo in _SERVOS[:n_motors]))
    if fields[0] != 0:
        return {}
    lo, hi = pwm_range or DEFAULT_PWM_RANGE
    try:  # each channel as a float: a number from the wire or elsewhere
        commands = pwm_to_unit(fields[1:], lo, hi)
    except TypeError:  # None, a channel not sent, is 0
        commands = pwm_to_unit(tuple(float(v or 0) for v in fields[1:]), lo, hi)
    return {"motors": dict(zip(_COMMANDS, commands))}


def _sys_status(msg, n_motors, pwm_range):
    if msg.voltage_battery in (0, UINT16_MAX):
        return {}
    return {"battery": {"battery_v": msg.voltage_battery / 1000.0}}


def _battery_status(msg, n_motors, pwm_range):
    if msg.id == 0:
        cells = [v for v in msg.voltages if v != UINT16_MAX]
        if cells and sum(cells) > 0:
            return {"battery": {"battery_v": sum(cells) / 1000.0}}
    return {}


def _heartbeat(msg, n_motors, pwm_range):
    if not heartbeat_is_autopilot(msg.type, msg.autopilot):
        return {}
    return {"armed": {"armed": bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)}}


def _landed(msg, n_motors, pwm_range):
    if not msg.landed_state:
        return {}
    return {"landed": {"landed": msg.landed_state == MAV_LANDED_STATE_ON_GROUND}}


def _setpoint(msg, n_motors, pwm_range):
    q = msg.q
    if not any(q):
        return {}
    # as plain floats (the quaternion's list path; a list of floats, as decoded, is converted there)
    psi, theta, phi = quaternion_to_euler(q if type(q) is list and type(q[0]) is float else [float(v) for v in q])
    return {"setpoint": {"psi_ref": psi, "theta_ref": theta, "phi_ref": phi}}


def _esc(msg, n_motors, pwm_range):
    if n_motors > 4:
        return {}
    return {"esc": {f"Omega{i + 1}": abs(msg.rpm[i]) * RPM_TO_RAD_S for i in range(n_motors)}}


#: per message type, the function of (message, n_motors, pwm_range) giving its canonical values by role
ROLE_DECODERS = {"ATTITUDE": _attitude, "SERVO_OUTPUT_RAW": _motors, "SYS_STATUS": _sys_status,
                 "BATTERY_STATUS": _battery_status, "HEARTBEAT": _heartbeat, "EXTENDED_SYS_STATE": _landed,
                 "ATTITUDE_TARGET": _setpoint, "ESC_TELEMETRY_1_TO_4": _esc}
#: the one role each message type but ATTITUDE (attitude and rates) gives, when it gives any
ROLE_OF = {"SERVO_OUTPUT_RAW": "motors", "SYS_STATUS": "battery", "BATTERY_STATUS": "battery", "HEARTBEAT": "armed",
           "EXTENDED_SYS_STATE": "landed", "ATTITUDE_TARGET": "setpoint", "ESC_TELEMETRY_1_TO_4": "esc"}
#: the roles whose values are booleans (never anything but finite)
FLAG_ROLES = frozenset({"armed", "landed"})


def decode(msg, *, n_motors: int = 4, pwm_range=None) -> dict[str, dict]:
    """Canonical values one MAVLink message carries, by role (see `quadfdd.logs.raw`); {} for none."""
    values_of = ROLE_DECODERS.get(msg.get_type())
    return {} if values_of is None else values_of(msg, n_motors, pwm_range)


def check_motor_count(n_motors: int) -> None:
    """SERVO_OUTPUT_RAW carries 16 channels at most."""
    if not 1 <= n_motors <= MAX_SERVO_CHANNELS:
        raise QuadfddError(f"a MAVLink stream carries 1..{MAX_SERVO_CHANNELS} motor outputs, not {n_motors}")


def check_vehicle(msg, n_motors: int) -> None:
    """Refuse, in one line, a vehicle that is not a multirotor of the model's motor count (its first
    autopilot HEARTBEAT `msg`'s type: `quadfdd.vehicle.frames.mav_type_kind`)."""
    vehicle = mav_type_kind(msg.type, "HEARTBEAT type", ardupilot_order=msg.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA)
    if vehicle.kind not in (None, "multirotor"):
        raise QuadfddError(f"the stream's vehicle is not scored: {vehicle.refusal}")
    if vehicle.n_motors is not None and vehicle.n_motors != n_motors:
        raise QuadfddError(f"the stream's vehicle has {vehicle.n_motors} motors ({vehicle.evidence}) but the model "
                           f"{n_motors}: score it with a model of a vehicle like it")


def no_setpoint_error(wait_s: float, withheld: int) -> QuadfddError:
    """The error of a stream that sent no setpoint in `wait_s` s of otherwise complete samples (`withheld`)."""
    return QuadfddError(
        f"the stream sends no attitude setpoint: no ATTITUDE_TARGET in {wait_s:g} s of otherwise complete samples "
        f"({withheld}), and the model scores the angle error (angle − setpoint); have the autopilot send "
        "ATTITUDE_TARGET or fit a model with --angles raw")


def missing_for(attitude: bool, motors: bool, battery: bool, setpoint: bool) -> list[str]:
    """What a complete sample needs and never arrived (named for the user), from whether each arrived (or, for
    the battery, was given; for the setpoint, is not needed)."""
    out = []
    if not attitude:
        out.append("ATTITUDE")
    if not motors:
        out.append("SERVO_OUTPUT_RAW (port 0: the motor outputs)")
    if not battery:
        out.append("a battery voltage (SYS_STATUS or BATTERY_STATUS; or give --battery-voltage)")
    if not setpoint:
        out.append("ATTITUDE_TARGET (the attitude setpoint the model needs)")
    return out


def rate_of(intervals):
    """The rate (Hz) of the median of the last ATTITUDE `intervals` (ms); None before `RATE_MIN_INTERVALS`."""
    if len(intervals) < RATE_MIN_INTERVALS:
        return None
    median = float(np.median(intervals))
    return 1000.0 / median if median > 0 else None
