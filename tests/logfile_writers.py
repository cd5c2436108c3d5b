"""Writers of small flight logs for the tests: PX4 ULog and ArduPilot DataFlash by hand with `struct`,
MAVLink telemetry logs with pymavlink's encoder. They follow the published formats, not our readers."""

from __future__ import annotations

import struct

import numpy as np

# --------------------------------------------------------------------------------------------- ULog
# https://docs.px4.io/main/en/dev_log/ulog_file_format.html: 16-byte header, then messages of
# (uint16 size, uint8 type, payload); definitions (I, P, F) precede the data section (A, D).
_ULOG_TYPES = {"uint64_t": "Q", "int64_t": "q", "float": "f", "double": "d", "int32_t": "i",
               "uint32_t": "I", "int16_t": "h", "uint16_t": "H", "int8_t": "b", "uint8_t": "B",
               "bool": "?", "char": "c"}


def _ulog_msg(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


class ULogWriter:
    """Builds a ULog in memory: declare topics, append samples, then `write(path)`."""

    def __init__(self, start_us: int = 1_000_000):
        self.start_us = start_us
        self.formats: dict[str, list[tuple[str, str]]] = {}
        self.infos: list[bytes] = []
        self.params: list[bytes] = []
        self.subscriptions: list[tuple[int, int, str]] = []
        self.data: list[tuple[int, bytes]] = []

    def info(self, key: str, value: str) -> None:
        raw = value.encode()
        key_full = f"char[{len(raw)}] {key}".encode()
        self.infos.append(_ulog_msg(b"I", bytes([len(key_full)]) + key_full + raw))

    def param(self, name: str, value) -> None:
        if isinstance(value, int):
            key, raw = f"int32_t {name}".encode(), struct.pack("<i", value)
        else:
            key, raw = f"float {name}".encode(), struct.pack("<f", value)
        self.params.append(_ulog_msg(b"P", bytes([len(key)]) + key + raw))

    def format(self, name: str, fields: list[tuple[str, str]]) -> None:
        """A message format; `fields` are (type, name), type like "float" or "float[4]" or a format name."""
        self.formats[name] = fields

    def topic(self, name: str, fields: list[tuple[str, str]], multi_id: int = 0) -> int:
        """Declare (format and subscribe) a topic; returns its msg_id."""
        self.format(name, fields)
        msg_id = len(self.subscriptions)
        self.subscriptions.append((multi_id, msg_id, name))
        return msg_id

    def _struct(self, name: str) -> str:
        out = ""
        for ftype, _ in self.formats[name]:
            base, count = (ftype.split("[")[0], int(ftype.split("[")[1][:-1])) if "[" in ftype else (ftype, 1)
            code = _ULOG_TYPES.get(base) or self._struct(base)
            out += code * count
        return out

    def sample(self, msg_id: int, *values) -> None:
        """Append one data message: values flattened in field order (arrays and nested formats expanded)."""
        name = self.subscriptions[msg_id][2]
        payload = struct.pack("<" + self._struct(name), *values)
        self.data.append((values[0], _ulog_msg(b"D", struct.pack("<H", msg_id) + payload)))

    def to_bytes(self) -> bytes:
        header = b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", self.start_us)
        formats = [_ulog_msg(b"F", f"{name}:{''.join(f'{t} {n};' for t, n in fields)}".encode())
                   for name, fields in self.formats.items()]
        adds = [_ulog_msg(b"A", struct.pack("<BH", m, i) + n.encode()) for m, i, n in self.subscriptions]
        # a logger writes samples as they come: in time order across topics (stable within one)
        data = [chunk for _, chunk in sorted(self.data, key=lambda tc: tc[0])]
        return header + b"".join(self.infos + self.params + formats + adds + data)

    def write(self, path) -> None:
        with open(path, "wb") as fh:
            fh.write(self.to_bytes())


# ---------------------------------------------------------------------------------------- DataFlash
# ArduPilot DataFlash: each message is 0xA3 0x95, a type byte, then the payload packed as its FMT says.
_DF_TYPES = {"Q": "Q", "q": "q", "f": "f", "d": "d", "B": "B", "b": "b", "h": "h", "H": "H", "i": "i",
             "I": "I", "n": "4s", "N": "16s", "Z": "64s", "M": "B",
             "c": "h", "C": "H", "e": "i", "E": "I", "L": "i"}  # c, C, e, E: ×100 integers; L: degrees ×1e7


class DataFlashWriter:
    """Builds a DataFlash log: `define` message types, append `message`s, then `write(path)`."""

    FMT_ID = 0x80

    def __init__(self):
        self.chunks: list[bytes] = []  # FMT messages, first
        self.messages: list[tuple[int, bytes]] = []  # (TimeUS, message), written in time order
        self.types: dict[str, tuple[int, str]] = {}
        self._define_raw(self.FMT_ID, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def _define_raw(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        length = 3 + struct.calcsize("<" + "".join(_DF_TYPES[c] for c in fmt))
        self.chunks.append(b"\xa3\x95" + bytes([self.FMT_ID]) + struct.pack(
            "<BB4s16s64s", type_id, length, name.encode(), fmt.encode(), columns.encode()))
        self.types[name] = (type_id, fmt)

    def define(self, name: str, fmt: str, columns: str) -> None:
        self._define_raw(self.FMT_ID + len(self.types), name, fmt, columns)

    def message(self, name: str, *values) -> None:
        type_id, fmt = self.types[name]
        packed = [v.encode() if isinstance(v, str) else v for v in values]
        self.messages.append((values[0], b"\xa3\x95" + bytes([type_id])
                              + struct.pack("<" + "".join(_DF_TYPES[c] for c in fmt), *packed)))

    def to_bytes(self) -> bytes:
        return b"".join(self.chunks + [m for _, m in sorted(self.messages, key=lambda tm: tm[0])])

    def write(self, path) -> None:
        with open(path, "wb") as fh:
            fh.write(self.to_bytes())


# ---------------------------------------------------------------------------------------------- tlog
class TlogWriter:
    """A MAVLink telemetry log: each packet preceded by its time (µs since 1970, big-endian uint64)."""

    def __init__(self, start_s: float = 1.7e9):
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.mavlink = mavlink
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.start_s = start_s
        self.chunks: list[bytes] = []

    def add(self, t: float, msg, mav=None) -> None:
        """Append `msg` arriving at `t` (s), sent by `mav` (a ``MAVLink`` of another system or component;
        default system 1, component 1)."""
        stamp = int(round((self.start_s + t) * 1e6))
        self.chunks.append(struct.pack(">Q", stamp) + msg.pack(mav or self.mav))

    def sender(self, system: int, component: int = 1):
        """A MAVLink encoder of another system / component, for `add(..., mav=)`."""
        return self.mavlink.MAVLink(None, srcSystem=system, srcComponent=component)

    def write(self, path) -> None:
        with open(path, "wb") as fh:
            fh.write(b"".join(self.chunks))


# ----------------------------------------------------------------------------------------- helpers
def euler_to_quaternion(psi, theta, phi) -> np.ndarray:
    """Hamilton quaternion (w, x, y, z) of the ZYX rotation Rz(psi)·Ry(theta)·Rx(phi), by composing
    the three elementary rotations (independent of the reader's closed-form inverse)."""
    def mul(a, b):
        w1, x1, y1, z1 = a
        w2, x2, y2, z2 = b
        return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                         w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    qz = np.array([np.cos(psi / 2), 0.0, 0.0, np.sin(psi / 2)])
    qy = np.array([np.cos(theta / 2), 0.0, np.sin(theta / 2), 0.0])
    qx = np.array([np.cos(phi / 2), np.sin(phi / 2), 0.0, 0.0])
    return mul(mul(qz, qy), qx)
