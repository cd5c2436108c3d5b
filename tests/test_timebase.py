"""The time base: damaged stamps are dropped, logger pauses kept, the grid bounded."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.logs.timeline.timebase import (
    MAX_GRID_ROWS,
    native_rate,
    plausible_order,
    time_outliers,
    uniform_grid,
)

DT = 0.02


def clock(n=200):
    return np.arange(n) * DT


@pytest.mark.parametrize("where, value", [(40, 1e8), (40, -5.0), (40, 3.0), (0, 1e8), (199, 1e8), (199, 0.5),
                                          (0, -1e8)])
def test_one_damaged_stamp_is_dropped_and_nothing_else(where, value):
    t = clock()
    t[where] = value
    mask = time_outliers(t)
    assert np.flatnonzero(mask).tolist() == [where]
    idx, n = plausible_order(t)
    assert n == 1 and idx.tolist() == [i for i in range(200) if i != where]


def test_a_short_run_of_damaged_stamps_and_non_finite_ones():
    t = clock()
    t[50:53] = [7e5, 7e5 + DT, 7e5 + 2 * DT]  # three consecutive messages, one damaged block
    t[90] = np.nan
    t[120] = np.inf
    assert np.flatnonzero(time_outliers(t)).tolist() == [50, 51, 52, 90, 120]


def test_a_logger_pause_is_data_not_damage():
    t = np.r_[clock(100), 100.0 + clock(100)]  # a 98 s pause the following samples confirm
    assert not time_outliers(t).any()
    assert native_rate(t) == pytest.approx(1 / DT)  # the pause does not lower the rate
    from quadfdd.logs.timeline.repairs import stream_repairs

    grid = np.arange(0, 100.0 + 99 * DT, 0.5)
    rows, (gap,) = stream_repairs("x", t, {"v": np.ones(t.size)}, grid)
    assert gap["kind"] == "gap" and gap["start_s"] == pytest.approx(99 * DT) and gap["stop_s"] == pytest.approx(100.0)
    np.testing.assert_array_equal(rows, (grid > 99 * DT) & (grid < 100.0))  # the rows across the pause
    early = np.r_[0.0, 0.2 + clock(100)]  # a first sample before a short pause (a real PX4 log has one)
    assert not time_outliers(early).any()


def test_the_rate_is_the_mean_over_jittered_intervals():
    t = np.cumsum(np.tile([0.044, 0.052], 50))  # PX4 stamps 20 Hz topics at 44/52 ms
    assert native_rate(t) == pytest.approx(99 / (50 * 0.052 + 49 * 0.044))  # 99 intervals, from 0.044 s on
    from quadfdd.logs.timeline.repairs import stream_repairs

    rows, found = stream_repairs("x", t, {"v": np.ones(t.size)}, np.arange(t[0], t[-1], 0.01))
    assert not rows.any() and found == []  # jitter is no gap


def test_rows_bridged_across_one_nan_sample_are_marked_repaired():
    """One sample set aside (NaN) of a 10 Hz stream leaves an interval of two periods, no gap: the rows inside it
    are interpolated across the missing sample, as its note says, and marked repaired; the rows on samples not."""
    from quadfdd.logs.timeline.repairs import stream_repairs

    t = np.arange(0.0, 5.0, 0.1)
    v = np.ones(t.size)
    v[20] = np.nan
    grid = t + 0.03  # the time base's rows between the samples
    rows, (nan,) = stream_repairs("x", t, {"v": v}, grid)
    assert nan["kind"] == "nan" and "the rows across them are marked repaired" in nan["note"]
    assert np.flatnonzero(rows).tolist() == [19, 20]  # the two rows between samples 19 and 21
    rows, _ = stream_repairs("x", t, {"v": v}, t)
    assert np.flatnonzero(rows).tolist() == [20]  # the row at the missing sample's own time


def test_the_grid_is_bounded():
    assert uniform_grid(0.0, 1.0, 10.0).size == 11
    with pytest.raises(QuadfddError, match="would hold 1e\\+07 rows, more than 2,000,000; give a lower rate"):
        uniform_grid(0.0, 10.0, 1e6)
    with pytest.raises(QuadfddError, match="more than 48 h: the log's time stamps are corrupt"):
        uniform_grid(0.0, 1e8, 1e-3)
    with pytest.raises(QuadfddError, match="span nan s"):
        uniform_grid(0.0, np.nan, 1.0)
    assert MAX_GRID_ROWS >= 2 * 3600 * 250  # two hours at the highest default rate fit
