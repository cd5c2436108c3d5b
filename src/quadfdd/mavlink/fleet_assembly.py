"""The sample assembly of a fleet in arrays: every system id's `SampleAssembler` state, assembled in the one
compiled call a datagram that admits its rows (`quadfdd.mavlink.assembly_compiled.feed_rows`, numba), and per
vehicle a view that answers what a `SampleAssembler` answers (`ArrayAssembler`: counts, rate, what is missing).

`quadfdd.mavlink.vehicles.Vehicles` uses them where numba is installed and its assembler is a plain
`SampleAssembler` with a `MotorLag`; the `SampleAssembler` objects stay the reference (and the path without
numba): `tests/test_stream_paths.py` holds both equal, sample for sample and count for count.
A datagram parsed by the compiled scan brings its rows and bytes (`quadfdd.mavlink.wire.Parsed`: the fields are
read from the bytes); any other list of messages gets its rows and its values here (`values_of`).
"""

from __future__ import annotations

import re
from collections import Counter

import numpy as np

from quadfdd.logs.conversions import RPM_TO_RAD_S
from quadfdd.mavlink import assembly_compiled as ac
from quadfdd.mavlink.fleet_links import rows_of
from quadfdd.mavlink.links_compiled import F2
from quadfdd.mavlink.roles import (
    CLOCK_RESET_MS,
    DEFAULT_PWM_RANGE,
    LOST_PERIODS,
    RATE_MIN_INTERVALS,
    RATE_WINDOW,
    check_vehicle,
    missing_for,
    no_setpoint_error,
    rate_of,
)

#: per message type assembled, its code (`assembly_compiled`) and its fields (name, or name and count of an array)
#: in the order of its values
FIELDS = {
    "ATTITUDE": (ac.ATTITUDE, ("time_boot_ms", "yaw", "pitch", "roll", "yawspeed", "pitchspeed", "rollspeed")),
    "SERVO_OUTPUT_RAW": (ac.SERVO, ("time_usec", "port", *(f"servo{i}_raw" for i in range(1, 17)))),
    "SYS_STATUS": (ac.SYS_STATUS, ("voltage_battery",)),
    "BATTERY_STATUS": (ac.BATTERY_STATUS, ("id", ("voltages", 10))),
    "HEARTBEAT": (ac.HEARTBEAT, ("type", "autopilot", "base_mode")),
    "EXTENDED_SYS_STATE": (ac.EXTENDED_SYS_STATE, ("landed_state",)),
    "ESC_TELEMETRY_1_TO_4": (ac.ESC, (("rpm", 4),)),
    "ATTITUDE_TARGET": (ac.TARGET, ("time_boot_ms", ("q", 4))),
}
KIND_NAMES = {code: name for name, (code, _) in FIELDS.items()}
_CODES = {"B": (ac.U8, 1), "H": (ac.U16, 2), "I": (ac.U32, 4), "f": (ac.F32, 4)}


def values_of(messages) -> np.ndarray:
    """The values (`FIELDS`' columns) of each message assembled in `messages`, decoded elsewhere (pymavlink, or
    the light decoder's messages without their datagram's rows): what `feed_rows` reads from the bytes."""
    values = np.zeros((len(messages), ac.N_VALUES))
    for i, msg in enumerate(messages):
        entry = FIELDS.get(msg.get_type())
        if entry is None:
            continue
        k, row = 0, values[i]
        for field in entry[1]:
            if type(field) is tuple:
                items = list(getattr(msg, field[0]))[:field[1]]
                row[k:k + len(items)] = items
                k += field[1]
            else:
                row[k] = getattr(msg, field, 0) or 0  # a channel not sent (None, or no such field) is 0
                k += 1
    return values


def payload_layout(decoder) -> tuple[np.ndarray, np.ndarray]:
    """``(kind_of, layout)``: per message id its `assembly_compiled` code, and per code (offset, type code) of each
    of its fields in the payload, read from the decoder's dialect."""
    from pymavlink.dialects.v20 import ardupilotmega as dialect

    kind_of = np.zeros(max(decoder.kinds) + 1, np.int64)
    layout = np.zeros((ac.N_KIND, ac.N_VALUES, 2), np.int64)
    for name, (code, fields) in FIELDS.items():
        msgid = decoder.id_of(name)
        kind_of[msgid] = code
        cls = dialect.mavlink_map[msgid]
        fmt = cls.unpacker.format
        types = dict(zip(cls.ordered_fieldnames, re.findall(r"\d*([a-zA-Z?])", fmt.decode() if isinstance(fmt, bytes)
                                                                                   else fmt)))
        k = 0
        for field in fields:
            field, count = field if type(field) is tuple else (field, 1)
            kind, size = _CODES[types[field]]
            at = decoder.offset(name, field)
            for j in range(count):
                layout[code, k] = at + j * size, kind
                k += 1
    return kind_of, layout


class AssemblyArrays:
    """Every system id's assembler state (see `quadfdd.mavlink.assembly_compiled`), copies of `prototype`, and the
    call that admits and assembles a datagram's rows with the links `links` (`LinkArrays`)."""

    def __init__(self, prototype, links, decoder):
        self.prototype, self.links = prototype, links
        n = self.n_motors = prototype.n_motors
        lo, hi = prototype.pwm_range or DEFAULT_PWM_RANGE
        assumed = prototype.battery_voltage
        self.consts_i = np.array([n, prototype.needs_setpoint, assumed is not None, RATE_MIN_INTERVALS,
                                  CLOCK_RESET_MS, *links.not_vehicle], np.int64)
        self.consts_f = np.array([lo, hi, 0.0 if assumed is None else assumed, prototype.motor_model.k_omega,
                                  1000.0 * prototype.setpoint_hold_s, 1000.0 * prototype.setpoint_wait_s, LOST_PERIODS,
                                  RPM_TO_RAD_S, 2.0 * np.pi, *links.rules], np.float64)
        kind_of, self.layout = payload_layout(decoder)
        self.ids = np.stack([links.code_of, kind_of])
        self.ints = np.zeros((256, ac.N_INTS), np.int64)
        for column in (ac.STAMP_ATTITUDE, ac.STAMP_TARGET, ac.STAMP_SERVO, ac.SETPOINT_MS, ac.FIRST_COMPLETE_MS,
                       ac.JUMP_MS):
            self.ints[:, column] = -1
        self.floats = np.zeros((256, ac.N_FLOATS))
        self.rings = np.zeros((256, 1 + ac.N_AGED, RATE_WINDOW))
        self.decay = np.full((3, ac.DECAY_SLOTS), np.nan)
        self.decay[2, 0] = 0.0
        self.out = np.zeros(ac.N_OUT)
        self.scratch = np.zeros((64, ac.N_VALUES))  # the values of a datagram's rows read from its bytes
        self.no_bytes = np.frombuffer(b"", np.uint8)  # read-only as a datagram's bytes are: one compiled version
        self._keys = ("t", "psi", "theta", "phi", "r", "q", "p", *(f"V{i}" for i in range(1, n + 1)),
                      *(f"Omega{i}" for i in range(1, n + 1)), "battery_v")
        self._call = ac.feed_rows
        self.refresh()
        # compiled (or loaded from numba's cache) now, a stream's start, not at its first datagram
        self.feed([], np.zeros((0, F2 + 1), np.int64), None, self.scratch, 0, np.nan, 0)  # no rows (F2: the last column)

    def refresh(self) -> None:
        """Take the links' arrays again (after they grew: `LinkArrays.grow`, a new address's `slot_of`)."""
        links = self.links
        # `feed_rows`' arguments after the datagram's: the layouts, the links' arrays, the assembly's
        self._static = (self.layout, self.ids, links.systems, links.components, links.tracks, links.last_time,
                        links.seen, links.hits, links.meta, self.consts_i, self.consts_f, self.ints, self.floats,
                        self.rings, self.decay, self.out)

    def feed(self, messages, rows, buf, values, start, now, slot, resume=ac.FRESH, system=0):
        """Admit and assemble ``messages[start:]`` (their `rows`; the datagram's bytes `buf` where the rows point,
        else None and their `values`) up to the first sample: ``(its row, (system, sample))``, else ``(len,
        last)`` with the system of the last message when it was admitted (else 0)."""
        value, i = 0.0, start
        if buf is None:
            buf = self.no_bytes
        else:  # the values read from the bytes into a scratch table
            if rows.shape[0] > self.scratch.shape[0]:
                self.scratch = np.zeros((2 * rows.shape[0], ac.N_VALUES))
            values = self.scratch
        while True:
            i, status, system = self._call(rows, i, now, slot, resume, system, value, buf, values, *self._static)
            if status == ac.SAMPLE:
                return i, (system, self.sample())
            if status == ac.END:
                return i, system
            if status == ac.GROW:
                self.links.grow()
                self.refresh()
                resume = ac.FRESH
            elif status == ac.CHECK:  # the vehicle's first autopilot HEARTBEAT: its kind checked
                check_vehicle(messages[i], self.n_motors)
                resume = ac.CHECKED
            elif status == ac.DECAY:  # numpy's exp, as the motor model steps
                value = self.prototype.motor_model.decay(float(self.out[ac.OUT_DT]))
                resume = ac.DECAYED
            else:
                raise no_setpoint_error(self.prototype.setpoint_wait_s, int(self.ints[system, ac.NO_SETPOINT_YET]))

    def sample(self) -> dict:
        """The sample in `out`, as `SampleAssembler` gives it."""
        out = self.out.tolist()
        sample = dict(zip(self._keys, out))
        if not out[ac.OUT_MEASURED_BATTERY]:
            sample["battery_v"] = self.prototype.battery_voltage
        armed, landed = out[ac.OUT_ARMED], out[ac.OUT_LANDED]
        sample["armed"] = None if armed < 0 else armed == 1.0
        sample["landed"] = None if landed < 0 else landed == 1.0
        sample["repaired"] = out[ac.OUT_REPAIRED] == 1.0
        if out[ac.OUT_REFS]:
            sample["psi_ref"], sample["theta_ref"], sample["phi_ref"] = out[ac.OUT_PSI_REF:ac.OUT_PHI_REF + 1]
        return sample


class ArrayAssembler:
    """One vehicle's assembler in `AssemblyArrays`, answering what its `SampleAssembler` answers (``counts``,
    ``received``, ``n_skipped``, ``rate_hz``, ``missing``, ``estimated``; ``add`` of one admitted message)."""

    def __init__(self, arrays: AssemblyArrays, system: int):
        self.arrays, self.system = arrays, system
        proto = arrays.prototype
        self.n_motors, self.battery_voltage, self.needs_setpoint = proto.n_motors, proto.battery_voltage, \
            proto.needs_setpoint

    @property
    def counts(self) -> Counter:
        row = self.arrays.ints[self.system]
        return Counter({name: int(row[ac.COUNTS + k]) for k, name in enumerate(ac.COUNT_NAMES) if row[ac.COUNTS + k]})

    @property
    def received(self) -> Counter:
        row = self.arrays.ints[self.system]
        return Counter({name: int(row[ac.RECEIVED + code]) for code, name in KIND_NAMES.items() if row[ac.RECEIVED + code]})

    @property
    def n_skipped(self) -> int:
        return int(self.arrays.ints[self.system, ac.NON_FINITE])

    @property
    def rate_hz(self):
        n = self.arrays.ints[self.system, ac.RING_N + ac.RATE_RING]
        return rate_of(self.arrays.rings[self.system, ac.RATE_RING, :n])

    def _has(self, role) -> bool:
        return bool(self.arrays.ints[self.system, ac.HAS + role])

    def missing(self) -> list[str]:
        return missing_for(self.arrays.ints[self.system, ac.RECEIVED + ac.ATTITUDE] > 0, self._has(ac.MOTORS),
                           self._has(ac.BATTERY) or self.battery_voltage is not None,
                           not self.needs_setpoint or self._has(ac.SETPOINT))

    @property
    def estimated(self) -> list[str]:
        return [] if self._has(ac.ESC_ROLE) else [f"Omega{i}" for i in range(1, self.n_motors + 1)]

    def add(self, msg):
        return self.add_type(msg, msg.get_type())

    def add_type(self, msg, kind):
        """`SampleAssembler.add_type` of one message its link admitted."""
        messages = [msg]
        _, got = self.arrays.feed(messages, rows_of(messages), None, values_of(messages), 0, np.nan, 0, ac.ADMITTED,
                                  self.system)
        return got[1] if type(got) is tuple else None
