"""Receiving MAVLink packets: one fresh parse per UDP datagram, each packet with the address it came from.

pymavlink's connections keep one parser across everything they receive: the bytes a datagram leaves
over (a cut packet, or junk that starts with a packet marker) wait for the next datagram, whose packets
then fall inside the length the junk claimed and are lost with it; one 6-byte datagram starting with
0xFD after each packet made 97 % of a stream undecodable. UDP delivers a datagram whole or not at all,
so here each datagram is parsed on its own (`parse_datagram`): a packet that does not fit in it, or
fails its CRC, costs only its own bytes, and the search for the next packet starts at the byte after
its marker (a packet hidden inside junk is found); only a frame cut at a datagram's end (a serial-to-UDP
bridge cuts a byte stream anywhere) waits for its sender's next datagram (`quadfdd.mavlink.tails`). Each
frame is decoded by the light decoder (`quadfdd.mavlink.wire`, pymavlink its tested reference), and so is
a recorded stream (a .tlog: `recorded_messages`); serial and TCP links have no datagram boundaries and keep pymavlink's parser.

`SampleStream` is the iterable of samples `quadfdd.mavlink.stream.mavlink_samples` returns: it reads a
`MessageSource`, messages with their sender's address (None off UDP). UDP
datagrams are taken from the socket by a reader thread as soon as they arrive, so that the time spent
scoring a sample never fills the kernel's receive buffer (where datagrams would be dropped unseen); the
thread keeps at most `MAX_PENDING` messages and counts the ones it had to drop (``overflow``).
"""

from __future__ import annotations

import functools
import itertools
import mmap
import select
import socket
import threading
import time
from collections import deque

from quadfdd.core.errors import QuadfddError
from quadfdd.mavlink.link import Link
from quadfdd.mavlink.tails import TAIL_HOLD_S, CutTails
from quadfdd.mavlink.wire import MARKER_V1, MARKER_V2, BadData, Decoder, frame_length, parse_frames

#: messages a UDP reader thread holds for the consumer (about a minute of a fast stream)
MAX_PENDING = 200_000
UDP_MAX_DATAGRAM = 65535
#: the arrival time (µs, big-endian) before each packet of a telemetry log
STAMP_LEN = 8
#: the socket's receive buffer asked for (bytes; the system may grant less)
UDP_RECEIVE_BUFFER = 4 << 20
#: packets of a recorded stream read ahead per `MessageSource.take`
RECORDED_BATCH = 256


def parse_datagram(mav, data) -> list:
    """The messages of one datagram, parsed afresh (`quadfdd.mavlink.wire.parse_frames`): decoded messages,
    and one ``BAD_DATA`` for each stretch of bytes between them that is no intact packet.

    `mav` decodes each frame: a `quadfdd.mavlink.wire.Decoder` (the light decoder the live path uses), or
    a pymavlink ``MAVLink`` (the reference it is tested against).
    """
    if isinstance(mav, Decoder):
        return mav.parse(data)
    return parse_frames(data, pymavlink_frames(mav))


def pymavlink_frames(mav):
    """A frame decoder for `parse_frames` by pymavlink's ``MAVLink.decode`` (None for a damaged frame)."""
    from pymavlink.dialects.v20.ardupilotmega import MAVError

    def decode(data, start, total):
        try:
            return mav.decode(bytearray(data[start:start + total]))
        except (MAVError, ValueError, TypeError, IndexError, KeyError, AttributeError):  # a damaged packet
            return None

    return decode


@functools.lru_cache(maxsize=8)
def _decoder(wanted):
    return Decoder(wanted)


def decoder(wanted=None) -> Decoder:
    """The light decoder of the message types `wanted` (None: all), made once per set."""
    return _decoder(None if wanted is None else frozenset(wanted))


def recorded_messages(path, decoder):
    """(message, None) for each packet of a MAVLink telemetry log in file order (each packet after its 8-byte
    time stamp); a stretch of bytes that is no intact packet is one ``BAD_DATA``, and the search goes on at the
    next marker (as in a datagram, an unknown id right after such bytes is junk too)."""
    with open(path, "rb") as fh:
        try:
            data = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # an empty file
            return
    with data:
        size, p, bad = len(data), 0, False
        while p + STAMP_LEN < size:
            start = p + STAMP_LEN
            total = frame_length(data, start) if data[start] in (MARKER_V1, MARKER_V2) else None
            msg = None
            if total is not None and start + total <= size:
                msg = decoder.decode(data, start, total)
                if msg is not None and bad and msg.get_type().startswith("UNKNOWN"):
                    msg = None
            if msg is None:
                found = [i for i in (data.find(b"\xfe", start + 1), data.find(b"\xfd", start + 1)) if i >= 0]
                stop = min(found) - STAMP_LEN if found else size
                yield BadData(data[start:max(stop, start + 1)], "bytes that are no intact MAVLink packet"), None
                p, bad = max(stop, p + 1), True
                continue
            yield msg, None
            p, bad = start + total, False


def udp_socket(conn):
    """The UDP socket of a pymavlink connection, or None for any other kind of link."""
    port = getattr(conn, "port", None)
    return port if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM else None


class DatagramSource:
    """A `MessageSource` of datagrams already received (a capture; a benchmark's or a test's datagrams): each
    parsed by `parse` (``bytes -> list of messages``; `lazy`: as `CutTails` takes it) when its turn comes, a
    frame cut across datagrams joined as a socket's are (`CutTails`), and handed over as that datagram's
    messages, from `address`; it never waits."""

    def __init__(self, datagrams, parse, address=("127.0.0.1", 14550), lazy=None):
        self.datagrams, self.parse, self.address = iter(datagrams), parse, address
        self.tails = CutTails(parse, lazy)
        self.pending: deque = deque()
        self.counts = {"datagrams": 0, "overflow": 0}
        self.sock = None

    def take(self, timeout):
        """The messages of the next datagram that holds any (`MessageSource.take`); empty at the end."""
        while not self.pending:
            data = next(self.datagrams, None)
            if data is None:  # a tail never completed: as its datagrams' own parses gave it
                self.pending.extend(batch for batch in self.tails.flush() if batch[0])
                return self.pending
            self.counts["datagrams"] += 1
            messages = self.tails.messages(data, self.address)
            if messages:
                self.pending.append((messages, self.address))
        return self.pending

    def close(self):
        pass


class MessageSource:
    """The messages of a pymavlink connection, one at a time, each with the address it came from.

    Parameters
    ----------
    conn
        The connection (`mavlink_samples` opened it).
    recorded : bool
        A recorded stream (a .tlog): read to its end, never waiting.
    wanted : collection of str or None
        The message types whose fields are decoded (the others keep their header: the link counts them).
    path : str or None
        The recorded stream's file: read by `recorded_messages` (else by pymavlink's reader).
    lazy : bool
        Hand over an intact datagram as its `quadfdd.mavlink.wire.Frames` (`Decoder.parse_lazy`: for a consumer
        that reads the rows and bytes, the fleet's compiled assembly).

    Attributes
    ----------
    counts : dict
        ``datagrams`` received, ``overflow`` (messages dropped because the consumer fell `MAX_PENDING`
        behind).
    """

    def __init__(self, conn, recorded: bool = False, wanted=None, path=None, lazy: bool = False):
        self.conn, self.recorded, self.lazy = conn, recorded, lazy
        self.sock = None if recorded else udp_socket(conn)
        self.counts = {"datagrams": 0, "overflow": 0}
        self.decoder = decoder(wanted)
        self._records = recorded_messages(path, self.decoder) if recorded and path is not None else None
        self._pending: deque = deque()  # what the reader thread received: (messages, address) per datagram
        self._taken: deque = deque()  # what the consumer took over from it
        self._held = self._held_taken = 0  # the messages in each
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread = None
        if self.sock is not None:
            self.decoder.use_compiled()  # every datagram is parsed: by the compiled frame scan where numba is
            _enlarge_receive_buffer(self.sock)
            self._thread = threading.Thread(target=self._read, name="quadfdd-mavlink-udp", daemon=True)
            self._thread.start()

    def next(self, timeout: float):
        """(message, address) of the next message, or None when none arrived within `timeout` s (a
        recorded stream: at its end)."""
        taken = self.take(timeout)
        if not taken:
            return None
        messages, address = taken[0]
        if len(messages) > 1:
            taken[0] = (messages[1:], address)
        else:
            taken.popleft()
        return messages[0], address

    def take(self, timeout: float) -> deque:
        """The messages received and not yet taken, in arrival order, as batches ``(messages, address)``
        (a datagram's messages, a non-empty list, and its sender): a deque the caller empties from the left
        (what it leaves is handed out again by the next call; a batch it took only part of, it puts back
        as the rest); empty when none arrived within `timeout` s (a recorded stream: at its end). One call
        hands over every datagram the reader thread holds (a recorded stream: up to `RECORDED_BATCH`
        packets, one batch). A datagram's messages are handed over as the list it was parsed into (a pair
        per message cost a tuple, a generator step and a deque step each)."""
        taken = self._taken
        if taken:
            return taken
        if self._records is not None:
            messages = [m for m, _ in itertools.islice(self._records, RECORDED_BATCH)]
            if messages:
                taken.append((messages, None))
            return taken
        if self.sock is None:
            msg = self.conn.recv_match(blocking=not self.recorded, timeout=timeout)
            if msg is not None:
                taken.append(([msg], None))
            return taken
        with self._ready:
            if not self._pending:
                self._ready.wait(timeout)
            if self._pending:
                self._taken, self._pending = self._pending, taken
                self._held_taken, self._held = self._held, 0
        return self._taken

    def close(self) -> None:
        """Stop the reader thread (the connection is closed by its owner)."""
        self._stop.set()
        if self._records is not None:
            self._records.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _read(self) -> None:
        # a frame cut across two datagrams of one sender is joined
        tails = CutTails(self.decoder.parse, self.decoder.parse_lazy if self.lazy else None)
        while not self._stop.is_set():
            if tails.held:  # a sender quiet since its cut tail: that tail as its datagram's own parse gave it
                for messages, address in tails.flush(before=time.monotonic() - TAIL_HOLD_S):
                    self._hand_over(messages, address, datagrams=0)
            try:
                ready, _, _ = select.select([self.sock], [], [], 0.1)
                if not ready:
                    continue
                data, address = self.sock.recvfrom(UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, ValueError):  # the socket was closed: the stream has ended
                return
            self._hand_over(tails.messages(data, address, time.monotonic()), address)

    def _hand_over(self, messages, address, datagrams: int = 1) -> None:
        """Queue one datagram's `messages` for the consumer (as many as `MAX_PENDING` leaves room for)."""
        with self._ready:
            self.counts["datagrams"] += datagrams
            # the messages the consumer took last count as held until it takes again
            room = MAX_PENDING - self._held - self._held_taken
            if len(messages) > room:
                self.counts["overflow"] += len(messages) - max(room, 0)
                messages = messages[:max(room, 0)]
            if messages:
                self._pending.append((messages, address))
                self._held += len(messages)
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
        self.wanted = None if wanted is None else frozenset(wanted)  # the message types the assembler uses (None: all)
        self.received_any = False
        self.managed = False  # inside `with`: the connection stays open after the iteration
        self.first_timeout = timeout
        # UDP: each datagram parsed afresh by the light decoder, in a reader thread (for the fleet's compiled
        # assembly, its rows and bytes: `lazy_parse`); a .tlog: read by it too
        self.source = MessageSource(conn, recorded, wanted, url if recorded else None, lazy_parse(self.link))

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
    feed_from = _feeder(stream)
    source = stream.source
    max_samples, monotonic = stream.max_samples, time.monotonic
    n, waited = 0, 0.0  # seconds spent waiting since the last message (not the consumer's time)
    while max_samples is None or n < max_samples:
        limit = stream.timeout if stream.received_any else stream.first_timeout
        if waited >= limit:
            break
        start = monotonic()
        taken = source.take(min(limit - waited, 0.25))
        if not taken:
            if stream.recorded:  # a recorded stream ends at the end of its file
                break
            waited += monotonic() - start
            continue
        stream.received_any, waited = True, 0.0
        while taken:  # every message handed over, one call: what is left after the last sample stays in the source
            messages, address = taken.popleft()
            # the batch's messages arrived together; a recorded stream's arrival is not now (a stall of this
            # process is no silence of its senders): no wall time for the link's rules
            now = None if stream.recorded else monotonic()
            i, size = 0, len(messages)
            while i < size:  # a batch's messages fed up to each sample it completes
                i, sample = feed_from(messages, i, now, address)
                if sample is None:
                    break
                n += 1
                try:
                    yield sample
                except GeneratorExit:  # the consumer stopped: the rest of the batch stays in the source
                    _put_back(taken, messages, i, address)
                    raise
                if max_samples is not None and n >= max_samples:
                    _put_back(taken, messages, i, address)
                    return
                i += 1
    if not stream.received_any:
        if stream.recorded:
            raise QuadfddError(f"{stream.url} holds no MAVLink message")
        raise QuadfddError(f"no MAVLink message arrived on {stream.url} within {stream.first_timeout:g} s; check that "
                           "the vehicle or simulator sends to this address and port")


def _put_back(taken, messages, i, address) -> None:
    """Hand the messages of a batch after its `i`-th back to the source (the next `take` gives them)."""
    if i + 1 < len(messages):
        taken.appendleft((messages[i + 1:], address))


def _feeder(stream):
    """The function of (a batch's messages, the index to start at, now, address) that gives the link each
    message, then the assembler the ones the link admits and it reads, up to the first that completes a
    sample: ``(its index, the sample)``, or ``(len(messages), None)``."""
    wanted = stream.wanted
    feed_from = getattr(stream.link, "feed_from", None)  # several vehicles: one routing for both
    if feed_from is not None and stream.link is stream.assembler:

        def vehicles(messages, start, now, address):
            return feed_from(messages, start, now, address, wanted)

        return vehicles
    admit, add = stream.link.admit_type, stream.assembler.add_type

    def one_vehicle(messages, start, now, address):
        for i in range(start, len(messages)):
            msg = messages[i]
            kind = msg.get_type()
            if admit(msg, kind, now, address) and (wanted is None or kind in wanted):
                sample = add(msg, kind)
                if sample is not None:
                    return i, sample
        return len(messages), None

    return one_vehicle


def lazy_parse(link) -> bool:
    """Whether the datagrams of a stream with this link (a `Link`, or `quadfdd.mavlink.vehicles.Vehicles`) are
    best handed over as their frames (`quadfdd.mavlink.wire.Frames`): a fleet whose samples are assembled by
    compiled code, which reads the fields from the datagram's bytes."""
    return getattr(link, "assembly", None) is not None


def recorded_stream(url) -> bool:
    """True when `url` names an existing file: it must be a MAVLink telemetry log (.tlog), read as the
    stream it recorded (pymavlink would read other files as other formats, or run them)."""
    from pathlib import Path

    path = Path(url)
    try:
        if not path.is_file():
            return False
        with open(path, "rb") as fh:
            head = fh.read(16)
    except OSError:
        return False
    if path.suffix.lower() != ".tlog" or len(head) <= 8 or head[8] not in (0xFE, 0xFD):
        raise QuadfddError(f"{path.name} is a file but not a MAVLink telemetry log (.tlog); a stream is a "
                           "connection (udpin:HOST:PORT, tcp:HOST:PORT, a serial device) or a .tlog; to stream a "
                           "ULog or DataFlash log, use 'quadfdd replay LOG udpout:HOST:PORT'")
    return True
