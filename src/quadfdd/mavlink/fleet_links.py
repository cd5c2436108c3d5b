"""The links of a fleet in arrays: every system id's `Link` state, admitted by one compiled call a datagram
(`quadfdd.mavlink.links_compiled.admit_rows`, numba), and per vehicle a view that answers what a `Link`
answers (`ArrayLink`: counts, ignored components, addresses).

`quadfdd.mavlink.vehicles.Vehicles` uses them where numba is installed; the `Link` objects stay the
reference (and the path without numba): `tests/test_stream_paths.py` holds both equal.
A datagram parsed by the compiled scan brings its rows (`quadfdd.mavlink.wire.Parsed`); any other list of
messages gets them here (`rows_of`).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from quadfdd.mavlink import links_compiled as lc
from quadfdd.mavlink.link import CLOCK_GAP_MAX_MS, CLOCK_RATE_MIN_MS, CLOCK_RESTART_MS, SEQUENCE_RESYNC_S
from quadfdd.mavlink.systems import MAV_COMP_ID_AUTOPILOT1, NOT_VEHICLE_TYPES

#: tracks (autopilot components) made room for at first; doubled when they run out
FIRST_TRACKS = 16
_ROW = 11  # the columns of a row (`quadfdd.mavlink.wire_compiled.scan_frames`)


def rows_of(messages) -> np.ndarray:
    """The rows of `messages` (decoded messages of this package or pymavlink's, ``BAD_DATA``) as the compiled
    scan gives them: the columns `admit_rows` reads."""
    rows = np.zeros((len(messages), _ROW), np.int64)
    for i, msg in enumerate(messages):
        kind = msg.get_type()
        row = rows[i]
        if kind == "BAD_DATA":
            row[lc.MSGID] = lc.BAD_ID
            continue
        unknown = kind.startswith("UNKNOWN")
        row[lc.MSGID] = lc.UNKNOWN_ID if unknown else msg.get_msgId()
        row[lc.SEQ], row[lc.SYSTEM], row[lc.COMPONENT] = msg.get_seq(), msg.get_srcSystem(), msg.get_srcComponent()
        row[lc.CRC] = 0 if unknown else msg.get_crc()
        if kind == "HEARTBEAT":
            row[lc.F1], row[lc.F2] = msg.type, msg.autopilot
        elif kind == "ATTITUDE":
            row[lc.F1] = msg.time_boot_ms
    return rows


class LinkArrays:
    """Every system id's link state (see `quadfdd.mavlink.links_compiled`), and the call that admits a
    datagram's rows.

    Parameters
    ----------
    every : bool
        Watch every system from its autopilot's HEARTBEAT on (`Vehicles("all")`); else only those `watch`ed.
    decoder : quadfdd.mavlink.wire.Decoder
        Its dialect's ids of HEARTBEAT and ATTITUDE.
    """

    def __init__(self, every: bool, decoder):
        self.systems = np.zeros((256, lc.N_SYSTEM), np.int64)
        self.components = np.zeros((256, 256, lc.N_COMPONENT), np.int64)
        self.components[:, :, lc.TRACK] = -1
        self.meta = np.zeros(lc.META_SIZE, np.int64)
        self.meta[lc.ALL] = int(every)
        self.code_of = np.zeros(max(decoder.kinds) + 1, np.int64)
        self.code_of[decoder.id_of("HEARTBEAT")] = lc.HEARTBEAT
        self.code_of[decoder.id_of("ATTITUDE")] = lc.ATTITUDE
        self.not_vehicle = np.zeros(256, np.int64)
        self.not_vehicle[list(NOT_VEHICLE_TYPES)] = 1
        self.rules = np.array([SEQUENCE_RESYNC_S, CLOCK_RATE_MIN_MS, CLOCK_GAP_MAX_MS, CLOCK_RESTART_MS], np.float64)
        self.tracks = self._new_tracks(FIRST_TRACKS)
        self.last_time = np.full(FIRST_TRACKS, np.nan)
        self.seen = np.full((FIRST_TRACKS, 256, 3), -1, np.int64)
        self.slots: dict = {}  # address -> its column of `hits`
        self.hits = np.zeros((256, 4), np.int64)  # valid packets per system and address
        self._admitted = np.zeros(256, np.int64)
        self._call = lc.admit_rows

    @staticmethod
    def _new_tracks(n: int) -> np.ndarray:
        tracks = np.zeros((n, lc.N_TRACK), np.int64)
        tracks[:, lc.LAST_SEQ] = -1
        return tracks

    def watch(self, system: int) -> None:
        self.systems[system, lc.WATCHED] = 1

    def take_new(self) -> list:
        """The systems watched from their HEARTBEAT since the last call, in the order heard."""
        meta = self.meta
        n = int(meta[lc.N_NEW])
        if not n:
            return []
        meta[lc.N_NEW] = 0
        return meta[lc.NEW:lc.NEW + n].tolist()

    def admit(self, rows, start: int, now, address):
        """Admit ``rows[start:]`` up to the first ATTITUDE admitted: (the row after the last taken, per row
        taken the system id it was admitted for or 0)."""
        slot = self.slot_of(address)
        if rows.shape[0] > self._admitted.size:
            self._admitted = np.zeros(2 * rows.shape[0], np.int64)
        admitted = self._admitted
        now = np.nan if now is None else now
        i = start
        while True:
            stop, status = self._call(rows, i, now, slot, self.code_of, self.not_vehicle, self.rules, self.systems,
                                      self.components, self.tracks, self.last_time, self.seen, self.hits, self.meta,
                                      admitted)
            if status != 2:
                return stop, admitted[start:stop].tolist()
            self.grow()
            i = stop

    def slot_of(self, address) -> int:
        """The column of `hits` of `address` (a new one made room for: `hits` may be a new array)."""
        slot = self.slots.get(address)
        if slot is None:
            slot = self.slots[address] = len(self.slots)
            if slot >= self.hits.shape[1]:
                self.hits = np.concatenate([self.hits, np.zeros_like(self.hits)], axis=1)
        return slot

    def grow(self) -> None:
        """Double the tracks (new arrays)."""
        n = self.tracks.shape[0]
        self.tracks = np.concatenate([self.tracks, self._new_tracks(n)])
        self.last_time = np.concatenate([self.last_time, np.full(n, np.nan)])
        self.seen = np.concatenate([self.seen, np.full((n, 256, 3), -1, np.int64)])

    def counts(self) -> Counter:
        """The fleet's ``undecodable`` and ``before_vehicle`` counts."""
        out = Counter()
        for key, column in (("undecodable", lc.UNDECODABLE), ("before_vehicle", lc.BEFORE_VEHICLE)):
            if self.meta[column]:
                out[key] = int(self.meta[column])
        return out

    def other_systems(self) -> Counter:
        counts = self.meta[lc.OTHER_SYSTEMS:lc.OTHER_SYSTEMS + 256]
        return Counter({int(s): int(counts[s]) for s in np.flatnonzero(counts)})


class ArrayLink:
    """One vehicle's link in `LinkArrays`, answering what its `Link` answers (``system``, ``component``,
    ``counts``, ``other_systems``, ``other_components``, ``addresses``, ``vehicle_address``)."""

    def __init__(self, arrays: LinkArrays, system: int):
        self.arrays, self.system = arrays, system
        self.component = MAV_COMP_ID_AUTOPILOT1
        self.other_systems = Counter()  # a vehicle's link sees only its own system's packets

    @property
    def counts(self) -> Counter:
        row = self.arrays.systems[self.system]
        out = Counter()
        for key, column in (("unknown", lc.UNKNOWN), ("lost", lc.LOST), ("duplicates", lc.DUPLICATES),
                            ("packets", lc.PACKETS)):
            if row[column]:
                out[key] = int(row[column])
        return out

    @property
    def other_components(self) -> Counter:
        ignored = self.arrays.components[self.system, :, lc.OTHER_COMPONENTS]
        return Counter({int(c): int(ignored[c]) for c in np.flatnonzero(ignored)})

    @property
    def addresses(self) -> Counter:
        hits = self.arrays.hits[self.system]
        return Counter({a: int(hits[slot]) for a, slot in self.arrays.slots.items() if hits[slot]})

    @property
    def vehicle_address(self):
        known = [(n, a) for a, n in self.addresses.items() if a is not None]
        return max(known)[1] if known else None
