"""A live MAVLink stream -> canonical samples, one per ATTITUDE message of one vehicle.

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

Each sample is a dict with the columns of a `FlightLog` frame: ``t`` (s on the autopilot's clock: the
ATTITUDE's time_boot_ms, not the arrival time), ``psi theta phi`` and the body rates ``r q p``, ``V1..Vn``
(command × battery voltage), ``Omega1..Omegan`` (ESC telemetry, else the first-order `MotorLag` stepped
sample by sample), ``battery_v``, ``armed`` and ``landed`` (None until a message has told), and the
setpoints while a recent ATTITUDE_TARGET is held (see `SampleAssembler`). A sample is emitted only once
the motor outputs and the battery voltage are known.

What a real link does to the stream is measured, not hidden (`Link`, `SampleAssembler`, and
`SampleStream.summary`):

- one vehicle: the first autopilot heard (a HEARTBEAT from component 1 whose autopilot is not
  MAV_AUTOPILOT_INVALID) or the system id given; other systems, the vehicle's other components (a gimbal
  sending ATTITUDE) and everything before that HEARTBEAT are ignored and counted;
- packets that fail their CRC or framing (``undecodable``) and valid packets of unknown message ids
  (``unknown``) are counted; so are the vehicle's packets missing from its sequence numbers (``lost``,
  which includes its packets that failed their CRC) and those received twice (``duplicates``: a number
  not ahead of the last one, with the same bytes, within the last 255 packets; dropped);
- a time-stamped message (ATTITUDE, ATTITUDE_TARGET, SERVO_OUTPUT_RAW) older than, or as old as, the last
  one of its kind is dropped (``out_of_order``), so samples are in the autopilot's time order; so is an
  ATTITUDE more than `CLOCK_RESET_MS` ahead of the last one until the next one goes on from it (a long gap:
  its clock jumped) rather than from the last (one damaged time stamp, which would otherwise be taken for
  the clock, and the samples after it for a restarted one); two
  ATTITUDE in a row more than `CLOCK_RESET_MS` behind are a restarted clock (a reboot,
  ``clock_restarts``): the time goes on from the last sample's; a time_boot_ms that wraps past 2**32 ms
  (``clock_wraps``) goes on too;
- a message whose values are not finite (NaN or inf angles, rates, setpoint) is dropped
  (``non_finite``): it would otherwise poison the yaw and roll unwrapping of every later sample;
- the sample rate is the median of the last `RATE_WINDOW` intervals between ATTITUDE time stamps
  (`SampleAssembler.rate_hz`), robust to jitter and lost packets;
- a sample whose motor outputs, battery voltage, setpoint or ESC telemetry were last received longer ago
  than `LOST_PERIODS` times that message's own interval (the median of its last intervals, on the
  autopilot's clock: an update the link lost) holds a value that was not measured for it: it is marked
  ``repaired`` (``stale``), as an offline reader marks the rows it interpolates across a lossy stream's
  missing packets, and is not scored.
"""

from __future__ import annotations

from collections import Counter, deque
from math import isfinite

import numpy as np

from quadfdd.core.errors import QuadfddError, require
from quadfdd.logs.conversions import nearest_turn
from quadfdd.mavlink.link import Link
from quadfdd.mavlink.receive import SampleStream, recorded_stream
from quadfdd.mavlink.roles import (
    AGED_ROLES,
    CLOCK_RESET_MS,
    FLAG_ROLES,
    LOST_PERIODS,
    MESSAGES,
    RATE_MIN_INTERVALS,
    RATE_WINDOW,
    ROLE_DECODERS,
    ROLE_OF,
    SETPOINT_HOLD_S,
    SETPOINT_WAIT_S,
    UINT32,
    attitude_values,
    check_motor_count,
    check_vehicle,
    missing_for,
    no_setpoint_error,
    rate_of,
)
from quadfdd.mavlink.vehicles import Vehicles
from quadfdd.vehicle.motor import MotorLag

_HALF_UINT32 = UINT32 // 2
#: the time stamp of each time-stamped message type the assembler orders
STAMP_FIELDS = {"ATTITUDE": "time_boot_ms", "ATTITUDE_TARGET": "time_boot_ms", "SERVO_OUTPUT_RAW": "time_usec"}

class SampleAssembler:
    """Assembles canonical samples from one vehicle's MAVLink messages, keeping the latest value of each
    role.

    Time-stamped messages older than the last of their kind are dropped; the attitude setpoint of the
    last ATTITUDE_TARGET is used for the samples within `setpoint_hold_s` after it (autopilot time).

    Parameters
    ----------
    n_motors : int
    pwm_range : (float, float) or None
        PWM µs mapped to commands 0 and 1; default 1000..2000.
    motor_model : MotorLag or None
        Estimates rotor speeds when no ESC telemetry arrives; default `MotorLag()`.
    battery_voltage : float or None
        Assumed battery voltage (V) while the stream reports none.
    needs_setpoint : bool
        Withhold the samples without a held setpoint (a model scoring angle − setpoint needs it);
        raise a QuadfddError when no ATTITUDE_TARGET has arrived `setpoint_wait_s` after the first
        otherwise complete sample.
    setpoint_hold_s, setpoint_wait_s : float

    Attributes
    ----------
    counts : collections.Counter
        ``non_finite``, ``out_of_order``, ``clock_restarts``, ``clock_wraps``, ``stale`` (samples holding a value
        the link lost: marked repaired), ``incomplete`` (ATTITUDE before the motor outputs and the
        battery voltage were known), ``no_setpoint_yet``, ``stale_setpoint`` (samples withheld while
        waiting for a setpoint), ``samples``.
    received : collections.Counter
        Messages used, by type.
    """

    def __init__(self, n_motors: int = 4, pwm_range=None, motor_model=None, battery_voltage=None, *,
                 needs_setpoint: bool = False, setpoint_hold_s: float = SETPOINT_HOLD_S,
                 setpoint_wait_s: float = SETPOINT_WAIT_S):
        check_motor_count(n_motors)
        self.n_motors = n_motors
        self.pwm_range = pwm_range
        self.motor_model = motor_model or MotorLag()
        self.battery_voltage = battery_voltage
        self.needs_setpoint = needs_setpoint
        self.setpoint_hold_s = setpoint_hold_s
        self.setpoint_wait_s = setpoint_wait_s
        self.latest: dict[str, dict] = {}
        # the counts of every message and sample as plain numbers (a Counter's increment costs three times a
        # dict's); `counts` and `received` are their Counters
        self._counts = Counter()
        self._samples = self._stale = 0
        self._received: dict[str, int] = {}
        self._stamps: dict[str, int] = {}  # the last time stamp of each time-stamped message type
        self._setpoint_ms = None  # autopilot time of the held setpoint
        self._first_complete_ms = None
        self._intervals: deque = deque(maxlen=RATE_WINDOW)
        self._offset_ms = 0  # added to the autopilot's clock after it restarted, so that time goes on
        self._behind = 0  # ATTITUDE messages in a row far behind the last one
        self._jump_ms = None  # the time stamp of a dropped ATTITUDE far ahead of the last one
        self._last = None  # (t, psi, phi, omegas, volts) of the previous sample
        self._attitude_ms = None  # the last ATTITUDE's time (ms, the restarted clock's offset added)
        self._ages = {role: _Age() for role in AGED_ROLES}
        self._aged = tuple(self._ages.items())  # (role, its _Age) in the order of AGED_ROLES
        # per message type read, what its message takes, found once (one look-up a message): its decoder, its one
        # role (None: ATTITUDE's two, its values as a tuple), whether its values are checked finite, its time stamp's
        # field, its role's age
        self._kinds = {kind: (attitude_values if kind == "ATTITUDE" else values_of, ROLE_OF.get(kind),
                              ROLE_OF.get(kind) not in FLAG_ROLES, STAMP_FIELDS.get(kind), self._ages.get(ROLE_OF.get(kind)))
                       for kind, values_of in ROLE_DECODERS.items()}
        self._columns = ([f"V{i}" for i in range(1, n_motors + 1)], [f"Omega{i}" for i in range(1, n_motors + 1)])
        #: the columns of a sample before ``repaired``, in their order
        self._keys = ("t", "psi", "theta", "phi", "r", "q", "p", *self._columns[0], *self._columns[1], "battery_v",
                      "armed", "landed")

    def compiles(self) -> bool:
        """Whether copies of this assembler may be assembled by compiled code
        (`quadfdd.mavlink.fleet_assembly`): a `SampleAssembler` itself, not fed yet, with a `MotorLag` (another
        motor model is Python's to step)."""
        return (type(self) is SampleAssembler and type(self.motor_model) is MotorLag and not self.latest
                and not self._received and not self._counts and self._last is None)

    @property
    def counts(self) -> Counter:
        """What the assembler dropped, withheld and assembled (a copy; see the class's attributes)."""
        counts = Counter(self._counts)
        for key, n in (("stale", self._stale), ("samples", self._samples)):
            if n:
                counts[key] = n
        return counts

    @property
    def received(self) -> Counter:
        """Messages used, by type (a copy)."""
        return Counter(self._received)

    @property
    def n_skipped(self) -> int:
        """Messages dropped for non-finite values."""
        return self._counts["non_finite"]

    @property
    def rate_hz(self) -> float | None:
        """The median rate of the last ATTITUDE messages (their own time stamps); None before
        `RATE_MIN_INTERVALS` intervals."""
        return rate_of(self._intervals)

    def add(self, msg) -> dict | None:
        """Take one message; return a sample when it is an ATTITUDE and the sample is complete."""
        return self.add_type(msg, msg.get_type())

    def add_type(self, msg, kind: str) -> dict | None:
        """`add` of `msg` whose type (``get_type()``) is `kind`, already known to the caller."""
        entry = self._kinds.get(kind)  # dispatched by type: a message no role reads costs one look-up
        if entry is None:
            return None
        values_of, role, checked, stamp, age = entry
        if role is None:  # ATTITUDE
            values = values_of(msg)
            if not all(map(isfinite, values)):
                self._counts["non_finite"] += 1
                return None
            return self._add_attitude(msg, values)
        decoded = values_of(msg, self.n_motors, self.pwm_range)
        if not decoded:
            return None
        values = decoded[role]
        if checked and not all(map(isfinite, values.values())):
            self._counts["non_finite"] += 1
            return None
        if stamp is not None:  # dropped when not newer than the last of its type (a stamp of 0 is not a time)
            now = getattr(msg, stamp)
            if now:
                stamps = self._stamps
                last = stamps.get(kind)
                if last is not None and not 0 < (now - last) % UINT32 < _HALF_UINT32:  # time_usec (uint32) wraps
                    self._counts["out_of_order"] += 1
                    return None
                stamps[kind] = now
        received = self._received
        n = received.get(kind)
        if n is None:
            if kind == "HEARTBEAT":
                check_vehicle(msg, self.n_motors)
            received[kind] = 1
        else:
            received[kind] = n + 1
        if role == "setpoint":
            self._setpoint_ms = msg.time_boot_ms or self._stamps.get("ATTITUDE", 0)
        self.latest[role] = values
        if age is not None:
            age.update(self._attitude_ms)
        return None

    def _add_attitude(self, msg, values) -> dict | None:
        """An ATTITUDE (its `attitude_values`, finite): the sample it completes, or None."""
        ms = msg.time_boot_ms
        if not self._attitude_in_order(ms):
            self._counts["out_of_order"] += 1
            return None
        received = self._received
        received["ATTITUDE"] = received.get("ATTITUDE", 0) + 1
        self._attitude_ms = now = ms + self._offset_ms
        latest = self.latest
        motors = latest.get("motors")
        battery = latest.get("battery")
        battery = self.battery_voltage if battery is None else battery["battery_v"]
        if motors is None or battery is None:
            self._counts["incomplete"] += 1
            return None
        t = now / 1000.0
        psi, theta, phi, r, q, p = values
        volts = [u * battery for u in motors.values()]  # the motors' commands in motor order
        last, esc = self._last, latest.get("esc")
        if last is not None:  # keep yaw and roll continuous through ±180°
            psi, phi = nearest_turn(float(psi), last[1]), nearest_turn(float(phi), last[2])
        if esc is not None:  # measured rotor speeds
            omega = [esc[name] for name in self._columns[1]]
        elif last is None:
            omega = self.motor_model.steady_speed(volts).tolist()
        else:  # the previous sample's voltages were held until now (zero-order hold, as MotorLag.simulate)
            omega = self.motor_model.step(last[3], last[4], max(t - last[0], 0.0))  # all motors in one step
        armed, landed = latest.get("armed"), latest.get("landed")
        sample = dict(zip(self._keys, (t, psi, theta, phi, r, q, p, *volts, *omega,
                                       battery, None if armed is None else armed["armed"],
                                       None if landed is None else landed["landed"])))
        self._last = (t, psi, phi, omega, volts)  # also for a withheld sample: the motor lag and the unwrapping
        repaired = False  # follow every ATTITUDE
        for role, age in self._aged:  # as any(): the roles after the first stale one keep their fresh mark
            if role not in latest:
                continue
            if age.fresh:  # received since the previous ATTITUDE: never stale (a gap of ATTITUDE is not its own)
                age.fresh = False
            elif age.stale(now):
                repaired = True
                self._stale += 1
                break
        sample["repaired"] = repaired
        setpoint = latest.get("setpoint")
        if (setpoint is not None and self._setpoint_ms is not None
                and (ms - self._setpoint_ms) % UINT32 <= 1000.0 * self.setpoint_hold_s):  # across a wrap too
            sample["psi_ref"] = nearest_turn(float(setpoint["psi_ref"]), float(psi))
            sample["theta_ref"] = setpoint["theta_ref"]
            sample["phi_ref"] = nearest_turn(float(setpoint["phi_ref"]), float(phi))
        elif self.needs_setpoint:
            return self._withheld(ms)
        self._samples += 1
        return sample

    def _attitude_in_order(self, now) -> bool:
        """False for an ATTITUDE (its time stamp `now`) not newer than the last one (0 passes when it wraps);
        keeps the intervals for the rate, and follows a wrapped or restarted clock."""
        last = self._stamps.get("ATTITUDE")
        if last is not None:
            ahead = (now - last) % UINT32
            if ahead >= _HALF_UINT32 and last - now > CLOCK_RESET_MS:
                self._behind += 1
                if self._behind == 2:  # not one late packet: the autopilot's clock started again
                    self._restart_clock(now, last)
                    return True
            else:
                self._behind = 0
            if ahead == 0 or ahead >= _HALF_UINT32:
                return False
            if ahead > CLOCK_RESET_MS:  # far ahead: a clock that jumped (a long gap) or one damaged time stamp
                jump = self._jump_ms
                if jump is None or not 0 < (now - jump) % UINT32 <= CLOCK_RESET_MS:
                    self._jump_ms = now  # dropped: the next ATTITUDE tells, by going on from it or from `last`
                    return False
                ahead = (now - jump) % UINT32  # the clock did jump: it goes on from here
            self._jump_ms = None
            self._intervals.append(ahead)
            if now < last:  # time_boot_ms (uint32 ms) wrapped: the time goes on past 2**32 ms
                self._offset_ms += UINT32
                self._counts["clock_wraps"] += 1
        self._stamps["ATTITUDE"] = now
        return True

    def _restart_clock(self, now, last):
        """Go on from a restarted autopilot clock (a reboot): its time continues one sample period after
        the last sample's; the other time stamps and the held setpoint are of the old clock."""
        period = float(np.median(self._intervals)) if self._intervals else 0.0
        self._offset_ms += last - now + period
        self._stamps = {"ATTITUDE": now}
        self._setpoint_ms = None
        self._jump_ms = None
        self.latest.pop("setpoint", None)
        self._behind = 0
        self._counts["clock_restarts"] += 1

    def _withheld(self, ms):
        if "setpoint" in self.latest:
            self._counts["stale_setpoint"] += 1
            return None
        self._counts["no_setpoint_yet"] += 1
        if self._first_complete_ms is None:
            self._first_complete_ms = ms
        elif ms - self._first_complete_ms > 1000.0 * self.setpoint_wait_s:
            raise no_setpoint_error(self.setpoint_wait_s, self._counts["no_setpoint_yet"])
        return None

    def missing(self) -> list[str]:
        """What a complete sample needs and never arrived (named for the user)."""
        return missing_for("ATTITUDE" in self._received, "motors" in self.latest,
                           "battery" in self.latest or self.battery_voltage is not None,
                           not self.needs_setpoint or "setpoint" in self.latest)

    @property
    def estimated(self) -> list[str]:
        """Columns computed rather than measured (rotor speeds without ESC telemetry)."""
        return [] if "esc" in self.latest else [f"Omega{i}" for i in range(1, self.n_motors + 1)]


def _median(values) -> float:
    """numpy's median of a few numbers (the mean of the middle two of an even count), without numpy's
    overhead on a short deque."""
    ordered = sorted(values)
    half = len(ordered) // 2
    return float(ordered[half]) if len(ordered) % 2 else (ordered[half - 1] + ordered[half]) / 2.0


class _Age:
    """When one role was last received, on the autopilot's clock (the last ATTITUDE's time), and its
    usual interval (median of its last intervals, recomputed every `RATE_MIN_INTERVALS` of them)."""

    __slots__ = ("last", "intervals", "median", "fresh", "_new")

    def __init__(self):
        self.last = None
        self.intervals: deque = deque(maxlen=RATE_WINDOW)
        self.median = None
        self.fresh = False  # received since the last ATTITUDE
        self._new = 0

    def update(self, now_ms) -> None:
        self.fresh = True
        last = self.last
        if now_ms is None or last is not None and now_ms <= last:  # several in one ATTITUDE interval: one update
            return
        if last is not None:
            self.intervals.append(now_ms - last)
            self._new += 1
            if self._new >= RATE_MIN_INTERVALS or self.median is None and len(self.intervals) >= RATE_MIN_INTERVALS:
                self.median, self._new = _median(self.intervals), 0
        self.last = now_ms

    def stale(self, now_ms) -> bool:
        """Whether the value held by the ATTITUDE at `now_ms`, not received since the previous one (`fresh`),
        is older than `LOST_PERIODS` of its intervals."""
        if self.median is None or self.last is None or now_ms is None:
            return False
        return now_ms - self.last > LOST_PERIODS * self.median


def mavlink_samples(url: str = "udpin:127.0.0.1:14550", *, timeout: float = 5.0, first_timeout=None,
                    max_samples=None,
                    n_motors: int = 4, pwm_range=None, motor_model=None, battery_voltage=None, system=None,
                    needs_setpoint: bool = False, setpoint_wait_s: float = SETPOINT_WAIT_S, vehicles=None):
    """Canonical samples of one vehicle from a live MAVLink stream, as they arrive.

    The connection is opened (the UDP port bound) when this function is called; the returned
    `SampleStream` then yields one dict per ATTITUDE message (see the module docstring).

    Parameters
    ----------
    url : str
        A pymavlink connection string: ``udpin:HOST:PORT`` listens, ``udpout:``, ``tcp:``, a serial
        device...; or a MAVLink telemetry log (.tlog), read as the stream it recorded, to its end.
    timeout : float
        Stop when no message has arrived for this long (s) of waiting.
    first_timeout : float or None
        The wait for the first message (s); default `timeout`.
    max_samples : int or None
        Stop after this many samples.
    system : int or None
        The vehicle's system id; default the first autopilot heard.
    needs_setpoint, setpoint_wait_s
        See `SampleAssembler`.
    vehicles : collection of int, or "all", optional
        Several vehicles (`mavlink_vehicles.Vehicles`): the stream yields (system, sample).

    Raises
    ------
    QuadfddError
        The connection cannot be opened, or (while iterating) no message at all arrived in `timeout` s,
        or no setpoint arrived for a model that needs one.
    """
    mavutil = require("pymavlink.mavutil", "logs")
    for name, value in (("timeout", timeout), ("first_timeout", first_timeout)):
        if not (isinstance(value, (int, float)) and value > 0) and (value is not None or name == "timeout"):
            raise QuadfddError(f"{name} must be a positive number of seconds, got {value!r}")
    link = Link(system)
    assembler = SampleAssembler(n_motors, pwm_range, motor_model, battery_voltage, needs_setpoint=needs_setpoint,
                                setpoint_wait_s=setpoint_wait_s)
    if vehicles is not None:  # one router stands for the link and the assembler of every vehicle
        link = assembler = Vehicles(vehicles, assembler)
    recorded = recorded_stream(url)
    try:
        conn = mavutil.mavlogfile(str(url)) if recorded else mavutil.mavlink_connection(url)
    except Exception as exc:  # pymavlink raises socket, serial and value errors alike
        raise QuadfddError(f"cannot open the MAVLink connection {url!r}: {exc}") from None
    stream = SampleStream(conn, url, assembler, timeout, max_samples, link, recorded=recorded, wanted=MESSAGES)
    stream.first_timeout = timeout if first_timeout is None else first_timeout
    return stream
