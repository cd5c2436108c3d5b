"""A flight log's columns as the scorer reads them: a mapping column -> array, each converted at its first read."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


class FrameColumns(Mapping):
    """The columns of `frame` (a DataFrame) as 1-D arrays (``frame[c].to_numpy()``), each converted at its first
    read and then kept: the scorer reads the columns its model uses, so a log's text columns (its fault labels,
    ~0.3 ms each for 5,000 rows) are never converted; the number and flag columns are taken together at the
    first read of any column, straight from the frame's blocks (`_numeric_columns`: ~10 us, against ~0.3 ms for
    ``select_dtypes`` and ~15 us a column read alone, the machine's caches cold, as at a log's start). Iterates
    the frame's column names in order."""

    def __init__(self, frame):
        self._frame, self._names = frame, frame.columns.tolist()  # (tolist: a third of iterating the names)
        self._known, self._arrays = set(self._names), {}
        self._taken = len(set(self._names)) != len(self._names)  # (duplicate names: each column read alone)

    def __getitem__(self, name):
        array = self._arrays.get(name)
        if array is None:
            if name not in self._known:
                raise KeyError(name)
            if not self._taken:
                self._taken = True
                self._arrays.update(_numeric_columns(self._frame, self._names))
                array = self._arrays.get(name)
            if array is None:
                array = self._arrays[name] = self._frame[name].to_numpy()
        return array

    def __contains__(self, name) -> bool:
        return name in self._known

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)


def _numeric_columns(frame, names) -> dict:
    """Name -> the values (read-only, no copy) of each column of `frame` (column names `names`, unique) that
    pandas holds in a numpy block of numbers or flags, the same arrays as ``frame[c].to_numpy()``: read from
    pandas' block manager, one block at a time; its float columns by ``select_dtypes`` where the frame has no
    such manager (another pandas)."""
    try:
        blocks = frame._mgr.blocks
        out = {}
        for block in blocks:
            values = block.values
            if isinstance(values, np.ndarray) and values.ndim == 2 and values.dtype.kind in "biuf":
                values = values.view()
                values.flags.writeable = False  # as pandas gives them: a log's frame is never written through
                out.update(zip((names[j] for j in block.mgr_locs.as_array), values))
        return out
    except AttributeError:
        floats = frame.select_dtypes(include=[np.float64])
        return dict(zip(floats.columns, floats.to_numpy().T))


class Rows(Mapping):
    """The rows `rows` (a slice; default all) of each column of `cols` (a mapping column -> 1-D array, or ->
    one value: one sample) as 1-D arrays, each taken at its first read and then kept: the reference path
    reads the columns its model uses, so a log's text columns are never converted (~0.3 ms each for 5,000
    rows). Iterates the names of `cols`."""

    def __init__(self, cols, rows: slice = slice(None)):
        self._cols, self._rows, self._arrays = cols, rows, {}

    def __getitem__(self, name):
        array = self._arrays.get(name)
        if array is None:
            array = self._arrays[name] = np.atleast_1d(np.asarray(self._cols[name]))[self._rows]
        return array

    def __contains__(self, name) -> bool:
        return name in self._cols

    def __iter__(self):
        return iter(self._cols)

    def __len__(self) -> int:
        return len(self._cols)


class Overlay(dict):
    """Values computed from the columns `cols` (a mapping), read like one mapping with them: a column is read
    from `cols` at its first use and then kept (a dict copy of `cols` would read every column, the text ones
    too); what is set here hides the column of the same name."""

    def __init__(self, cols, values=()):
        super().__init__(values)
        self._cols = cols

    def __missing__(self, name):
        value = self[name] = self._cols[name]
        return value

    def __contains__(self, name) -> bool:
        return dict.__contains__(self, name) or name in self._cols
