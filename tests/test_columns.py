"""A log's columns as the scorer reads them (`quadfdd.flight.columns.FrameColumns`): the arrays of the frame's
own columns, whichever is read first (the number and flag columns taken from the frame's blocks together)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadfdd.flight.columns import FrameColumns, Overlay, Rows


def _frame():
    rng = np.random.default_rng(3)
    return pd.DataFrame({"t": np.arange(6) / 10, "theta": rng.normal(size=6), "armed": [True] * 5 + [False],
                         "fault": ["none"] * 6, "V1": rng.normal(size=6), "n": np.arange(6)})


@pytest.mark.parametrize("first", ["t", "armed", "fault", "n"])
def test_every_column_is_the_frames_own_whichever_is_read_first(first):
    frame = _frame()
    cols = FrameColumns(frame)
    cols[first]
    for c in frame.columns:
        want = frame[c].to_numpy()
        assert cols[c].dtype == want.dtype and np.array_equal(cols[c], want), c
        if want.dtype.kind != "O":  # read-only, as pandas gives them: the scorer never writes through to the frame
            assert cols[c].flags.writeable == want.flags.writeable, c
    assert list(cols) == list(frame.columns) and len(cols) == len(frame.columns) and "V1" in cols
    with pytest.raises(KeyError):
        cols["absent"]


def test_a_frame_with_a_repeated_name_reads_each_column_as_pandas_does():
    frame = pd.concat([_frame(), _frame()[["theta"]]], axis=1)
    cols = FrameColumns(frame)
    assert cols["theta"].shape == frame["theta"].to_numpy().shape == (6, 2)
    assert np.array_equal(cols["V1"], frame["V1"].to_numpy())


def test_rows_reads_each_column_at_its_first_use_as_the_chunks_own_rows():
    frame = _frame()
    cols = FrameColumns(frame)
    rows = Rows(cols, slice(2, 5))
    assert np.array_equal(rows["theta"], frame["theta"].to_numpy()[2:5]) and rows["theta"] is rows["theta"]
    assert "fault" not in cols._arrays  # a text column is converted only when read
    assert list(rows) == list(frame.columns) and len(rows) == len(frame.columns) and "V1" in rows
    one = Rows({"t": 0.5, "armed": True})  # one sample: each value as an array of one
    assert one["t"].shape == (1,) and one["armed"].dtype == bool
    with pytest.raises(KeyError):
        rows["absent"]


def test_an_overlay_reads_what_it_lacks_from_the_columns_and_hides_them_where_it_has_its_own():
    cols = FrameColumns(_frame())
    over = Overlay(cols, {"theta": np.zeros(6), "new": np.ones(6)})
    assert np.array_equal(over["theta"], np.zeros(6)) and np.array_equal(over["V1"], cols["V1"])
    assert "V1" in over and "new" in over and "absent" not in over
    over.update({"V1": np.full(6, 2.0)})
    assert np.array_equal(over["V1"], np.full(6, 2.0))
    with pytest.raises(KeyError):
        over["absent"]
