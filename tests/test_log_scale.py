"""Bounded memory at scale: reading a log ten times the size of the shared ones peaks below the
per-byte factor `quadfdd.core.memory` estimates logs by (so the estimate that refuses a log before
reading is an upper bound), and a log over the limit is refused with its estimate.

The long logs are written by the suite's writers (`scale_logs`); the peak is measured in a fresh
process (`benchmarks/log_memory.py`, which prints the same numbers). Slow: run with ``-m slow``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import scale_logs
from quadfdd.core.errors import QuadfddError
from quadfdd.core.memory import LOG_PEAK_PER_BYTE
from quadfdd.logs.read import read_log

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["tlog", "ulog", "dataflash"])
def test_reading_a_log_ten_times_the_shared_ones_stays_below_the_estimate(tmp_path, fmt):
    from log_memory import measure

    path = scale_logs.WRITERS[fmt](tmp_path / f"long{scale_logs.SUFFIX[fmt]}", megabytes=25.0)
    size = path.stat().st_size
    assert size > 15e6
    m = measure(path)
    assert m["rows"] > 50_000
    assert m["peak_bytes"] < LOG_PEAK_PER_BYTE[fmt] * size, (m, size)


def test_a_log_over_the_limit_is_refused_before_reading_with_its_estimate(tmp_path, monkeypatch):
    import synthetic_logs as syn

    path = syn.write_tlog(tmp_path / "small.tlog")
    estimate = path.stat().st_size * LOG_PEAK_PER_BYTE["tlog"]
    with pytest.raises(QuadfddError, match=r"reading small.tlog \(0.0 MB tlog\) would need about .* more than the "
                                           r"limit of 1 kB; raise the limit with --max-memory or QUADFDD_MEMORY_LIMIT"):
        read_log(path, max_memory=1000)
    monkeypatch.setenv("QUADFDD_MEMORY_LIMIT", str(int(estimate) - 1))
    with pytest.raises(QuadfddError, match="would need about"):
        read_log(path)
    monkeypatch.setenv("QUADFDD_MEMORY_LIMIT", str(int(estimate) + 1))
    assert len(read_log(path).frame) == 201
