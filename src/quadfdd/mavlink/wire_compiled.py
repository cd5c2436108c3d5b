"""The frames at the start of a datagram found and checked by numba (imported only when numba is installed).

`Decoder.parse` decodes the packets one after the other from a datagram's first byte; what costs most of
that loop in Python is finding each frame and checking its CRC (a header unpacked, the frame's bytes
bit-reversed and sliced for `binascii.crc_hqx`, twice). `scan_frames` does both for the whole run of
intact packets in one compiled call and hands back, per packet, where it is and its header's fields; the
decoder then only unpacks the payloads. It stops where `Decoder.parse`'s own loop stops (junk, a cut or
damaged packet, an id the dialect does not know), and the rest goes to `quadfdd.mavlink.wire.parse_frames`
as before: `tests/test_mavlink_wire.py` holds the parse equal to the plain loop, to `parse_frames` and to
pymavlink on clean, damaged and truncated datagrams.
"""

from __future__ import annotations

import numba
import numpy as np

#: the columns of `scan_frames`'s rows: the frame, its header, and two fields the links read (`F1`, `F2`: a
#: HEARTBEAT's type and autopilot, an ATTITUDE's time_boot_ms; else 0)
POS, TOTAL, HEADER, MSGID, LENGTH, SEQ, SYSTEM, COMPONENT, CRC, F1, F2 = range(11)
#: the entries of `scan_frames`'s `fields`: the ids of HEARTBEAT and ATTITUDE and their fields' payload offsets
HEARTBEAT_ID, HEARTBEAT_TYPE, HEARTBEAT_AUTOPILOT, ATTITUDE_ID, ATTITUDE_TIME = range(5)
#: the smallest frame (MAVLink 1, empty payload): at most one per this many bytes
_MIN_FRAME = 8


@numba.njit(cache=True, inline="always")
def _crc_step(byte, crc):
    """MAVLink's CRC-16/MCRF4XX (X.25) accumulated by one byte (the MAVLink C library's crc_accumulate)."""
    tmp = (byte ^ (crc & 0xFF)) & 0xFF
    tmp = (tmp ^ (tmp << 4)) & 0xFF
    return ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF


@numba.njit(cache=True, inline="always")
def _payload_byte(buf, start, length, offset):
    """The payload's byte at `offset` (0 past its length: MAVLink 2 truncates trailing zero bytes)."""
    return np.int64(buf[start + offset]) if offset < length else np.int64(0)


@numba.njit(cache=True)
def scan_frames(buf, crc_extra, fields):
    """The intact packets one after the other from the first byte of `buf` (uint8): an int64 array, one row
    per packet (`POS` ... `F2`), up to the first byte that starts none. `crc_extra[msgid]` is the message's
    CRC_EXTRA, or -1 for an id the dialect does not know (where the scan stops too); `fields` names the ids and
    offsets of `F1` and `F2` (`HEARTBEAT_ID` ...)."""
    size = buf.size
    out = np.empty((size // _MIN_FRAME + 1, 11), np.int64)
    pos, k = 0, 0
    while pos < size:
        marker = buf[pos]
        if marker == 0xFD:
            if pos + 12 > size:
                break
            length, flags = np.int64(buf[pos + 1]), np.int64(buf[pos + 2])
            if flags & ~1:
                break
            seq, system, component = buf[pos + 4], buf[pos + 5], buf[pos + 6]
            msgid = np.int64(buf[pos + 7]) | (np.int64(buf[pos + 8]) << 8) | (np.int64(buf[pos + 9]) << 16)
            header = 10
            total = 12 + length + (13 if flags else 0)
        elif marker == 0xFE:
            if pos + 8 > size:
                break
            length = np.int64(buf[pos + 1])
            seq, system, component, msgid = buf[pos + 2], buf[pos + 3], buf[pos + 4], np.int64(buf[pos + 5])
            header = 6
            total = 8 + length
        else:
            break
        if pos + total > size or msgid >= crc_extra.size or crc_extra[msgid] < 0:
            break
        end = pos + header + length  # the payload's end, where the CRC starts
        crc = np.int64(0xFFFF)
        for i in range(pos + 1, end):
            crc = _crc_step(np.int64(buf[i]), crc)
        crc = _crc_step(crc_extra[msgid], crc)
        if crc != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
            break
        row = out[k]
        row[0], row[1], row[2], row[3], row[4] = pos, total, header, msgid, length
        row[5], row[6], row[7], row[8] = seq, system, component, crc
        start = pos + header
        if msgid == fields[0]:
            row[9] = _payload_byte(buf, start, length, fields[1])
            row[10] = _payload_byte(buf, start, length, fields[2])
        elif msgid == fields[3]:
            at = fields[4]
            row[9] = (_payload_byte(buf, start, length, at) | (_payload_byte(buf, start, length, at + 1) << 8)
                      | (_payload_byte(buf, start, length, at + 2) << 16) | (_payload_byte(buf, start, length, at + 3) << 24))
            row[10] = 0
        else:
            row[9] = row[10] = 0
        k += 1
        pos += total
    return out[:k]
