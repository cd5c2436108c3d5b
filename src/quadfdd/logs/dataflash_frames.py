"""The frames of an ArduPilot DataFlash log, found and decoded with numpy (no per-message Python).

A DataFlash log is a sequence of messages: 0xA3 0x95, a type byte, then the payload packed as the
type's FMT message says (FMT itself is type 128: Type, Length, Name, Format, Columns). The frames are
found as pymavlink's DFReader indexes them: from the start, one message after another by the length
its type's FMT gave (the FMT before it in the file); a byte that starts no message is skipped, and
so, unlike DFReader (which stops indexing there), is a header of a type no FMT has defined yet (a
damaged type byte: the reading resynchronises at the next header instead of dropping the rest of
the log). Each type's frames are then decoded at once: the payload bytes gathered into a structured
array whose dtype the format string gives, each field converted as DFReader converts it
(`FORMAT_TYPES`: e.g. ``c`` an int16 of centi-units, divided by 100).

Finding the frames does not step message by message either: every 0xA3 0x95 in the file is a
candidate, each candidate's successor is the first candidate at or after its end, and the chain from
the first candidate is followed only where a successor is not simply the next candidate (a payload
that happens to hold 0xA3 0x95, a skipped byte): a few dozen steps in a clean log.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

HEAD1, HEAD2 = 0xA3, 0x95
FMT_TYPE = 0x80
FMT_LENGTH = 89
#: DataFlash format letter -> (numpy dtype, divisor applied to the stored value or None, text?): pymavlink's
#: DFReader.FORMAT_TO_STRUCT (its multipliers as the divisors it divides by: 1 / 0.01, 1 / 1e-7)
FORMAT_TYPES = {
    "a": ("V64", None, True), "b": ("i1", None, False), "B": ("u1", None, False), "g": ("<f2", None, False),
    "h": ("<i2", None, False), "H": ("<u2", None, False), "i": ("<i4", None, False), "I": ("<u4", None, False),
    "f": ("<f4", None, False), "n": ("S4", None, True), "N": ("S16", None, True), "Z": ("S64", None, True),
    "c": ("<i2", 1 / 0.01, False), "C": ("<u2", 1 / 0.01, False), "e": ("<i4", 1 / 0.01, False),
    "E": ("<u4", 1 / 0.01, False), "L": ("<i4", 1 / 1.0e-7, False), "d": ("<f8", None, False),
    "M": ("i1", None, False), "q": ("<i8", None, False), "Q": ("<u8", None, False),
}
#: messages gathered at a time (their byte index: 8 bytes a payload byte)
GATHER_ROWS = 1 << 16
#: the FMT message's own payload (its Type and Length bytes come first)
FMT_DTYPE = np.dtype([("type", "u1"), ("length", "u1"), ("name", "S4"), ("format", "S16"), ("columns", "S64")])


def text(raw: bytes) -> str:
    """A text field as DFReader gives it: UTF-8 (else Latin-1), up to its first NUL."""
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError:
        s = raw.decode("ISO-8859-1")
    return s.split("\0", 1)[0]


@dataclass(frozen=True)
class Format:
    """One message type as its FMT message defines it; `dtype` None when the format string has a letter
    DataFlash does not define or its size disagrees with `length` (the messages cannot be decoded)."""

    type_id: int
    name: str
    length: int
    format: str
    columns: tuple[str, ...]

    @cached_property
    def dtype(self):
        """The payload's numpy dtype, its fields named by position (``f0``, ``f1``...: the columns may be
        fewer, repeated or cut short, as a 64-byte Columns field cuts a long list)."""
        if not self.format or any(c not in FORMAT_TYPES for c in self.format):
            return None
        dtype = np.dtype([(f"f{i}", FORMAT_TYPES[f][0]) for i, f in enumerate(self.format)])
        return dtype if dtype.itemsize == self.length - 3 else None

    def field(self, column: str):
        """The position of `column` in the payload (the last of that name, as DFReader looks it up), or
        None when the format has no such field."""
        return self._positions.get(column)

    @cached_property
    def _positions(self) -> dict:
        return {c: i for i, c in enumerate(self.columns[:len(self.format)])}  # a later name wins


#: the letters of a plausible FMT's format string (a candidate FMT with others is data, not a definition)
FMT_CHARS = set("abBhHiIfdnNZcCeELMqQ")


def _redefinition(at, payload):
    """(byte offset, message name, old format, new format) of the first FMT that redefines a message type
    differently from its first definition, or None. The messages after it cannot be told apart from those
    before (DFReader, the reference, reads them all with the last format, misreading the earlier ones
    without a word). `at`, `payload`: where each candidate FMT message starts, its payload."""
    seen = {}
    for p, (type_id, length, name, fmt, columns) in zip(at.tolist(), payload.tolist()):
        if name.isalnum() and fmt and set(fmt.decode("latin-1")) <= FMT_CHARS:  # a real FMT, not data
            key = (length, name, fmt, columns)
            if type_id in seen and seen[type_id] != key:
                return p, name.decode(), seen[type_id][2].decode(), fmt.decode()
            seen.setdefault(type_id, key)
    return None


def _format(payload: np.void) -> Format:
    return Format(int(payload["type"]), text(payload["name"].tobytes()), int(payload["length"]),
                  text(payload["format"].tobytes()), tuple(text(payload["columns"].tobytes()).split(","))
                  if text(payload["columns"].tobytes()) else ())


class Frames:
    """The messages of a DataFlash log held in `data` (bytes up to `end`): where each starts, its type,
    the formats, and each type's messages decoded (`table`).

    Attributes
    ----------
    starts : ndarray of shape (n_frames,)
        Byte offset of each message, in file order (the last may be cut short by the end of the file).
    types : ndarray of shape (n_frames,)
        Its type id.
    formats : dict
        Type id -> `Format` (the last FMT of each type; FMT itself included).
    skipped : tuple of (int, int)
        Bytes that start no message, and the number of places they were found.
    """

    def __init__(self, data):
        buf = np.frombuffer(data, dtype=np.uint8)
        self.formats = {FMT_TYPE: Format(FMT_TYPE, "FMT", FMT_LENGTH, "BBnNZ",
                                         ("Type", "Length", "Name", "Format", "Columns"))}
        n = len(buf)
        cand = np.flatnonzero((buf[:-1] == HEAD1) & (buf[1:] == HEAD2)) if n > 1 else np.zeros(0, dtype=np.intp)
        cand = cand[cand + 3 < n]  # DFReader needs a header and a byte more
        kind = buf[cand + 2].astype(np.intp)
        at = cand[(kind == FMT_TYPE) & (cand + FMT_LENGTH <= n)]
        payload = buf[at[:, None] + np.arange(3, FMT_LENGTH)].view(FMT_DTYPE)[:, 0] if len(at) else \
            np.zeros(0, dtype=FMT_DTYPE)
        self.redefined = _redefinition(at, payload)
        if self.redefined is not None:  # the log is read up to there
            n = self.redefined[0]
            keep = cand + 3 < n
            cand, kind = cand[keep], kind[keep]
            keep = at + FMT_LENGTH <= n
            at, payload = at[keep], payload[keep]
        self.data = buf[:n]
        self._scan(cand, kind, at, payload)

    # ------------------------------------------------------------------ finding the frames
    def _scan(self, cand, kind, at, payload):
        # candidate index -> the Format of each whole candidate FMT message defining a length of 3 or more
        index = np.searchsorted(cand, at)
        defs = {int(i): _format(p) for i, p in zip(index, payload) if p["length"] >= 3}
        for _ in range(8):  # the FMT messages used are those on the chain: settle them
            on, length = self._chain(cand, kind, defs)
            used = [i for i in defs if on[i]]
            if used == list(defs):
                break
            defs = {i: defs[i] for i in used}
        self.starts, self.types = cand[on], kind[on]
        self._lengths = length[on]
        for fmt in defs.values():
            self.formats[fmt.type_id] = fmt
        # bytes between messages (before the first, between two; the end of a log is often padding)
        gaps = self.starts - np.concatenate([[0], self.starts[:-1] + self._lengths[:-1]])
        self.skipped = (int(gaps[gaps > 0].sum()), int(np.count_nonzero(gaps > 0)))

    @staticmethod
    def _chain(cand, kind, defs):
        """Which candidates are messages (the chain from the first) and each one's length, with the types
        defined by the FMT candidates `defs` (a type is known from the message after its first FMT)."""
        m = len(cand)
        first = np.full(256, m, dtype=np.intp)  # each type's first FMT (candidate index), its length
        size = np.zeros(256, dtype=np.intp)
        lengths = {}
        for i, fmt in defs.items():
            lengths.setdefault(fmt.type_id, set()).add(fmt.length)
            if first[fmt.type_id] == m:
                first[fmt.type_id], size[fmt.type_id] = i, fmt.length
        first[FMT_TYPE], size[FMT_TYPE] = -1, FMT_LENGTH
        idx = np.arange(m)
        known = first[kind] < idx
        length = np.where(known, size[kind], 0)
        for type_id in [t for t, ls in lengths.items() if len(ls) > 1 and t != FMT_TYPE]:
            # lengths that change (FMTs that differ only where a redefinition is not seen): the latest before
            rows = np.flatnonzero(known & (kind == type_id))
            where = np.asarray([i for i, f in defs.items() if f.type_id == type_id])
            length[rows] = np.asarray([defs[w].length for w in where])[np.searchsorted(where, rows) - 1]
        succ = np.where(known, np.searchsorted(cand, cand + length), idx + 1)
        on = np.zeros(m, dtype=bool)
        breaks = np.flatnonzero(succ != idx + 1)
        i = 0
        while i < m:
            k = np.searchsorted(breaks, i)
            j = int(breaks[k]) if k < len(breaks) else m - 1
            on[i:j + 1] = True
            i = int(succ[j])
        return on & known, length

    # ------------------------------------------------------------------ decoding
    def counts(self) -> dict:
        """Message type name -> number of messages (a last message cut short included, as DFReader counts)."""
        ids, n = np.unique(self.types, return_counts=True)
        return {self.formats[int(i)].name: int(c) for i, c in zip(ids, n) if int(i) in self.formats}

    def type_id(self, name: str):
        """The type id of the messages named `name` (the last defined), or None."""
        ids = [i for i, f in self.formats.items() if f.name == name]
        return ids[-1] if ids else None

    def table(self, type_id: int):
        """(structured array of the whole messages of `type_id`, the byte offset where each ends), or None
        when the type cannot be decoded."""
        fmt = self.formats.get(type_id)
        dtype = None if fmt is None else fmt.dtype
        if dtype is None:
            return None
        starts = self.starts[self.types == type_id]
        starts = starts[starts + fmt.length <= len(self.data)]
        payload = np.empty((len(starts), fmt.length - 3), dtype=np.uint8)
        offsets = np.arange(3, fmt.length)
        for a in range(0, len(starts), GATHER_ROWS):  # the gather's index array stays small
            payload[a:a + GATHER_ROWS] = self.data[starts[a:a + GATHER_ROWS, None] + offsets]
        return payload.view(dtype)[:, 0] if len(starts) else np.zeros(0, dtype=dtype), starts + fmt.length

    def first_time_us(self):
        """TimeUS of the first whole message whose type has a TimeUS field (the log's start), or None."""
        stamped = [i for i, f in self.formats.items() if f.field("TimeUS") is not None and f.dtype is not None]
        if not stamped:
            return None
        mask = np.isin(self.types, stamped) & (self.starts + self._lengths <= len(self.data))
        first = np.flatnonzero(mask)
        if not len(first):
            return None
        k = int(first[0])
        fmt = self.formats[int(self.types[k])]
        row = self.data[self.starts[k] + 3:self.starts[k] + fmt.length].view(fmt.dtype)[0]
        return values(fmt, np.asarray([row]), "TimeUS")[0]


def values(fmt: Format, table: np.ndarray, column: str) -> np.ndarray:
    """Column `column` of decoded messages as float64, converted as DFReader converts it (a multiplier's
    division, text that reads as a number; NaN for text that does not)."""
    i = fmt.field(column)
    dtype, divisor, is_text = FORMAT_TYPES[fmt.format[i]]
    raw = table[f"f{i}"]
    if is_text:
        def number(v):
            try:
                return float(text(bytes(v)))
            except ValueError:
                return np.nan
        return np.array([number(v) for v in raw], dtype=float)
    out = raw.astype(float)
    return out / divisor if divisor is not None else out
