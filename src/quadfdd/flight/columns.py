"""A flight log's columns as the scorer reads them: a mapping column -> array, each converted at its first read."""

from __future__ import annotations

from collections.abc import Mapping


class FrameColumns(Mapping):
    """The columns of `frame` (a DataFrame) as 1-D arrays (``frame[c].to_numpy()``), each converted at its first
    read and then kept: the scorer reads the columns its model uses, so a log's text columns (its fault labels,
    ~0.3 ms each for 5,000 rows) are never converted; the float columns are converted together at the first
    read of one (one pass over the frame's float block: ~0.1 ms for twenty columns, against ~15 us a column
    read alone). Iterates the frame's column names in order."""

    def __init__(self, frame):
        self._frame, self._names = frame, list(frame.columns)
        self._known, self._arrays = set(self._names), {}
        self._floats = len(set(self._names)) != len(self._names)  # (duplicate names: each column read alone)

    def __getitem__(self, name):
        array = self._arrays.get(name)
        if array is None:
            if name not in self._known:
                raise KeyError(name)
            if not self._floats:
                self._floats = True
                import numpy as np

                floats = self._frame.select_dtypes(include=[np.float64])
                self._arrays.update(zip(floats.columns, floats.to_numpy().T))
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
