"""A light MAVLink decoder: v1 and v2 frames checked by their CRC, the fields of the messages the stream uses.

pymavlink decodes a packet in about 40 µs of Python (a parser state machine fed byte by byte, a message
object with its header, buffer and payload copies); one core then follows about a dozen 222 Hz vehicles.
Here a frame whose marker is found is checked and decoded in a few µs:

- the frame's length from its header (v1: 6 header bytes; v2: 10, and the 13-byte signature when its
  incompatibility flags say signed: the signature is skipped, not checked, as pymavlink does without a
  secret key); a frame whose length does not fit is no packet;
- its CRC-16/MCRF4XX (X.25) over the header and payload and the message's CRC_EXTRA byte, in C:
  MCRF4XX is the bit-reflected CRC-CCITT, so it is `binascii.crc_hqx` over the bit-reversed bytes,
  reversed back (`bytes.translate` reverses the bits of a frame in one call);
- the payload of a message the stream reads (`Decoder.fields`) unpacked by pymavlink's own `struct.Struct`,
  zero-padded where MAVLink 2 truncated its trailing zeros, its arrays as lists; other known messages keep
  only their header (they count for the link's sequence numbers); an id the dialect does not know is
  ``UNKNOWN_<id>`` with no CRC checked (none is known for it), as pymavlink returns it.

Every table (ids, names, CRC_EXTRA, field layouts) is read from pymavlink's ``ardupilotmega`` dialect when
a `Decoder` is made: no constant of the protocol is typed here but the frame layout. The messages answer
the part of pymavlink's message interface the link and the assembler use (``get_type``, ``get_srcSystem``,
``get_srcComponent``, ``get_seq``, ``get_msgId``, ``get_crc``, ``get_msgbuf`` and the fields).
"""

from __future__ import annotations

import binascii
import re
import struct
from operator import itemgetter

MARKER_V1, MARKER_V2 = 0xFE, 0xFD
HEADER_V1, HEADER_V2 = 6, 10
SIGNATURE_LEN = 13
MAVLINK_IFLAG_SIGNED = 0x01
_MARKERS = (MARKER_V1, MARKER_V2)
CRC_INIT = 0xFFFF

#: each byte with its bits in reverse order (for `bytes.translate`)
REVERSED_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_REV = REVERSED_BITS
#: each 16-bit value with its bits in reverse order
_REV16 = tuple((_REV[i & 0xFF] << 8) | _REV[i >> 8] for i in range(1 << 16))
_CRC = struct.Struct("<H")
_V1 = struct.Struct("<5B")  # length, sequence, system, component, message id
_V2 = struct.Struct("<6BHB")  # length, incompatibility and compatibility flags, sequence, system, component, id
crc_hqx = binascii.crc_hqx


def crc_mcrf4xx(data, crc: int = CRC_INIT) -> int:
    """CRC-16/MCRF4XX of `data` (bytes-like) continued from `crc`: MAVLink's checksum."""
    return _REV16[crc_hqx(bytes(data).translate(_REV), _REV16[crc])]


class Message(tuple):
    """One decoded MAVLink packet: its header, its frame's bytes and (for the messages decoded) its fields
    as attributes, under pymavlink's names.

    A tuple ``(type, id, seq, system, component, crc, frame bytes, *fields)``: one C call builds it, and
    each message type's subclass (`_Kind.cls`) names its fields by properties (a dict per message cost more
    than its decoding).
    """

    __slots__ = ()
    _names: tuple = ()  # the fields of the message type, in wire order

    def get_type(self) -> str:
        return self[0]

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's names
        return self[1]

    def get_seq(self) -> int:
        return self[2]

    def get_srcSystem(self) -> int:  # noqa: N802
        return self[3]

    def get_srcComponent(self) -> int:  # noqa: N802
        return self[4]

    def get_crc(self) -> int:
        return self[5]

    def get_msgbuf(self) -> bytes:
        return self[6]

    def to_dict(self) -> dict:
        """The decoded fields (pymavlink's ``to_dict`` without its ``mavpackettype``)."""
        return dict(zip(self._names, self[_HEAD:]))


_HEAD = 7  # the header's entries before the fields of a `Message`
_new = tuple.__new__


class Parsed(list):
    """The messages of a datagram (a list) and, when the compiled scan found them all, its rows
    (`quadfdd.mavlink.wire_compiled.scan_frames`: each message's header) and its bytes (uint8, where the rows
    point: the compiled assembly reads the fields there), else None."""

    __slots__ = ("rows", "buf")

    def __init__(self, *args):
        super().__init__(*args)
        self.rows = self.buf = None


class BadData:
    """Bytes that are no intact packet (pymavlink's ``BAD_DATA``)."""

    __slots__ = ("data", "reason")

    def __init__(self, data: bytes, reason: str):
        self.data, self.reason = data, reason

    def get_type(self) -> str:
        return "BAD_DATA"


class _Kind:
    """One message id of the dialect: its name, CRC_EXTRA (as a reversed byte) and, when decoded, its layout."""

    __slots__ = ("name", "extra", "unpacker", "size", "layout", "names", "plain", "strings", "flat", "array", "cls")

    def __init__(self, cls, decoded: bool):
        self.name = cls.msgname
        self.extra = bytes([_REV[cls.crc_extra]])
        self.unpacker = cls.unpacker if decoded else None
        self.size = cls.unpacker.size
        fmt = cls.unpacker.format
        tokens = re.findall(r"(\d*)([a-zA-Z?])", fmt.decode() if isinstance(fmt, bytes) else fmt)
        # per field in wire order: (name, first value, count); an array of one, or a char array, is one value
        self.layout, i = [], 0
        self.strings = []
        for name, (count, code) in zip(cls.ordered_fieldnames, tokens):
            n = int(count or 1)
            if code == "s":
                self.strings.append(name)
                n = 1
            self.layout.append((name, i, n if n > 1 else 0))
            i += n
        self.plain = all(n == 0 for _, _, n in self.layout)
        self.flat = decoded and self.plain and not self.strings  # decoded, and its values as unpacked are its fields
        arrays = [(i, n) for _, i, n in self.layout if n]
        # (first value, count) of the one array field of a message without strings (ATTITUDE_TARGET's q), else None
        self.array = arrays[0] if len(arrays) == 1 and not self.strings else None
        self.layout = tuple(self.layout)
        self.names = tuple(name for name, _, _ in self.layout)
        attributes = {name: property(itemgetter(_HEAD + k)) for k, name in enumerate(self.names)}
        self.cls = type(f"MAVLink_{self.name.lower()}", (Message,), {"__slots__": (), "_names": self.names, **attributes})

    def from_frame(self, head: tuple, data, start: int, length: int):
        """The `Message` of the frame whose payload of `length` bytes starts at `start` of `data`."""
        unpacker = self.unpacker
        if unpacker is None:  # its header only: no field to name
            return _new(Message, head)
        if length < self.size:  # MAVLink 2 truncates the payload's trailing zero bytes
            return self.message(head, data[start:start + length].ljust(self.size, b"\x00"))
        if self.flat:  # fields of one value each: the tuple as unpacked
            return _new(self.cls, head + unpacker.unpack_from(data, start))
        return self.message(head, data, start)

    def message(self, head: tuple, payload, offset: int = 0):
        """The `Message` of this type with header `head` and its fields from `payload` (full length from
        `offset` on)."""
        values = self.unpacker.unpack_from(payload, offset)
        if self.array is not None:  # one array: its values as a list between the fields before and after it
            i, n = self.array
            values = values[:i] + (list(values[i:i + n]),) + values[i + n:]
        elif not self.plain:
            values = tuple([list(values[i:i + n]) if n else values[i] for _, i, n in self.layout])
        if self.strings:  # as pymavlink's message classes keep them
            values = tuple([v.split(b"\x00", 1)[0].decode("ascii", errors="replace") if isinstance(v, bytes) else v
                            for v in values])
        return _new(self.cls, head + values)


class Decoder:
    """Decodes MAVLink v1 and v2 frames of pymavlink's ``ardupilotmega`` dialect.

    Parameters
    ----------
    fields : collection of str or None
        The message types whose fields are decoded; None: all. The others keep their header only.
    """

    def __init__(self, fields=None):
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        self.fields = None if fields is None else frozenset(fields)
        self.unknown_id = dialect.MAVLINK_MSG_ID_UNKNOWN  # what pymavlink's UNKNOWN messages answer
        self.kinds = {msgid: _Kind(cls, self.fields is None or cls.msgname in self.fields)
                      for msgid, cls in dialect.mavlink_map.items()}
        #: the ids whose fields are decoded
        self.decoded_ids = frozenset(msgid for msgid, kind in self.kinds.items() if kind.unpacker is not None)
        self._scan = None  # the compiled frame scan `parse` uses (`use_compiled`)
        self._crc_extra = None

    def use_compiled(self) -> bool:
        """Have `parse` find and check a datagram's frames by the compiled scan
        (`quadfdd.mavlink.wire_compiled.scan_frames`: the same messages, a third of the time) when numba is
        installed; whether it does. Loads the compiled code now (a stream's start), not at the first datagram."""
        if self._scan is None:
            try:
                import numpy as np

                from quadfdd.mavlink.wire_compiled import scan_frames
            except ImportError:  # numba not installed: the plain loop
                return False
            extra = np.full(max(self.kinds) + 1, -1, dtype=np.int64)
            for msgid, kind in self.kinds.items():
                extra[msgid] = _REV[kind.extra[0]]  # kind.extra is the reversed byte `crc_hqx` takes
            fields = np.array([self.id_of("HEARTBEAT"), self.offset("HEARTBEAT", "type"),
                               self.offset("HEARTBEAT", "autopilot"), self.id_of("ATTITUDE"),
                               self.offset("ATTITUDE", "time_boot_ms")], dtype=np.int64)
            scan_frames(np.frombuffer(b"", dtype=np.uint8), extra, fields)  # compiled (or loaded) for read-only bytes
            self._fields = fields
            self._frombuffer, self._uint8 = np.frombuffer, np.uint8
            # per id decoded whose fields are one value each or hold one array, what its message takes (no
            # attribute looked up a packet)
            self._flat = {msgid: (kind.name, kind.cls, kind.unpacker.unpack_from, kind.size, kind.array)
                          for msgid, kind in self.kinds.items()
                          if kind.flat or kind.unpacker is not None and kind.array is not None}
            self._crc_extra, self._scan = extra, scan_frames
        return True

    def id_of(self, name: str) -> int:
        """The message id of the type `name`."""
        return next(msgid for msgid, kind in self.kinds.items() if kind.name == name)

    def offset(self, name: str, field: str) -> int:
        """The payload offset (bytes) of the field `field` of the message type `name` (fields in wire order)."""
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        cls = dialect.mavlink_map[self.id_of(name)]
        fmt = cls.unpacker.format
        at = 0
        for fieldname, (count, code) in zip(cls.ordered_fieldnames,
                                            re.findall(r"(\d*)([a-zA-Z?])", fmt.decode() if isinstance(fmt, bytes) else fmt)):
            if fieldname == field:
                return at
            at += struct.calcsize("<" + count + code)
        raise KeyError(f"{name} has no field {field}")

    def decode(self, data, start: int = 0, total: int | None = None):
        """The message of the frame at `start` of `data` (`total` bytes, its marker first; default: to the
        end), or None when it fails its CRC or its length."""
        if total is None:
            total = len(data) - start
        buf = data[start:start + total]
        if type(buf) is not bytes:
            buf = bytes(buf)
        if buf[0] == MARKER_V1:
            if total < HEADER_V1 + 2:
                return None
            length, seq, system, comp, msgid = _V1.unpack_from(buf, 1)
            header, signed = HEADER_V1, 0
        else:
            if total < HEADER_V2 + 2:
                return None
            length, flags, _, seq, system, comp, low, high = _V2.unpack_from(buf, 1)
            msgid = low | (high << 16)
            header, signed = HEADER_V2, SIGNATURE_LEN if flags & MAVLINK_IFLAG_SIGNED else 0
        end = header + length  # the payload's end, where the CRC starts
        if end + 2 + signed != total:
            return None
        kind = self.kinds.get(msgid)
        if kind is None:  # no CRC_EXTRA known: unchecked, and with pymavlink's empty header (no sender)
            return _new(Message, (f"UNKNOWN_{msgid}", self.unknown_id, 0, 0, 0, None, buf))
        crc = _CRC.unpack_from(buf, end)[0]
        if _REV16[crc_hqx(kind.extra, crc_hqx(buf[1:end].translate(_REV), CRC_INIT))] != crc:
            return None
        head = (kind.name, msgid, seq, system, comp, crc, buf)
        if kind.unpacker is None:  # its header only: no field to name
            return _new(Message, head)
        payload = buf[header:end]
        if length < kind.size:  # MAVLink 2 truncates the payload's trailing zero bytes
            payload = payload.ljust(kind.size, b"\x00")
        return kind.message(head, payload)

    def parse(self, data) -> list:
        """The messages of one buffer (a UDP datagram), parsed on its own: `parse_frames` with this decoder.

        The packets one after the other from the buffer's first byte (a datagram as a sender packs it) are
        decoded here in one loop (or found and checked in one compiled call, `use_compiled`), without a
        frame's bytes copied twice; from the first byte that does not start such a packet (junk, a damaged
        or cut packet, an unknown id) the rest goes to `parse_frames`, as its own loop would have gone on
        from there (tested: the same messages)."""
        if type(data) is not bytes:
            data = bytes(data)
        if self._scan is not None:
            return self._parse_scanned(data)
        out, pos, size = [], 0, len(data)
        kinds, rev16, crc_of, append, v2, v1 = self.kinds, _REV16, _CRC.unpack_from, out.append, _V2.unpack_from, _V1.unpack_from
        rev = data.translate(_REV)  # the CRC of a frame runs over its bytes with their bits reversed
        while pos < size:
            marker = data[pos]
            if marker == MARKER_V2:
                if pos + HEADER_V2 + 2 > size:
                    break
                length, flags, _, seq, system, comp, low, high = v2(data, pos + 1)
                if flags & ~MAVLINK_IFLAG_SIGNED:
                    break
                msgid, header = low | (high << 16), HEADER_V2
                total = HEADER_V2 + length + 2 + (SIGNATURE_LEN if flags else 0)
            elif marker == MARKER_V1:
                if pos + HEADER_V1 + 2 > size:
                    break
                length, seq, system, comp, msgid = v1(data, pos + 1)
                header, total = HEADER_V1, HEADER_V1 + length + 2
            else:
                break
            end = pos + header + length  # the payload's end, where the CRC starts
            kind = kinds.get(msgid)
            if pos + total > size or kind is None:
                break
            crc = crc_of(data, end)[0]
            if rev16[crc_hqx(kind.extra, crc_hqx(rev[pos + 1:end], CRC_INIT))] != crc:
                break
            append(kind.from_frame((kind.name, msgid, seq, system, comp, crc, data[pos:pos + total]), data,
                                   pos + header, length))
            pos += total
        if pos < size:
            out += parse_frames(data[pos:] if pos else data, self.decode)
        return out

    def parse_lazy(self, data):
        """`parse`, but a datagram every frame of which the compiled scan finds is handed over as its `Frames`:
        its rows and bytes, each message built only when asked for (the fleet's compiled assembly reads the
        fields from the bytes, and builds none); any other datagram as `parse` gives it."""
        if type(data) is not bytes:
            data = bytes(data)
        if self._scan is None:
            return self.parse(data)
        return self._parse_scanned(data, lazy=True)

    def _parse_scanned(self, data: bytes, lazy: bool = False):
        """`parse` with the frames found and checked by the compiled scan (`lazy`: `parse_lazy`)."""
        buf = self._frombuffer(data, self._uint8)
        found = self._scan(buf, self._crc_extra, self._fields)
        if lazy and found.shape[0] and found[-1, 0] + found[-1, 1] == len(data):
            return Frames(found, buf, data, self)
        rows = found.tolist()
        done = rows[-1][0] + rows[-1][1] if rows else 0
        out = Parsed(self._messages(data, rows))
        if done < len(data):
            out += parse_frames(data[done:] if done else data, self.decode)
        else:  # every message found by the scan: its rows and bytes go with them (`Parsed`)
            out.rows, out.buf = found, buf
        return out

    def _messages(self, data: bytes, rows) -> list:
        """The `Message` of the frame of `data` at each of the scan's rows (lists)."""
        kinds, flat, out = self.kinds, self._flat, []
        append = out.append
        for pos, total, header, msgid, length, seq, system, comp, crc, _, _ in rows:
            known = flat.get(msgid)
            if known is not None:  # most packets: the values as unpacked are the fields
                start = pos + header
                values = (known[2](data, start) if length >= known[3]  # MAVLink 2 truncates trailing zero bytes:
                          else known[2](data[start:start + length].ljust(known[3], b"\x00")))
                if known[4] is not None:  # its one array as a list (`_Kind.message`)
                    i, n = known[4]
                    values = values[:i] + (list(values[i:i + n]),) + values[i + n:]
                append(_new(known[1], (known[0], msgid, seq, system, comp, crc, data[pos:pos + total]) + values))
            else:
                kind = kinds[msgid]
                append(kind.from_frame((kind.name, msgid, seq, system, comp, crc, data[pos:pos + total]), data,
                                       pos + header, length))
        return out


class Frames:
    """The messages of a datagram every frame of which the compiled scan found (`Decoder.parse_lazy`), built only
    when asked for: a sequence (``len``, an index, a slice: the frames from there on, iteration), with the
    scan's `rows` and the datagram's bytes `buf` (uint8), as a `Parsed` has them."""

    __slots__ = ("rows", "buf", "data", "decoder")

    def __init__(self, rows, buf, data: bytes, decoder: Decoder):
        self.rows, self.buf, self.data, self.decoder = rows, buf, data, decoder

    def __len__(self) -> int:
        return self.rows.shape[0]

    def __getitem__(self, i):
        if type(i) is slice:
            return Frames(self.rows[i], self.buf, self.data, self.decoder)
        return self.decoder._messages(self.data, [self.rows[i].tolist()])[0]

    def __iter__(self):
        return iter(self.decoder._messages(self.data, self.rows.tolist()))


def frame_length(data, start: int):
    """The length of the frame whose marker is at `start`, from its header; None when the header is cut
    off or names incompatibility flags MAVLink does not define."""
    if data[start] == MARKER_V1:
        return HEADER_V1 + data[start + 1] + 2 if start + 1 < len(data) else None
    if start + 2 >= len(data):
        return None
    flags = data[start + 2]
    if flags & ~MAVLINK_IFLAG_SIGNED:
        return None
    return HEADER_V2 + data[start + 1] + 2 + (SIGNATURE_LEN if flags & MAVLINK_IFLAG_SIGNED else 0)


def parse_frames(data, decode) -> list:
    """The messages of one buffer (a UDP datagram), parsed on its own: decoded messages, and one `BadData`
    for each stretch of bytes between them that is no intact packet.

    `decode(data, start, total)` decodes the frame of `total` bytes at `start` or returns
    None (`Decoder.decode`, or pymavlink's decoder as the reference). The search for a packet starts at
    each marker byte; a frame that does not fit in the buffer, or fails its CRC, costs only its own marker
    (a packet hidden inside junk is found). Inside damaged bytes an unknown id is no evidence of a packet
    (its CRC cannot be checked): it is junk too.
    """
    data = bytes(data)
    out, pos, size = [], 0, len(data)
    bad = None  # where the stretch of bytes that are no packet began
    find = data.find
    a, b = find(b"\xfe"), find(b"\xfd")  # the next marker of each version at or after pos (-1: none left)
    while pos < size:
        if data[pos] in _MARKERS:  # the next frame where the last one ended: no search
            start = pos
        else:
            if 0 <= a < pos:
                a = find(b"\xfe", pos)
            if 0 <= b < pos:
                b = find(b"\xfd", pos)
            start = a if b < 0 or 0 <= a < b else b
            if start < 0:
                break
        total = frame_length(data, start)
        msg = None
        if total is not None and start + total <= size:
            msg = decode(data, start, total)
            if msg is not None and bad is not None and msg.get_type().startswith("UNKNOWN"):
                msg = None
        if msg is None:  # its length may be damaged too: look for a packet from the next byte on
            bad = pos if bad is None else bad
            pos = start + 1
            continue
        if bad is not None and start > bad:
            out.append(BadData(data[bad:start], "bytes that are no intact MAVLink packet"))
        elif bad is None and start > pos:
            out.append(BadData(data[pos:start], "bytes that are no MAVLink packet"))
        bad = None
        out.append(msg)
        pos = start + total
    if bad is None and pos < size:
        bad = pos
    if bad is not None and size > bad:
        out.append(BadData(data[bad:size], "bytes that are no intact MAVLink packet"))
    return out
