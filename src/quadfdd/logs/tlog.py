"""MAVLink telemetry log (.tlog) -> RawLog of one vehicle, with the same message decoding as the live stream.

A .tlog is what a ground station records: each MAVLink packet preceded by its arrival time (µs since
1970, big-endian). That is the ground station's clock, which a buffered or delayed link bunches up: the
clock used is the autopilot's, as the live stream's (ATTITUDE and ATTITUDE_TARGET ``time_boot_ms``,
SERVO_OUTPUT_RAW ``time_usec``; a message without a stamp takes the last ``time_boot_ms`` before it), t = 0
at the vehicle's first stamp; its wraps and resets (a reboot) are undone as in the other logs. The
messages used are those of `quadfdd.mavlink.stream`.

The file is read packet by packet (memory-mapped, never held whole): the packets of the messages
used are checked against their CRC and decoded, the others are skipped by their length. Packets are
split by MAVLink system id (one vehicle each) and only the autopilot component of a system is read
(`quadfdd.mavlink.systems`: a gimbal's ATTITUDE is not the vehicle's). A log holding several
vehicles is read for the one `system` names; without it, it is refused with the systems listed.
"""

from __future__ import annotations

import mmap
import struct
from array import array
from collections import defaultdict
from pathlib import Path

import numpy as np

from quadfdd.core.errors import QuadfddError, UsageError, require
from quadfdd.logs.conversions import continuous_angle
from quadfdd.logs.raw import RawLog, Stream, rebase
from quadfdd.logs.timeline.repairs import repair
from quadfdd.logs.timeline.timebase import (
    clock_note,
    damaged_stamp_note,
    last_state_per_time,
    plausible_order,
    unwrap_clocks,
)
from quadfdd.mavlink.roles import MAX_SERVO_CHANNELS, MESSAGES, check_motor_count, decode
from quadfdd.mavlink.systems import is_autopilot_component
from quadfdd.vehicle.frames import UNKNOWN, VehicleKind, mav_type_kind

EXPECTED = {
    "attitude": ["ATTITUDE"],
    "rates": ["ATTITUDE"],
    "motors": ["SERVO_OUTPUT_RAW"],
    "battery": ["SYS_STATUS", "BATTERY_STATUS"],
}
_SOURCES = {"attitude": "ATTITUDE", "rates": "ATTITUDE", "motors": "SERVO_OUTPUT_RAW",
            "battery": "SYS_STATUS/BATTERY_STATUS", "armed": "HEARTBEAT", "landed": "EXTENDED_SYS_STATE",
            "esc": "ESC_TELEMETRY_1_TO_4", "setpoint": "ATTITUDE_TARGET"}
STX_V1, STX_V2 = 0xFE, 0xFD
ARRIVAL = struct.Struct(">Q")  # the ground station's arrival time (µs since 1970) before each packet
MAVLINK_IFLAG_SIGNED = 0x01
SIGNATURE_LEN = 13


class MixedLogError(QuadfddError):
    """A telemetry log holding several vehicles, read without choosing one; `systems` describes them."""

    def __init__(self, message: str, systems: dict):
        super().__init__(message)
        self.systems = systems


#: the messages stamped with the autopilot's time since boot, and the field and its unit (s)
AUTOPILOT_STAMPS = {"ATTITUDE": ("time_boot_ms", 1e-3), "ATTITUDE_TARGET": ("time_boot_ms", 1e-3),
                    "SERVO_OUTPUT_RAW": ("time_usec", 1e-6)}


def autopilot_time(kind: str, msg) -> float | None:
    """The autopilot's time (s since boot) a message carries, or None (unstamped; a time_usec of 0 is
    "not set", a time_boot_ms of 0 the instant of boot)."""
    stamp = AUTOPILOT_STAMPS.get(kind)
    if stamp is None:
        return None
    value = getattr(msg, stamp[0], None)
    if value is None or (value == 0 and stamp[0] == "time_usec"):
        return None
    return value * stamp[1]


class _Collector:
    """Decoded values of one (system, component), role by role, in compact arrays, on the autopilot's
    clock: a message stamped with it (`AUTOPILOT_STAMPS`) at its own time, any other at the last
    ``time_boot_ms`` before it plus the time it arrived after that one, at most one interval of those
    stamps (the ground station's clock only measures that short step: it may be set back, or bunch
    packets in a buffered link); those before the first stamp wait for it."""

    def __init__(self):
        self.t: dict[str, array] = defaultdict(lambda: array("d"))
        self.at: dict[str, array] = defaultdict(lambda: array("d"))  # each sample's byte offset in the file
        self.values: dict[str, dict[str, array]] = defaultdict(dict)
        self.counts: dict[str, int] = defaultdict(int)
        self.heartbeat = None  # (type, autopilot) of its last HEARTBEAT
        self.clock = None  # (the last time_boot_ms, its arrival time), s
        self.period = 0.0  # the last interval between time_boot_ms stamps (s)
        self.early: list = []  # (roles, offset) before the first time_boot_ms

    def add(self, kind: str, msg, roles: dict, offset: int, arrival: float) -> None:
        self.counts[kind] += 1
        if kind == "HEARTBEAT":
            self.heartbeat = (msg.type, msg.autopilot)
        own = autopilot_time(kind, msg)
        if own is not None and AUTOPILOT_STAMPS[kind][0] == "time_boot_ms":
            if self.clock is not None and own > self.clock[0]:
                self.period = own - self.clock[0]
            self.clock = (own, arrival)
            for early_roles, early_offset in self.early:
                self._append(own, early_roles, early_offset)
            self.early.clear()
        t = own
        if t is None and self.clock is not None:
            lead = min(max(arrival - self.clock[1], 0.0), self.period)
            t = round(self.clock[0] + lead, 6)  # to the µs of the arrival stamps, not a float's last bit
        if t is None:
            if roles:
                self.early.append((roles, offset))
            return
        self._append(t, roles, offset)

    def _append(self, t: float, roles: dict, offset: int) -> None:
        for role, values in roles.items():
            self.t[role].append(t)
            self.at[role].append(offset)
            slot = self.values[role]
            if not slot:
                slot.update((k, array("d")) for k in values)
            for k, v in values.items():
                slot[k].append(v)


def read_tlog(path: Path, *, n_motors: int | None, pwm_range=None, system: int | None = None) -> RawLog:
    """Parse a MAVLink telemetry log into canonical streams of one vehicle (see the module docstring).

    Parameters
    ----------
    n_motors : int or None
        The motor outputs to read; None: those of the vehicle type its autopilot's HEARTBEAT names
        (`quadfdd.vehicle.frames.mav_type_kind`).
    system : int, optional
        The MAVLink system id of the vehicle to read; needed when the log holds several.

    Raises
    ------
    MixedLogError
        Several vehicles and no `system`; the message names them and what each sends.
    """
    require("pymavlink", "logs")
    from quadfdd.mavlink.wire import Decoder

    if n_motors is not None:
        check_motor_count(n_motors)
    decoder = Decoder(MESSAGES)
    wanted = decoder.decoded_ids
    by_source: dict[tuple[int, int], _Collector] = defaultdict(_Collector)
    n_checked = n_bad = n_resync = n_other = 0
    try:
        with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as data:
            size, p = len(data), 0
            while p + 16 <= size:
                stx = data[p + 8]
                if stx == STX_V1:
                    sysid, compid, msgid = data[p + 11], data[p + 12], data[p + 13]
                    total = 6 + data[p + 9] + 2
                elif stx == STX_V2:
                    if p + 18 > size:
                        break
                    length, iflags, sysid, compid = data[p + 9], data[p + 10], data[p + 13], data[p + 14]
                    msgid = data[p + 15] | (data[p + 16] << 8) | (data[p + 17] << 16)
                    total = 10 + length + 2 + (SIGNATURE_LEN if iflags & MAVLINK_IFLAG_SIGNED else 0)
                else:  # out of step: find the next packet start
                    p = _resync(data, p + 1)
                    n_resync += 1
                    continue
                end = p + 8 + total
                if end > size:
                    break  # the last packet is cut off
                if msgid not in wanted:
                    n_other += 1
                    p = end
                    continue
                n_checked += 1
                msg = decoder.decode(data, p + 8, total)  # checked by its CRC (with its CRC_EXTRA)
                if msg is None:
                    n_bad += 1
                    # the length was damaged too when the next packet does not start where it says
                    nxt = end + 8
                    p = end if nxt < size and data[nxt] in (STX_V1, STX_V2) else _resync(data, p + 1)
                    continue
                name = msg.get_type()
                decoded = decode(msg, n_motors=n_motors or _DECODED_MOTORS.get(name, MAX_SERVO_CHANNELS),
                                 pwm_range=pwm_range)
                (arrival,) = ARRIVAL.unpack_from(data, p)
                by_source[(sysid, compid)].add(name, msg, decoded, p, arrival * 1e-6)
                p = end
    except (OSError, ValueError) as exc:  # an empty file cannot be mapped; an unreadable one says why
        raise QuadfddError(f"{path.name}: cannot be read as a MAVLink telemetry log ({type(exc).__name__}: "
                           f"{exc})") from None
    n_good = n_checked - n_bad
    if n_good == 0:
        raise QuadfddError(
            f"{path.name}: no intact MAVLink message found ({n_bad} packet(s) failed their CRC); the file is not a "
            ".tlog or is corrupt")
    systems = _systems(by_source)
    chosen = _choose(path, systems, system)
    keys = [(s, comp) for (s, comp), c in by_source.items()
            if s == chosen and is_autopilot_component(comp, c.heartbeat)]
    sources = [by_source[k] for k in keys]
    vehicle = _vehicle(sources)
    n_motors = n_motors or vehicle.motors_to_read
    ignored = {f"{s}/{comp}": sum(c.counts.values()) for (s, comp), c in by_source.items() if (s, comp) not in keys}
    notes, repairs = [], []
    received = n_good / n_checked
    if n_bad:
        text = (f"{n_bad} of {n_checked} MAVLink packets of the messages read ({n_bad / n_checked:.1%}) failed their "
                "CRC and were skipped; the values between the packets that arrived are interpolated and those "
                "rows marked repaired")
        repairs.append(repair("crc", "tlog", None, None, n_bad, text))
        notes.append(text)
    if n_resync:
        notes.append(f"{n_resync} stretch(es) of bytes that are no MAVLink packet skipped")
    if ignored:
        notes.append("ignored (other vehicles or non-autopilot components, system/component: messages): "
                     + ", ".join(f"{k}: {v}" for k, v in sorted(ignored.items())))
    merged = _only_motors(_merge(sources), n_motors)
    t0 = min((float(t[0]) for t, _, _ in merged.values() if len(t)), default=0.0)
    merged = {role: (t - t0, at, values) for role, (t, at, values) in merged.items()}
    fixed, events = unwrap_clocks({role: t for role, (t, _, _) in merged.items()},
                                  {role: role not in ("armed", "landed") for role in merged},
                                  {role: at for role, (_, at, _) in merged.items()})
    for kind, role, _, before, after, shift in events:
        note = clock_note(kind, _SOURCES[role], before, after, shift)
        if note not in notes:
            notes.append(note)
            repairs.append(repair(kind, _SOURCES[role], before, after + shift, 1, note))
    merged = {role: (fixed[role], values) for role, (_, _, values) in merged.items()}
    streams = {}
    for role, (t, values) in merged.items():
        s = _stream(role, t, values, notes)
        if len(s):
            streams[role] = s
    rebase(streams, notes)
    lo, hi = pwm_range or (1000.0, 2000.0)
    notes.append(f"motor commands from SERVO_OUTPUT_RAW PWM normalised over {lo:g}..{hi:g} us")
    present = sorted({k for c in sources for k in c.counts})
    info = {"pwm_range": [lo, hi], "system": chosen, "systems": systems,
            "packets": {"checked": n_checked, "crc_failed": n_bad, "other": n_other}}
    return RawLog(path.name, "tlog", streams, EXPECTED, present, notes, info, repairs=repairs,
                  received_share=received, vehicle=vehicle)


#: without a motor count, every servo output is decoded (and the vehicle's kept); ESC telemetry 1-4 is
#: a quadrotor's
_DECODED_MOTORS = {"ESC_TELEMETRY_1_TO_4": 4}
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


def _vehicle(sources: list) -> VehicleKind:
    """What the autopilot's last HEARTBEAT says the vehicle is."""
    beat = next((c.heartbeat for c in sources if c.heartbeat is not None), None)
    if beat is None:
        return UNKNOWN
    return mav_type_kind(beat[0], "HEARTBEAT type", ardupilot_order=beat[1] == MAV_AUTOPILOT_ARDUPILOTMEGA)


def _only_motors(merged: dict, n_motors: int) -> dict:
    """The merged roles with the motor outputs u1..u`n_motors` (and ESC speeds only when they cover
    every motor)."""
    out = dict(merged)
    if "motors" in out:
        t, at, values = out["motors"]
        out["motors"] = (t, at, {f"u{i}": values[f"u{i}"] for i in range(1, n_motors + 1) if f"u{i}" in values})
    if "esc" in out and not all(f"Omega{i}" in out["esc"][2] for i in range(1, n_motors + 1)):
        del out["esc"]
    elif "esc" in out:
        t, at, values = out["esc"]
        out["esc"] = (t, at, {f"Omega{i}": values[f"Omega{i}"] for i in range(1, n_motors + 1)})
    return out


def _resync(data, p: int) -> int:
    """The position of the time stamp before the next byte at or after `p + 8` that can start a packet."""
    a, b = data.find(bytes([STX_V1]), p + 8), data.find(bytes([STX_V2]), p + 8)
    hits = [h for h in (a, b) if h >= 0]
    return min(hits) - 8 if hits else len(data)


def _systems(by_source: dict) -> dict:
    """{system id: {"components": [ids], "autopilot": [ids], "messages": {type: count}}} of the log."""
    out: dict[int, dict] = {}
    for (s, comp), c in sorted(by_source.items()):
        entry = out.setdefault(int(s), {"components": [], "autopilot": [], "messages": {}})
        entry["components"].append(int(comp))
        if is_autopilot_component(comp, c.heartbeat):
            entry["autopilot"].append(int(comp))
            for k, v in sorted(c.counts.items()):
                entry["messages"][k] = entry["messages"].get(k, 0) + v
    return out


def describe_systems(systems: dict) -> str:
    """"1 (ATTITUDE ×200, HEARTBEAT ×20, ...), 2 (...)": the vehicles of a log and what each sends."""
    return "; ".join(f"system {s} (" + (", ".join(f"{k} ×{v}" for k, v in e["messages"].items()) or "no autopilot")
                     + ")" for s, e in systems.items())


def _choose(path: Path, systems: dict, system) -> int:
    """The system to read: `system`, else the only vehicle (a system whose autopilot sent flight data)."""
    vehicles = [s for s, e in systems.items() if e["autopilot"] and set(e["messages"]) - {"HEARTBEAT"}]
    if system is not None:
        if int(system) not in systems or not systems[int(system)]["autopilot"]:
            raise UsageError(f"{path.name}: no vehicle with MAVLink system id {system}; the log holds "
                             f"{describe_systems(systems)}")
        return int(system)
    if len(vehicles) > 1:
        raise MixedLogError(f"{path.name} holds {len(vehicles)} vehicles (MAVLink systems "
                            f"{', '.join(map(str, vehicles))}): {describe_systems({s: systems[s] for s in vehicles})}; "
                            "choose one with --system N (system=N)", systems)
    if vehicles:
        return vehicles[0]
    return next((s for s, e in systems.items() if e["autopilot"]), next(iter(systems)))


def _merge(sources: list) -> dict:
    """role -> (times, file offsets, values) of the chosen components, in file order when there are several."""
    out = {}
    roles = {r for c in sources for r in c.t}
    for role in roles:
        parts = [c for c in sources if role in c.t]
        t = np.concatenate([np.frombuffer(c.t[role], dtype=float) for c in parts])
        at = np.concatenate([np.frombuffer(c.at[role], dtype=float) for c in parts])
        keys = list(parts[0].values[role])
        values = {k: np.concatenate([np.frombuffer(c.values[role][k], dtype=float) for c in parts]) for k in keys}
        if len(parts) > 1:
            order = np.argsort(at, kind="stable")
            t, at, values = t[order], at[order], {k: v[order] for k, v in values.items()}
        out[role] = (t, at, values)
    return out


def _stream(role: str, t: np.ndarray, values: dict, notes: list) -> Stream:
    if role in ("armed", "landed"):
        t, idx = last_state_per_time(t)
        values = {k: v[idx].astype(bool) for k, v in values.items()}
        return Stream(_SOURCES[role], t, values, discrete=True,
                      initial={k: bool(v[0]) for k, v in values.items()})
    idx, damaged = plausible_order(t)
    if damaged and role != "rates":  # rates come with the attitude, from the same stamps
        notes.append(damaged_stamp_note(_SOURCES[role], damaged))
    values = {k: v[idx].astype(float) for k, v in values.items()}
    for k in ("psi", "phi", "psi_ref", "phi_ref"):
        if k in values:
            values[k] = continuous_angle(values[k])
    return Stream(_SOURCES[role], t[idx], values)
