"""Datasets read by columns with their memory estimated first; misleading messages of the campaign
(a nested column, unsorted time, a FIFO) replaced by what is wrong."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.data.dataset import frame_digest, read_frame, sample_period

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")


def _frame(n=100):
    return pd.DataFrame({"run": np.repeat([0, 1], n // 2), "t": np.tile(np.arange(n // 2) * 0.02, 2),
                         "psi": np.linspace(0, 1, n)})


def test_an_unused_nested_column_is_not_read_and_does_not_break_the_digest(tmp_path):
    table = pa.Table.from_pandas(_frame()).append_column("tags", pa.array([[1, 2]] * 100))
    table = table.append_column("meta", pa.array([{"a": 1}] * 100))
    pq.write_table(table, tmp_path / "nested.parquet")
    frame = read_frame(tmp_path / "nested.parquet")
    assert list(frame.columns) == ["run", "t", "psi"]
    pd.testing.assert_frame_equal(frame, _frame())
    full = table.to_pandas()  # a frame with lists and dicts in it still gets a digest
    d1, d2 = frame_digest(full, full.columns), frame_digest(full.assign(tags=[[1, 3]] * 100), full.columns)
    assert d1[:2] == d2[:2] and d1[2] != d2[2]


def test_a_parquet_over_the_memory_limit_is_refused_with_its_estimate(tmp_path, monkeypatch):
    _frame().to_parquet(tmp_path / "d.parquet")
    uncompressed = sum(pq.ParquetFile(tmp_path / "d.parquet").metadata.row_group(0).column(c).total_uncompressed_size
                       for c in range(3))
    monkeypatch.setenv("QUADFDD_MEMORY_LIMIT", str(2 * uncompressed - 1))  # the estimate is 2x the columns' bytes
    with pytest.raises(QuadfddError, match=r"reading 3 column\(s\) of 100 rows of d.parquet would need about "
                                           r".* more than the limit .*QUADFDD_MEMORY_LIMIT"):
        read_frame(tmp_path / "d.parquet")
    assert len(read_frame(tmp_path / "d.parquet", columns=["t"])) == 100  # fewer columns fit
    monkeypatch.setenv("QUADFDD_MEMORY_LIMIT", str(2 * uncompressed))
    assert len(read_frame(tmp_path / "d.parquet")) == 100


def test_unsorted_time_is_named_not_taken_for_a_rate():
    frame = _frame()
    assert sample_period(frame) == pytest.approx(0.02)
    shuffled = frame.sample(frac=1.0, random_state=0).reset_index(drop=True)
    with pytest.raises(QuadfddError, match=r"the time column 't' of run \d goes back at row \d+ .* not in time order; "
                                           r"sort the dataset by 'run' and 't'"):
        sample_period(shuffled)


def test_a_fifo_is_not_a_regular_file(tmp_path):
    from quadfdd.logs.read import read_log

    fifo = tmp_path / "pipe.parquet"
    os.mkfifo(fifo)
    with pytest.raises(UsageError, match="is not a regular file"):
        read_frame(fifo)
    log = tmp_path / "pipe.ulg"
    os.mkfifo(log)
    with pytest.raises(UsageError, match="is not a regular file"):
        read_log(log)
