"""Frames cut across datagrams: a sender's cut tail carried into its next datagram.

A vehicle's autopilot sends whole packets in each UDP datagram, but a serial-to-UDP bridge forwards a byte
stream in datagrams of whatever it read, cutting frames anywhere; pymavlink's parser buffers across
datagrams (and loses the stream to junk that claims a long length, `quadfdd.mavlink.receive`). Here each
datagram is still parsed on its own, and only a **cut tail** waits for the sender's next datagram: the
bytes from the first marker, in the last stretch of the datagram that is no intact packet, whose frame
does not fit in what is left of the datagram (its header cut, or its length past the end; at most one
frame, `MAX_FRAME` bytes). The next datagram from the same address is parsed with the tail before it:

- when a CRC-checked frame starting inside the tail is found (the cut frame, completed) and the new datagram
  does not start with an intact packet of its own (a sender's whole packets; and a signed frame cut in its
  signature, which no CRC covers, is followed by the datagram's end or a packet), the messages of
  the joined bytes are that datagram's, and the tail's bytes before that frame (with the stretch of the
  earlier datagram before the tail) are one ``BAD_DATA``, as in the unsplit stream: a stream cut anywhere
  decodes as the same stream in whole frames (`tests/test_split_datagrams.py`);
- while the joined bytes still end in the same cut frame and the new datagram alone holds no packet (a
  frame cut in datagrams shorter than itself), the tail grows;
- otherwise (junk that claimed a frame: the next bytes do not complete it) every datagram is what its own
  parse gives, as without the tail: the ``BAD_DATA`` held back is handed over before the new datagram's
  messages. An unknown id that would complete the tail is no evidence (its CRC cannot be checked): the
  tail fails. A tail whose sender goes quiet is handed over as it was by `flush`.

A datagram that ends in a packet (every autopilot's) costs one look-up more than its parse.
"""

from __future__ import annotations

from quadfdd.mavlink.wire import (
    HEADER_V1,
    HEADER_V2,
    MARKER_V1,
    MARKER_V2,
    MAVLINK_IFLAG_SIGNED,
    SIGNATURE_LEN,
    BadData,
    Frames,
)

#: the longest MAVLink frame (MAVLink 2, 255 payload bytes, signed): a cut tail is shorter
MAX_FRAME = HEADER_V2 + 255 + 2 + SIGNATURE_LEN
#: a live sender's tail is handed over as it was after this long (s) without the datagram that completes it
TAIL_HOLD_S = 1.0
_REASON = "bytes that are no intact MAVLink packet"


def is_cut(data, p: int) -> bool:
    """Whether the frame whose marker is at `p` of `data` goes past its end (its header cut, or its length)."""
    size = len(data)
    if data[p] == MARKER_V1:
        return p + 1 >= size or p + HEADER_V1 + data[p + 1] + 2 > size
    if p + 2 >= size:
        return True
    flags = data[p + 2]
    if flags & ~MAVLINK_IFLAG_SIGNED:  # no MAVLink frame
        return False
    return p + HEADER_V2 + data[p + 1] + 2 + (SIGNATURE_LEN if flags else 0) > size


def cut_tail(data, bad: int):
    """Where the cut tail of `data` starts, in its stretch from `bad` on that is no intact packet; None
    when that stretch ends in no cut frame."""
    size = len(data)
    p = max(bad, size - MAX_FRAME + 1)
    find = data.find
    while p < size:
        a, b = find(b"\xfe", p), find(b"\xfd", p)
        start = a if b < 0 or 0 <= a < b else b
        if start < 0:
            return None
        if is_cut(data, start):
            return start
        p = start + 1
    return None


def _signature_fits(out, k: int, pos: int, n: int, joined) -> bool:
    """Whether the frame ``out[k]`` (at `pos` of the joined bytes, the tail's `n` first) is completed by more
    than its signature, or its signature's rest is followed by the end of the datagram or a packet: the
    signature is not checked, so the 13 bytes after a signed frame's CRC prove nothing by themselves; a
    frame cut at the datagram's end counts as a packet."""
    frame = out[k].get_msgbuf()
    end = pos + len(frame)
    signed = frame[0] == MARKER_V2 and frame[2] & MAVLINK_IFLAG_SIGNED
    if not signed or end - SIGNATURE_LEN > n:  # its CRC checked bytes of the new datagram
        return True
    if end == len(joined) or (k + 1 < len(out) and type(out[k + 1]) is not BadData):
        return True
    return joined[end] in (MARKER_V1, MARKER_V2) and is_cut(joined, end)  # a frame cut again


class _Held:
    """A sender's cut tail: its bytes, the earlier bad bytes before it, the messages held back, since when."""

    __slots__ = ("tail", "prefix", "deferred", "since")

    def __init__(self, tail, prefix, deferred, since):
        self.tail, self.prefix, self.deferred, self.since = tail, prefix, deferred, since


class CutTails:
    """Parses each sender's datagrams with the cut tail of its last one carried over.

    Parameters
    ----------
    parse : callable
        ``bytes -> list of messages`` for one datagram (`quadfdd.mavlink.wire.Decoder.parse`, or pymavlink's
        decoding by `quadfdd.mavlink.receive.parse_datagram`): decoded messages and `BadData` stretches,
        covering its bytes in order.
    lazy : callable or None
        What parses a datagram no tail is joined to (`quadfdd.mavlink.wire.Decoder.parse_lazy`: an intact one as
        its `quadfdd.mavlink.wire.Frames`); default `parse`.
    """

    def __init__(self, parse, lazy=None):
        self.parse = parse
        self.lazy = lazy or parse  # a datagram without a tail to join: its `Frames` when it is all intact
        self.held: dict = {}  # address -> _Held

    def messages(self, data: bytes, address=None, now=None):
        """The messages of datagram `data` from `address` (received at `now`, s, for `flush`)."""
        if self.held:
            held = self.held.pop(address, None)
            if held is not None:
                return self._go_on(held, data, address, now)
        out = self.lazy(data)
        if type(out) is Frames:  # every frame intact: no cut one
            return out
        if out and type(out[-1]) is BadData:  # it may end in a cut frame
            return self._hold(out, data, address, now)
        return out

    def flush(self, before=None) -> list:
        """``(messages, address)`` of the tails held (with `before`: those held since before it, s), handed
        over as each datagram's own parse gave them; they are held no longer."""
        out = []
        for address, held in list(self.held.items()):
            if before is None or held.since is None or held.since < before:
                del self.held[address]
                out.append((held.deferred, address))
        return out

    def _hold(self, out: list, data: bytes, address, now, deferred=None, prefix=b"") -> list:
        """`out` (the messages of `data`, a `BadData` last) less its last stretch when that ends in a cut
        frame: then held, with the messages `deferred` before (a growing tail's), for the next datagram."""
        last = out[-1]
        bad = len(data) - len(last.data)
        p = cut_tail(data, bad)
        if p is None:
            return out
        self.held[address] = _Held(bytes(data[p:]), prefix + bytes(data[bad:p]), (deferred or []) + [last], now)
        return out[:-1]

    def _starts_intact(self, data) -> bool:
        """Whether `data` starts with an intact, CRC-checked packet: a datagram a sender packed from its first
        byte, no cut frame's rest (a signed frame cut in its signature, which no CRC covers, would otherwise
        take the next datagram's first bytes)."""
        if not data or data[0] not in (MARKER_V1, MARKER_V2) or is_cut(data, 0):
            return False
        total = (HEADER_V1 + data[1] + 2 if data[0] == MARKER_V1
                 else HEADER_V2 + data[1] + 2 + (SIGNATURE_LEN if data[2] & MAVLINK_IFLAG_SIGNED else 0))
        first = self.parse(bytes(data[:total]))
        return len(first) == 1 and type(first[0]) is not BadData and not first[0].get_type().startswith("UNKNOWN")

    def _go_on(self, held: _Held, data: bytes, address, now) -> list:
        tail = held.tail
        joined = tail + bytes(data)
        out = self.parse(joined)
        n, pos = len(tail), 0
        for k, msg in enumerate(out):  # the first packet of the joined bytes, and where it starts
            if type(msg) is not BadData:
                break
            pos += len(msg.data)
        else:
            k = len(out)
        if (k < len(out) and pos < n and not out[k].get_type().startswith("UNKNOWN")
                and not self._starts_intact(data) and _signature_fits(out, k, pos, n, joined)):
            # the cut frame completed
            prefix = held.prefix + joined[:pos]
            done = ([BadData(prefix, _REASON)] if prefix else []) + out[k:]
            return self._hold(done, joined, address, now) if type(done[-1]) is BadData else done
        own = self.parse(data)
        if k == len(out) and all(type(m) is BadData for m in own) and len(held.prefix) < MAX_FRAME:
            p = cut_tail(joined, 0)
            if p is not None and p < n:  # the same frame, still cut: the tail grows
                self.held[address] = _Held(joined[p:], held.prefix + joined[:p], held.deferred + own, held.since)
                return []
        # junk that claimed a frame: each datagram as its own parse gave it
        if own and type(own[-1]) is BadData:
            own = self._hold(own, data, address, now)
        return held.deferred + own
