"""Edits of real ArduPilot DataFlash logs for the tests: the shared logs parsed message by message as
their own FMT records say (the published format: 0xA3 0x95, a type byte, the payload packed as its FMT
gives it), changed, and written back. Values are the stored ones (a ``c`` field holds centi-units).

    log = DataFlashLog(path.read_bytes())
    log.edit("ATT", lambda m: {**m, "Roll": 0})       # every ATT's Roll set to 0
    log.redefine("BAT", "Qfffffcf", "TimeUS,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res")
    out.write_bytes(log.to_bytes())

A last message cut short (the logger stopped writing) is left out.
"""

from __future__ import annotations

import struct

HEAD = b"\xa3\x95"
FMT_ID = 0x80
FMT = struct.Struct("<BB4s16s64s")
CODES = {"a": "32h", "b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "f": "f", "d": "d",
         "n": "4s", "N": "16s", "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I", "L": "i", "M": "B",
         "q": "q", "Q": "Q"}


def packer(fmt: str) -> struct.Struct:
    return struct.Struct("<" + "".join(CODES[c] for c in fmt))


class DataFlashLog:
    """A DataFlash log as a list of [type id, payload bytes] in file order, with its formats."""

    def __init__(self, data: bytes):
        self.formats: dict[int, tuple[str, str, list[str]]] = {}  # type id -> (name, fmt, columns)
        self.messages: list[list] = []
        p = 0
        while p + 3 <= len(data):
            if data[p:p + 2] != HEAD:
                p += 1
                continue
            kind = data[p + 2]
            if kind == FMT_ID:
                type_id, length, name, fmt, cols = FMT.unpack_from(data, p + 3)
                self.formats[type_id] = (name.rstrip(b"\0").decode(), fmt.rstrip(b"\0").decode(),
                                         cols.rstrip(b"\0").decode().split(","))
                self.messages.append([FMT_ID, data[p + 3:p + 3 + FMT.size]])
                p += 3 + FMT.size
                continue
            if kind not in self.formats:
                p += 1
                continue
            size = packer(self.formats[kind][1]).size
            if p + 3 + size > len(data):  # the logger stopped inside the last message
                break
            self.messages.append([kind, data[p + 3:p + 3 + size]])
            p += 3 + size

    def type_id(self, name: str) -> int:
        return next(i for i, (n, _, _) in self.formats.items() if n == name)

    def values(self, name: str) -> list[dict]:
        """Every message `name` as {column: stored value}."""
        i = self.type_id(name)
        _, fmt, cols = self.formats[i]
        unpack = packer(fmt).unpack
        return [dict(zip(cols, unpack(m[1]))) for m in self.messages if m[0] == i]

    def edit(self, name: str, change) -> None:
        """Replace each message `name` by ``change(values)`` (a dict of columns); None drops it."""
        i = self.type_id(name)
        _, fmt, cols = self.formats[i]
        pack = packer(fmt)
        out = []
        for m in self.messages:
            if m[0] == i:
                new = change(dict(zip(cols, pack.unpack(m[1]))))
                if new is None:
                    continue
                m = [i, pack.pack(*(new[c] for c in cols))]
            out.append(m)
        self.messages = out

    def redefine(self, name: str, fmt: str, columns: str, default=0, rename: str | None = None) -> None:
        """Give `name` another layout (as an older or newer release logs it): its FMT record is rewritten
        (under the name `rename` when given) and each message re-packed by column name (a new column takes
        `default`)."""
        i = self.type_id(name)
        _, old_fmt, old_cols = self.formats[i]
        old, new, cols = packer(old_fmt), packer(fmt), columns.split(",")
        out = []
        for m in self.messages:
            if m[0] == FMT_ID and m[1][0] == i:
                m = [FMT_ID, FMT.pack(i, 3 + new.size, (rename or name).encode(), fmt.encode(), columns.encode())]
            elif m[0] == i:
                values = dict(zip(old_cols, old.unpack(m[1])))
                m = [i, new.pack(*(values.get(c, default) for c in cols))]
            out.append(m)
        self.messages = out
        self.formats[i] = (rename or name, fmt, cols)

    def insert_after(self, name: str, values: list[dict]) -> None:
        """After the k-th message `name`, one more of the same type with columns `values[k]`."""
        i = self.type_id(name)
        _, fmt, cols = self.formats[i]
        pack = packer(fmt)
        out, k = [], 0
        for m in self.messages:
            out.append(m)
            if m[0] == i and k < len(values):
                out.append([i, pack.pack(*(values[k][c] for c in cols))])
                k += 1
        self.messages = out

    def restamp(self, change) -> None:
        """Every time-stamped message's TimeUS replaced by ``change(position in the file, TimeUS)``."""
        stamped = {i: packer(fmt) for i, (_, fmt, cols) in self.formats.items() if cols[:1] == ["TimeUS"]}
        for k, m in enumerate(self.messages):
            pack = stamped.get(m[0])
            if pack is not None:
                values = list(pack.unpack(m[1]))
                values[0] = int(change(k, values[0]))
                m[1] = pack.pack(*values)

    def to_bytes(self) -> bytes:
        return b"".join(HEAD + bytes([kind]) + payload for kind, payload in self.messages)
