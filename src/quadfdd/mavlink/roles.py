"""The canonical values each MAVLink message the live stream and the telemetry-log reader use carries, by
role (see `quadfdd.logs.raw`): one function per message type (`ROLE_DECODERS`), the one conversion of each
field for `quadfdd.mavlink.stream.SampleAssembler` and `quadfdd.logs.tlog`.

Messages used (common dialect): ``ATTITUDE`` (attitude and body rates), ``SERVO_OUTPUT_RAW`` (port 0: the
motors' PWM -> commands over `pwm_range`, default 1000..2000 µs), ``SYS_STATUS`` or ``BATTERY_STATUS``
(id 0: the battery voltage), ``HEARTBEAT`` from an autopilot (armed), ``EXTENDED_SYS_STATE`` (landed),
ArduPilot's ``ESC_TELEMETRY_1_TO_4`` (rotor speeds of up to four motors) and ``ATTITUDE_TARGET`` (the
attitude setpoint as ZYX Euler angles).
"""

from __future__ import annotations

from operator import attrgetter

from quadfdd.core.errors import QuadfddError
from quadfdd.logs.conversions import RPM_TO_RAD_S, pwm_to_unit, quaternion_to_euler
from quadfdd.mavlink.systems import heartbeat_is_autopilot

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
