"""Receiving MAVLink packets: one fresh parse per UDP datagram, each packet with the address it came from.

pymavlink's connections keep one parser across everything they receive: the bytes a datagram leaves
over (a cut packet, or junk that starts with a packet marker) wait for the next datagram, whose packets
then fall inside the length the junk claimed and are lost with it; one 6-byte datagram starting with
0xFD after each packet made 97 % of a stream undecodable. UDP delivers a datagram whole or not at all,
so here each datagram is parsed on its own (`parse_datagram`): a packet that does not fit in it, or
fails its CRC, costs only its own bytes, and the search for the next packet starts at the byte after
its marker (a packet hidden inside junk is found). Serial, TCP and recorded streams have no datagram
boundaries and keep pymavlink's parser.

`SampleStream` is the iterable of samples `quadfdd.mavlink.stream.mavlink_samples` returns: it reads a
`MessageSource`, messages with their sender's address (None off UDP). UDP
datagrams are taken from the socket by a reader thread as soon as they arrive, so that the time spent
scoring a sample never fills the kernel's receive buffer (where datagrams would be dropped unseen); the
thread keeps at most `MAX_PENDING` messages and counts the ones it had to drop (``overflow``).
"""

from __future__ import annotations

import select
import socket
import threading
import time
from collections import deque

from quadfdd.core.errors import QuadfddError
from quadfdd.mavlink.link import Link

MARKER_V1, MARKER_V2 = 0xFE, 0xFD
HEADER_V1, HEADER_V2 = 6, 10
SIGNATURE_LEN = 13
MAVLINK_IFLAG_SIGNED = 0x01
#: messages a UDP reader thread holds for the consumer (about a minute of a fast stream)
MAX_PENDING = 200_000
UDP_MAX_DATAGRAM = 65535
#: the socket's receive buffer asked for (bytes; the system may grant less)
UDP_RECEIVE_BUFFER = 4 << 20


def parse_datagram(mav, data) -> list:
    """The messages of one datagram, parsed afresh by `mav` (a pymavlink ``MAVLink``): decoded messages,
    and one ``BAD_DATA`` message for each stretch of bytes between them that is no intact packet."""
    from pymavlink.dialects.v20.ardupilotmega import MAVError, MAVLink_bad_data

    data = bytes(data)
    out, pos, size = [], 0, len(data)
    bad = None  # where the stretch of bytes that are no packet began

    def flush(stop, reason):
        if bad is not None and stop > bad:
            out.append(MAVLink_bad_data(bytearray(data[bad:stop]), reason))

    while pos < size:
        start = _next_marker(data, pos)
        if start >= size:
            break
        total = _packet_length(data, start)
        msg = None
        if total is not None and start + total <= size:
            try:
                msg = mav.decode(bytearray(data[start:start + total]))
            except (MAVError, ValueError, TypeError, IndexError, KeyError, AttributeError):  # a damaged packet
                msg = None
            if msg is not None and bad is not None and msg.get_type().startswith("UNKNOWN"):
                msg = None  # inside damaged bytes, an id without a checked CRC is no evidence of a packet
        if msg is None:  # its length may be damaged too: look for a packet from the next byte on
            bad = pos if bad is None else bad
            pos = start + 1
            continue
        flush(start, "bytes that are no intact MAVLink packet")
        if bad is None and start > pos:
            out.append(MAVLink_bad_data(bytearray(data[pos:start]), "bytes that are no MAVLink packet"))
        bad = None
        out.append(msg)
        pos = start + total
    if bad is None and pos < size:
        bad = pos
    flush(size, "bytes that are no intact MAVLink packet")
    return out


def _next_marker(data: bytes, pos: int) -> int:
    found = [i for i in (data.find(bytes([MARKER_V1]), pos), data.find(bytes([MARKER_V2]), pos)) if i >= 0]
    return min(found) if found else len(data)


def _packet_length(data: bytes, start: int):
    """The length of the packet whose marker is at `start`, from its header; None when the header is cut
    off or names flags MAVLink does not define."""
    if data[start] == MARKER_V1:
        return HEADER_V1 + data[start + 1] + 2 if start + 1 < len(data) else None
    if start + 2 >= len(data):
        return None
    flags = data[start + 2]
    if flags & ~MAVLINK_IFLAG_SIGNED:
        return None
    return HEADER_V2 + data[start + 1] + 2 + (SIGNATURE_LEN if flags & MAVLINK_IFLAG_SIGNED else 0)


def udp_socket(conn):
    """The UDP socket of a pymavlink connection, or None for any other kind of link."""
    port = getattr(conn, "port", None)
    return port if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM else None


class MessageSource:
    """The messages of a pymavlink connection, one at a time, each with the address it came from.

    Parameters
    ----------
    conn
        The connection (`mavlink_samples` opened it).
    recorded : bool
        A recorded stream (a .tlog): read to its end, never waiting.

    Attributes
    ----------
    counts : dict
        ``datagrams`` received, ``overflow`` (messages dropped because the consumer fell `MAX_PENDING`
        behind).
    """

    def __init__(self, conn, recorded: bool = False):
        self.conn, self.recorded = conn, recorded
        self.sock = None if recorded else udp_socket(conn)
        self.counts = {"datagrams": 0, "overflow": 0}
        self._pending: deque = deque()
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread = None
        if self.sock is not None:
            _enlarge_receive_buffer(self.sock)
            self._thread = threading.Thread(target=self._read, name="quadfdd-mavlink-udp", daemon=True)
            self._thread.start()

    def next(self, timeout: float):
        """(message, address) of the next message, or None when none arrived within `timeout` s (a
        recorded stream: at its end)."""
        if self.sock is None:
            msg = self.conn.recv_match(blocking=not self.recorded, timeout=timeout)
            return None if msg is None else (msg, None)
        with self._ready:
            if not self._pending:
                self._ready.wait(timeout)
            return self._pending.popleft() if self._pending else None

    def close(self) -> None:
        """Stop the reader thread (the connection is closed by its owner)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _read(self) -> None:
        mav = self.conn.mav
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.1)
                if not ready:
                    continue
                data, address = self.sock.recvfrom(UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, ValueError):  # the socket was closed: the stream has ended
                return
            messages = parse_datagram(mav, data)
            with self._ready:
                self.counts["datagrams"] += 1
                room = MAX_PENDING - len(self._pending)
                if len(messages) > room:
                    self.counts["overflow"] += len(messages) - max(room, 0)
                    messages = messages[:max(room, 0)]
                self._pending.extend((m, address) for m in messages)
                self._ready.notify()


def _enlarge_receive_buffer(sock, size: int = UDP_RECEIVE_BUFFER) -> None:
    """A larger UDP receive buffer (as far as the system allows), for a burst while the reader thread
    waits for the processor."""
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
    except OSError:
        pass


class SampleStream:
    """The samples of an open MAVLink connection, as an iterable; `summary` tells what the link did.

    Attributes
    ----------
    conn
        The pymavlink connection (open until the iteration ends).
    link : Link
    assembler : SampleAssembler
    """

    def __init__(self, conn, url, assembler, timeout, max_samples, link=None, recorded=False, wanted=None):
        self.conn, self.url, self.assembler = conn, url, assembler
        self.timeout, self.max_samples = timeout, max_samples
        self.link = link or Link()
        self.recorded = recorded
        self.wanted = wanted  # the message types the assembler uses (None: all)
        self.received_any = False
        self.managed = False  # inside `with`: the connection stays open after the iteration
        self.first_timeout = timeout
        self.source = MessageSource(conn, recorded)  # UDP: each datagram parsed afresh, by a reader thread

    def __iter__(self):
        return _iterate(self)

    def __enter__(self):
        self.managed = True
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Close the connection (also when the iteration ends; `with` keeps it open until then, e.g.
        to send STATUSTEXT after the last sample)."""
        self.source.close()
        self.conn.close()

    def send_to_vehicle(self, buf: bytes) -> bool:
        """Send `buf` to the vehicle: over UDP to the address its valid packets came from (never to
        whoever sent the last datagram); False while no packet of the vehicle has arrived."""
        sock = self.source.sock
        if sock is None:
            self.conn.write(buf)
            return True
        address = self.link.vehicle_address
        if address is None:
            return False
        sock.sendto(buf, address)
        return True

    @property
    def n_skipped(self) -> int:
        """Messages skipped for non-finite values."""
        return self.assembler.n_skipped

    @property
    def rate_hz(self) -> float | None:
        """The stream's sample rate (see `SampleAssembler.rate_hz`)."""
        return self.assembler.rate_hz

    def summary(self) -> dict:
        """What the link delivered, dropped and ignored (JSON-able counts)."""
        link, asm = self.link.counts, self.assembler.counts
        rate = self.rate_hz
        return {
            "system": self.link.system, "component": self.link.component,
            "rate_hz": None if rate is None else round(rate, 3),
            "packets": link["packets"], "samples": asm["samples"],
            "undecodable": link["undecodable"], "unknown": link["unknown"], "lost": link["lost"],
            "duplicates": link["duplicates"], "out_of_order": asm["out_of_order"], "non_finite": asm["non_finite"],
            "clock_restarts": asm["clock_restarts"], "clock_wraps": asm["clock_wraps"],
            "overflow": self.source.counts["overflow"], "stale": asm["stale"],
            "ignored": {"before_vehicle": link["before_vehicle"],
                        "other_systems": {str(k): v for k, v in sorted(self.link.other_systems.items())},
                        "other_components": {str(k): v for k, v in sorted(self.link.other_components.items())}},
            "withheld": {"incomplete": asm["incomplete"], "no_setpoint_yet": asm["no_setpoint_yet"],
                         "stale_setpoint": asm["stale_setpoint"]},
        }

    def missing(self) -> list[str]:
        """What the stream never sent that a sample needs (the vehicle's HEARTBEAT first)."""
        if self.link.system is None:
            return ["a HEARTBEAT from an autopilot (component 1) to choose the vehicle; or give --system N"]
        return self.assembler.missing()


def _iterate(stream):
    try:
        yield from _samples(stream)
    finally:
        if not stream.managed:
            stream.close()


def _samples(stream):
    assembler, link = stream.assembler, stream.link
    n, waited = 0, 0.0  # seconds spent waiting since the last message (not the consumer's time)
    while stream.max_samples is None or n < stream.max_samples:
        limit = stream.timeout if stream.received_any else stream.first_timeout
        if waited >= limit:
            break
        start = time.monotonic()
        got = stream.source.next(min(limit - waited, 0.25))
        if got is None:
            if stream.recorded:  # a recorded stream ends at the end of its file
                break
            waited += time.monotonic() - start
            continue
        stream.received_any, waited = True, 0.0
        msg, address = got
        if not link.admit(msg, time.monotonic(), address) or (stream.wanted is not None and msg.get_type() not in stream.wanted):
            continue
        sample = assembler.add(msg)
        if sample is not None:
            n += 1
            yield sample
    if not stream.received_any:
        if stream.recorded:
            raise QuadfddError(f"{stream.url} holds no MAVLink message")
        raise QuadfddError(f"no MAVLink message arrived on {stream.url} within {stream.first_timeout:g} s; check that "
                           "the vehicle or simulator sends to this address and port")
