"""What pymavlink's DFReader reads of the fields the DataFlash reader uses: the reference
`quadfdd.logs.dataflash` is compared with (it read the logs through DFReader until it parsed them with
numpy). The same rows, counts and first time stamp, gathered message by message as a DFReader user
writes it: ``recv_match`` over the wanted types, ``getattr`` of each field.
"""

from __future__ import annotations

import numpy as np

from quadfdd.logs.dataflash import ATTITUDE_SOURCES, FALLBACKS, FIELDS, TEXT, WANTED, field_reader
from quadfdd.logs.quiet import silenced_output


def dfreader_collect(path):
    """(rows, counts, first TimeUS, where the reading stopped) of `path` through DFReader; rows as
    `quadfdd.logs.dataflash._rows` gives them (float arrays with the message's end offset last, tuples of
    text for PARM and MSG). DFReader's indexer stops at a header of a type no FMT defined: `stopped` is
    the byte offset after the last message it indexed."""
    from pymavlink import DFReader

    with silenced_output():  # the indexer prints a line per bad byte
        reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
        counts = {reader.formats[i].name: int(c) for i, c in enumerate(reader.counts) if c and i in reader.formats}
        t0 = None
        while (msg := reader.recv_msg()) is not None:
            if "TimeUS" in msg.get_fieldnames():
                t0 = msg.TimeUS
                break
        rows = _rows(reader, [k for k in WANTED if k not in FALLBACKS])
        for kind, instead in FALLBACKS.items():
            if counts.get(kind) and not _has(rows, instead) and kind not in rows:
                if instead == "ATT" and any(_has(rows, k) for k in ATTITUDE_SOURCES):
                    continue
                rows.update(_rows(reader, [kind]))
    counts.pop("FMT", None)
    stopped = max((o[-1] + reader.formats[i].len for i, o in enumerate(reader.offsets) if o and i in reader.formats),
                  default=0)
    return rows, counts, t0, stopped


def _has(rows, kind):
    return rows.get(kind) is not None and len(rows[kind]) > 0


def _rows(reader, types):
    reader.rewind()
    pending, fields_of = {}, {}
    while (msg := reader.recv_match(type=types)) is not None:
        kind = msg.get_type()
        if kind == "RCOU":
            row = (msg.TimeUS,) + tuple(getattr(msg, f"C{c}", 0) for c in range(1, 15))
        else:
            fields = fields_of.get(kind)
            if fields is None:
                fields = fields_of[kind] = field_reader(kind, msg.get_fieldnames())
            row = tuple(getattr(msg, f, np.nan) if isinstance(f, str) else f for f in fields)
        if kind not in TEXT:
            row += (reader.offset,)
        pending.setdefault(kind, []).append(row)
    return {kind: rows if kind in TEXT else _floats(rows) for kind, rows in pending.items()}


def _floats(rows):
    def number(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return np.nan
    return np.array([[number(v) for v in r] for r in rows], dtype=float)


def assert_same_rows(mine: dict, reference: dict, until=None) -> None:
    """`mine` (the reader's rows) hold what `reference` (DFReader's) hold, field for field (NaN equal to
    NaN); with `until` (a byte offset) only the messages that end by then are compared."""
    mine = {k: v for k, v in mine.items() if k != "_types"}
    if until is None:
        assert sorted(mine) == sorted(reference), (sorted(mine), sorted(reference))
    for kind, want in reference.items():
        got = mine.get(kind)
        assert got is not None, kind
        if kind in TEXT:
            assert len(got) >= len(want) if until is not None else len(got) == len(want), kind
            for a, b in zip(got, want):
                assert len(a) == len(b) == len(FIELDS[kind]), kind
                for x, y in zip(a, b):
                    assert x == y or (x != x and y != y), (kind, a, b)
            continue
        if until is not None:
            want, got = want[want[:, -1] <= until], got[got[:, -1] <= until]
        np.testing.assert_array_equal(got, want, err_msg=kind)
