"""Which packets of a MAVLink link are the scored vehicle's, and what the link lost or repeated.

The vehicle is one system id: the one given, or the first whose HEARTBEAT comes from an autopilot
(`quadfdd.mavlink.systems`, as the telemetry-log reader decides); of its components only the
autopilot's packets are used (a gimbal's ATTITUDE is the gimbal's). Everything else is counted by
sender. The autopilot's 8-bit sequence numbers tell lost packets (gaps; a late packet is found again)
and duplicates (the same number and bytes again). A gap of more than 255 packets (a receiver that
stalled, a link that dropped out) wraps the 8-bit numbers: its length is then measured on the
autopilot's own clock, the ATTITUDE time stamps, at the packets per ms counted where nothing was lost.
"""

from __future__ import annotations

from collections import Counter

from quadfdd.core.errors import QuadfddError
from quadfdd.mavlink.systems import MAV_COMP_ID_AUTOPILOT1, heartbeat_is_autopilot, is_autopilot_component

#: a sender's sequence numbers are followed afresh after this long (s) without a packet from it
SEQUENCE_RESYNC_S = 1.0
#: the autopilot's packets per ms of its own clock are known after this many ms of intervals without loss
CLOCK_RATE_MIN_MS = 2000
#: intervals of the autopilot's clock longer than this (ms) are not measured (a pause); an ATTITUDE this far
#: (ms) behind the last one starts the clock afresh (a reboot)
CLOCK_GAP_MAX_MS, CLOCK_RESTART_MS = 600_000, 1000


class Link:
    """Which packets of a connection belong to the scored vehicle, and what the link lost or repeated.

    Parameters
    ----------
    system : int or None
        The vehicle's system id; None: the first system whose HEARTBEAT is an autopilot's.

    Attributes
    ----------
    system : int or None
        The scored vehicle (None until its HEARTBEAT when not given).
    component : int
        The component whose HEARTBEAT chose the vehicle (1 until then, or with `system` given).
    counts : collections.Counter
        ``undecodable``, ``unknown``, ``before_vehicle``, ``lost``, ``duplicates``, ``packets`` (the
        vehicle's autopilot's, duplicates excluded).
    other_systems, other_components : collections.Counter
        Packets ignored, by the sender's system id, and by the vehicle's other component ids.
    """

    def __init__(self, system=None):
        if system is not None and not (isinstance(system, int) and 1 <= system <= 255):
            raise QuadfddError(f"a MAVLink system id is 1..255, not {system!r}")
        self.system = system
        self.component = MAV_COMP_ID_AUTOPILOT1
        # the counts as plain numbers and dicts (a Counter's increment costs three times a dict's, and the
        # link counts every packet of every vehicle); `counts` and `addresses` are their Counters
        self._counts = Counter()
        self._packets = 0
        self.other_systems, self.other_components = Counter(), Counter()
        self._addresses: dict = {}  # the vehicle's autopilot packets by the address they came from
        self._heartbeats: dict = {}  # (system, component) -> (type, autopilot) of its last HEARTBEAT
        self._tracks: dict = {}  # the vehicle's autopilot component -> _Sequence
        self._autopilot: dict = {}  # the vehicle's component -> whether it is its autopilot (until a HEARTBEAT)

    @property
    def counts(self) -> Counter:
        """``undecodable``, ``unknown``, ``before_vehicle``, ``lost``, ``duplicates``, ``packets`` (a copy)."""
        counts = Counter(self._counts)
        if self._packets:
            counts["packets"] = self._packets
        return counts

    @property
    def addresses(self) -> Counter:
        """The vehicle's autopilot packets by the address they came from (a copy)."""
        return Counter(self._addresses)

    @property
    def vehicle_address(self):
        """The address most of the vehicle's autopilot packets came from (None before the first, or off
        UDP): where a reply to the vehicle goes, not to whoever sent the last datagram."""
        known = [(n, a) for a, n in self._addresses.items() if a is not None]
        return max(known)[1] if known else None

    def admit(self, msg, now=None, address=None) -> bool:
        """True when `msg` is a new packet of the scored vehicle's autopilot; counts everything else.

        `now` (s, any monotonic clock): when a sender was silent for `SEQUENCE_RESYNC_S`, its sequence
        numbers are followed afresh (a gap that long is not measured by 8-bit numbers). `address`: where
        the packet came from (its datagram's sender), counted for the vehicle's valid packets.
        """
        return self.admit_type(msg, msg.get_type(), now, address)

    def admit_type(self, msg, kind: str, now=None, address=None) -> bool:
        """`admit` of `msg` whose type (``get_type()``) is `kind`, already known to the caller."""
        if kind == "BAD_DATA":
            self._counts["undecodable"] += 1
            return False
        unknown = kind[0] == "U" and kind.startswith("UNKNOWN")
        if unknown:
            self._counts["unknown"] += 1
        system, component = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "HEARTBEAT":
            self._heartbeats[(system, component)] = (msg.type, msg.autopilot)
            self._autopilot.clear()
            if self.system is None and heartbeat_is_autopilot(msg.type, msg.autopilot):
                self.system, self.component = system, component
        if system != self.system:
            if self.system is None:
                self._counts["before_vehicle"] += 1
            elif not unknown:  # an unknown id from garbage bytes names a random sender
                self.other_systems[system] += 1
            return False
        autopilot = self._autopilot.get(component)
        if autopilot is None:
            autopilot = self._autopilot[component] = is_autopilot_component(
                component, self._heartbeats.get((system, component)))
        if not autopilot:
            if not unknown:
                self.other_components[component] += 1
            return False
        if not unknown:  # a valid packet of the vehicle (an unknown id carries no checked CRC)
            addresses = self._addresses
            addresses[address] = addresses.get(address, 0) + 1
        track = self._tracks.get(component)
        if track is None:
            track = self._tracks[component] = _Sequence()
        if now is not None:
            if track.last_time is not None and now - track.last_time > SEQUENCE_RESYNC_S:
                track.last_seq, track.resynced = None, True
            track.last_time = now
        seq, last = msg.get_seq(), track.last_seq
        if last is not None and (seq - last) & 255 == 1:  # the next number (most packets): `follow`'s first case
            track.index += 1
            track.last_seq, track.seen[seq] = seq, (track.index, (msg.get_msgId(), msg.get_crc()))
            track.count += 1
            fresh, lost = True, 0
        else:
            fresh, lost = track.follow(seq, (msg.get_msgId(), msg.get_crc()))
        if fresh and kind == "ATTITUDE":
            lost += track.clock(msg.time_boot_ms)
        if lost:
            self._counts["lost"] += lost
        if not fresh:
            self._counts["duplicates"] += 1
            return False
        self._packets += 1
        return not unknown


class _Sequence:
    """One sender's 8-bit sequence numbers."""

    def __init__(self):
        self.last_seq = self.last_time = None
        self.seen = [(-1, None)] * 256  # per sequence number: (packet index, (msgid, crc)) last received
        self.index = 0
        self.pending_lost = 0  # counted lost and not found again (a late packet lowers it)
        self.count = 0  # packets received and counted lost
        self.resynced = False  # the numbers were followed afresh since the last ATTITUDE
        self._mark = None  # (ATTITUDE time_boot_ms, count, lost so far) at the last ATTITUDE
        self._clean = [0, 0]  # ms and packets of the intervals between ATTITUDEs without a loss

    def clock(self, ms: int) -> int:
        """Packets lost in the interval that ends with this ATTITUDE (stamp `ms`) beyond what the sequence
        numbers told: whole turns of 256 a long gap wrapped, or the whole gap after a resync."""
        extra = 0
        if self._mark is not None:
            ms0, count0, lost0 = self._mark
            dms, packets = ms - ms0, self.count - count0
            lost = self.pending_lost - lost0
            if dms <= 0:  # a late ATTITUDE: measured from the next one; a restarted clock: from this one
                if dms < -CLOCK_RESTART_MS:
                    self._mark = (ms, self.count, self.pending_lost)
                return 0
            if dms <= CLOCK_GAP_MAX_MS:
                if lost == 0 and not self.resynced:
                    self._clean[0] += dms
                    self._clean[1] += packets
                elif self._clean[0] >= CLOCK_RATE_MIN_MS:
                    deficit = self._clean[1] / self._clean[0] * dms - packets
                    extra = max(0, round(deficit)) if self.resynced else 256 * max(0, round(deficit / 256))
        self.count += extra
        self.pending_lost += extra
        self.resynced = False
        self._mark = (ms, self.count, self.pending_lost)
        return extra

    def follow(self, seq: int, digest) -> tuple[bool, int]:
        """For a packet of sequence number `seq` and bytes told by `digest` (its id and CRC): (False for a
        packet received before: not ahead of the last one, with the same number and bytes within the last
        255 packets; the change of the lost count: the gap before it, or -1 for a late packet)."""
        self.index += 1
        lost = 0
        if self.last_seq is not None:
            ahead = (seq - self.last_seq) & 255
            index, before = self.seen[seq]
            age = self.index - index if index >= 0 else None
            behind = ahead == 0 or ahead >= 128  # a packet ahead of the last one is new, whatever its bytes
            if behind and age is not None and age < 256 and before == digest:
                return False, 0
            if ahead >= 128 and (age is None or age > 128):  # a late packet, counted lost when its gap was seen
                lost = -1 if self.pending_lost > 0 else 0
                self.pending_lost += lost
                self.seen[seq] = (self.index, digest)
                self.count += 1 + lost
                return True, lost
            lost = (ahead - 1) % 256  # ahead, or a number used lately by other bytes: ahead by more than 8 bits
            self.pending_lost += lost
        self.last_seq, self.seen[seq] = seq, (self.index, digest)
        self.count += 1 + lost
        return True, lost
