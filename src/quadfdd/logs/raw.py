"""What a format reader hands to `read_log`: signals on their own clocks, already in canonical units.

A reader (ULog, DataFlash, MAVLink telemetry) knows its format's topics and units; `read_log` knows
the time base, the motor "voltages", the rotor-speed estimate and the labels. `RawLog` is the seam.

Roles and the names their `Stream.values` carry:

==========  ==========================================  ======================
role        values                                      kind
==========  ==========================================  ======================
attitude    psi, theta, phi (rad, unwrapped)            continuous, required
rates       r, q, p (rad/s, body rates)                 continuous, required
motors      u1..un (normalised command in [0, 1])       continuous, required
battery     battery_v (V)                               continuous
esc         Omega1..Omegan (rad/s, measured)            continuous
setpoint    psi_ref, theta_ref, phi_ref (rad)           continuous
armed       armed (bool)                                discrete
landed      landed (bool)                               discrete
fault       active (bool), efficiency1..n (0..1)        discrete
==========  ==========================================  ======================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.vehicle.frames import UNKNOWN, VehicleKind

REQUIRED_ROLES = ("attitude", "rates", "motors")


@dataclass
class Stream:
    """One group of signals sampled together.

    Attributes
    ----------
    source : str
        The topic or message it came from (``"vehicle_attitude"``, ``"ATT"``), for the metadata.
    t : ndarray of shape (n,)
        Time since the log start (s), increasing.
    values : dict of str -> ndarray of shape (n,)
    discrete : bool
        True for states (previous-value resampling), False for continuous signals (linear).
    initial : dict of str -> value
        For discrete streams: the state before the first sample.
    suspect : ndarray of shape (n,), bool, optional
        Samples the reader put back in time order (the rows next to them are marked repaired).
    """

    source: str
    t: np.ndarray
    values: dict[str, np.ndarray]
    discrete: bool = False
    initial: dict = field(default_factory=dict)
    suspect: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class RawLog:
    """A parsed log before resampling.

    Attributes
    ----------
    path_name : str
        File name (no directories), for messages and metadata.
    format : str
        ``"ulog"``, ``"dataflash"`` or ``"tlog"``.
    streams : dict of str -> Stream
        By role (see the module docstring).
    expected : dict of str -> list of str
        For each role, the topics / messages that would provide it (named in error messages).
    present : list of str
        Topics / message types found in the file.
    notes : list of str
        Conversions and fallbacks worth knowing (kept in ``FlightLog.meta["notes"]``).
    info : dict
        Format-specific, JSON-able facts (firmware, PWM range used, fault label source...).
    repairs : list of dict
        What the reader itself repaired (CRC failures, time resets, format changes, reordering), as
        `quadfdd.logs.timeline.repairs.repair` entries; their notes are in `notes` too.
    received_share : float
        Share of the file's packets that passed their CRC (1 when the format has none or none failed).
    vehicle : VehicleKind
        What the log says the vehicle is (`quadfdd.vehicle.frames`).
    """

    path_name: str
    format: str
    streams: dict[str, Stream]
    expected: dict[str, list[str]]
    present: list[str]
    notes: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    repairs: list = field(default_factory=list)
    received_share: float = 1.0
    vehicle: VehicleKind = UNKNOWN

    def require(self, role: str, hint: str = "") -> Stream:
        """The stream for `role`, or a QuadfddError naming the topics that would provide it."""
        stream = self.streams.get(role)
        if stream is not None and len(stream) > 0:
            return stream
        wanted = " or ".join(self.expected.get(role, [role]))
        shown = ", ".join(sorted(self.present)) if self.present else "none"
        why = "".join(f"; {n}" for n in self.notes if n.startswith(f"{role} not read"))
        raise QuadfddError(
            f"{self.path_name}: this {self.format} log has no {ROLE_WORDS.get(role, role)} "
            f"(needs {wanted}){hint}; topics present: {shown}{why}"
        )


#: the roles as a message names them
ROLE_WORDS = {
    "attitude": "attitude",
    "rates": "angular rates",
    "motors": "motor outputs",
    "battery": "battery voltage",
}


def built(role: str, build, notes: list):
    """``build()``, or None with a note when the log's damaged definitions make it fail.

    A flipped byte in a format definition renames a field or changes its type; the role is then
    absent (a required one is reported by `RawLog.require`, with this note), not a traceback.
    """
    try:
        return build()
    except (KeyError, ValueError, TypeError, IndexError, AttributeError) as exc:
        notes.append(f"{role} not read: {type(exc).__name__} {exc} (damaged message definitions)")
        return None


#: a stream starting this long before t = 0 means the log's first time stamp was damaged
REBASE_TOLERANCE_S = 1.0


def rebase(streams: dict, notes: list) -> float:
    """Shift every stream by the same amount so that no continuous one starts before t = 0.

    The time origin is the log's first stamp; when that one is damaged (far later than the data),
    t = 0 moves to the first data sample. Returns the shift (s), 0 when none was needed.
    """
    starts = [s.t[0] for s in streams.values() if s is not None and len(s) and not s.discrete]
    if not starts or min(starts) >= -REBASE_TOLERANCE_S:
        return 0.0
    shift = -float(min(starts))
    for s in streams.values():
        if s is not None:
            s.t = s.t + shift
    notes.append(f"the log's first time stamp is {shift:.6g} s later than its data (damaged); t = 0 is the "
                 "first data sample")
    return shift


def seconds_since(timestamps, start, scale: float) -> np.ndarray:
    """(timestamps - start) · scale as float64, computed without unsigned-integer wrap-around."""
    return (np.asarray(timestamps, dtype=np.float64) - float(start)) * scale


def event_stream(source: str, name: str, times, states) -> Stream | None:
    """A discrete stream from state-change events; the state before the first event is its opposite.

    Events that repeat the current state are kept (harmless for previous-value resampling).
    """
    times = np.asarray(times, dtype=float)
    if times.size == 0:
        return None
    states = np.asarray(states, dtype=bool)
    order = np.argsort(times, kind="stable")
    return Stream(source, times[order], {name: states[order]}, discrete=True,
                  initial={name: bool(not states[order][0])})
