"""A flight log's columns as the scorer reads them: a mapping column -> array, each converted at its first read."""

from __future__ import annotations

from collections.abc import Mapping


class FrameColumns(Mapping):
    """The columns of `frame` (a DataFrame) as 1-D arrays (``frame[c].to_numpy()``), each converted at its first
    read and then kept: the scorer reads the columns its model uses, so a log's text columns (its fault labels,
    ~0.3 ms each for 5,000 rows) are never converted. Iterates the frame's column names in order."""

    def __init__(self, frame):
        self._frame, self._names = frame, list(frame.columns)
        self._known, self._arrays = set(self._names), {}

    def __getitem__(self, name):
        array = self._arrays.get(name)
        if array is None:
            if name not in self._known:
                raise KeyError(name)
            array = self._arrays[name] = self._frame[name].to_numpy()
        return array

    def __contains__(self, name) -> bool:
        return name in self._known

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)
