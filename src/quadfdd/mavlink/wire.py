"""A light MAVLink decoder: v1 and v2 frames checked by their CRC, the fields of the messages the stream uses.

pymavlink decodes a packet in about 40 µs of Python (a parser state machine fed byte by byte, a message
object with its header, buffer and payload copies); one core then follows about a dozen 222 Hz vehicles.
Here a frame whose marker is found is checked and decoded in a few µs:

- the frame's length from its header (v1: 6 header bytes; v2: 10, and the 13-byte signature when its
  incompatibility flags say signed: the signature is skipped, not checked, as pymavlink does without a
  secret key); a frame whose length does not fit is no packet;
- its CRC-16/MCRF4XX (X.25) over the header and payload and the message's CRC_EXTRA byte, in C:
  MCRF4XX is the bit-reflected CRC-CCITT, so it is `binascii.crc_hqx` over the bit-reversed bytes,
  reversed back (the whole buffer is bit-reversed once, by `bytes.translate`);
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

MARKER_V1, MARKER_V2 = 0xFE, 0xFD
HEADER_V1, HEADER_V2 = 6, 10
SIGNATURE_LEN = 13
MAVLINK_IFLAG_SIGNED = 0x01
CRC_INIT = 0xFFFF

#: each byte with its bits in reverse order (for `bytes.translate`)
REVERSED_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_REV = REVERSED_BITS
#: each 16-bit value with its bits in reverse order
_REV16 = tuple((_REV[i & 0xFF] << 8) | _REV[i >> 8] for i in range(1 << 16))
_CRC = struct.Struct("<H")


def crc_mcrf4xx(data, crc: int = CRC_INIT) -> int:
    """CRC-16/MCRF4XX of `data` (bytes-like) continued from `crc`: MAVLink's checksum."""
    return _REV16[binascii.crc_hqx(bytes(data).translate(_REV), _REV16[crc])]


class Message:
    """One decoded MAVLink packet: its header, its frame's bytes and (for the messages decoded) its fields
    as attributes, under pymavlink's names."""

    __slots__ = ("_type", "_id", "_seq", "_sys", "_comp", "_crc", "_buf", "__dict__")

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's names
        return self._id

    def get_seq(self) -> int:
        return self._seq

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._sys

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._comp

    def get_crc(self) -> int:
        return self._crc

    def get_msgbuf(self) -> bytes:
        return self._buf

    def to_dict(self) -> dict:
        """The decoded fields (pymavlink's ``to_dict`` without its ``mavpackettype``)."""
        return dict(self.__dict__)


class BadData:
    """Bytes that are no intact packet (pymavlink's ``BAD_DATA``)."""

    __slots__ = ("data", "reason")

    def __init__(self, data: bytes, reason: str):
        self.data, self.reason = data, reason

    def get_type(self) -> str:
        return "BAD_DATA"


class _Kind:
    """One message id of the dialect: its name, CRC_EXTRA (as a reversed byte) and, when decoded, its layout."""

    __slots__ = ("name", "extra", "unpacker", "size", "layout", "names", "plain", "strings")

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
        self.layout = tuple(self.layout)
        self.names = tuple(name for name, _, _ in self.layout)

    def fields(self, payload) -> dict:
        values = self.unpacker.unpack_from(payload)
        if self.plain:
            out = dict(zip(self.names, values))
        else:
            out = {name: list(values[i:i + n]) if n else values[i] for name, i, n in self.layout}
        for name in self.strings:  # as pymavlink's message classes keep them
            out[name] = out[name].split(b"\x00", 1)[0].decode("ascii", errors="replace")
        return out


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

    def decode(self, data, start: int = 0, total: int | None = None, reversed_data=None):
        """The message of the frame at `start` (`total` bytes, its marker first), or None when it fails its
        CRC or its length. `reversed_data`: `data` bit-reversed (`REVERSED_BITS`) when the caller has it."""
        if total is None:
            total = len(data) - start
        if data[start] == MARKER_V1:
            header = HEADER_V1
            if total < HEADER_V1 + 2:
                return None
            length, seq, system, comp, msgid = data[start + 1], data[start + 2], data[start + 3], data[start + 4], \
                data[start + 5]
            signed = 0
        else:
            header = HEADER_V2
            if total < HEADER_V2 + 2:
                return None
            length, seq, system, comp = data[start + 1], data[start + 4], data[start + 5], data[start + 6]
            msgid = data[start + 7] | (data[start + 8] << 8) | (data[start + 9] << 16)
            signed = SIGNATURE_LEN if data[start + 2] & MAVLINK_IFLAG_SIGNED else 0
        end = start + header + length  # the payload's end, where the CRC starts
        if end + 2 + signed != start + total:
            return None
        msg = Message()
        msg._buf = bytes(data[start:start + total])
        kind = self.kinds.get(msgid)
        if kind is None:  # no CRC_EXTRA known: unchecked, and with pymavlink's empty header (no sender)
            msg._type, msg._id, msg._seq, msg._sys, msg._comp, msg._crc = f"UNKNOWN_{msgid}", self.unknown_id, 0, 0, 0, None
            return msg
        crc = _CRC.unpack_from(data, end)[0]
        rev = reversed_data[start + 1:end] if reversed_data is not None else bytes(data[start + 1:end]).translate(_REV)
        if _REV16[binascii.crc_hqx(kind.extra, binascii.crc_hqx(rev, CRC_INIT))] != crc:
            return None
        msg._type, msg._id, msg._seq, msg._sys, msg._comp, msg._crc = kind.name, msgid, seq, system, comp, crc
        if kind.unpacker is not None:
            payload = data[start + header:end]
            if length < kind.size:  # MAVLink 2 truncates the payload's trailing zero bytes
                payload = bytes(payload) + bytes(kind.size - length)
            msg.__dict__.update(kind.fields(payload))
        return msg

    def parse(self, data) -> list:
        """The messages of one buffer (a UDP datagram), parsed on its own (`parse_frames`)."""
        return parse_frames(data, self.decode)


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

    `decode(data, start, total, reversed_data)` decodes the frame of `total` bytes at `start` or returns
    None (`Decoder.decode`, or pymavlink's decoder as the reference). The search for a packet starts at
    each marker byte; a frame that does not fit in the buffer, or fails its CRC, costs only its own marker
    (a packet hidden inside junk is found). Inside damaged bytes an unknown id is no evidence of a packet
    (its CRC cannot be checked): it is junk too.
    """
    data = bytes(data)
    rev = data.translate(_REV)
    out, pos, size = [], 0, len(data)
    bad = None  # where the stretch of bytes that are no packet began
    find = data.find
    a, b = find(b"\xfe"), find(b"\xfd")  # the next marker of each version at or after pos (-1: none left)
    while pos < size:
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
            msg = decode(data, start, total, rev)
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
