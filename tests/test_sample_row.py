"""The single-row path (`FlightScorer.update_row`: `quadfdd.flight.scoring.row.sample_row` over the buffers of
`quadfdd.flight.scoring.row.row_path`) against the numpy reference path fed the whole flight at once: the
same counts, events, episodes (their peaks), explanations and verdict, every scored sample's statistics
to 1e-12; compiled, as plain loops, with NUMBA_DISABLE_JIT, and mixed with chunks."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import flight_sim as fs
from quadfdd.flight.scoring import core_layout
from quadfdd.flight.scoring.loops import sample_core
from quadfdd.flight.scoring.row import sample_row

pytest.importorskip("pyulog")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    model, faulty = fs.model_and_faulty(tmp_path_factory.mktemp("row"), duration=40, fault_at=25.0)
    frame = faulty.frame.copy()
    n = len(frame)
    frame.loc[n // 3:n // 3 + 40, "armed"] = False  # a landing and a new take-off
    frame["landed"] = False
    frame.loc[n // 2:n // 2 + 5, "theta"] = np.nan  # unusable rows
    frame["repaired"] = False
    frame.loc[2 * n // 3:2 * n // 3 + 30, "repaired"] = True
    frame["armed"] = frame["armed"].astype(object)
    frame.loc[n // 4:n // 4 + 3, "armed"] = None  # unknown: neither grounds nor disarms
    return model, frame


@pytest.fixture(scope="module")
def compiled():
    """The compiled core; the test skips without numba."""
    core = core_layout.compiled_core()
    if core is None:
        pytest.skip("numba is not installed")
    return core


def _reference(model, frame, keep_series=True):
    sc = model.scorer(use_core=False, keep_series=keep_series)
    sc.update({c: frame[c].to_numpy() for c in frame.columns})
    sc.close()
    return sc


def _rows(model, frame, kernels, keep_series=False, chunk_every=0):
    """The closed scorer of `frame` fed row by row through `update_row` (every `chunk_every`-th stretch of 7 rows
    through `update` instead), with the core's loops `kernels`; and how often each `score_row` status came."""
    sc = model.scorer(use_core=False, keep_series=keep_series)
    sc.attach_core(kernels)
    sc.prepare_rows()
    assert sc._row is not None
    statuses = []
    kernel = sc._row.kernel

    def counted(*args):
        statuses.append(kernel(*args))
        return statuses[-1]

    sc._row.kernel = counted
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    records = frame.to_dict("records")
    i = 0
    while i < len(records):
        if chunk_every and (i // 7) % chunk_every == 1:
            sc.update({c: v[i:i + 7] for c, v in cols.items()})
            i += 7
            continue
        sc.update_row(records[i])
        i += 1
    sc.close()
    return sc, np.bincount(np.array(statuses, dtype=int), minlength=3)


def _same(ref, row, series: bool):
    assert vars(ref.counts) == vars(row.counts)
    assert sorted((e.t, e.kind, e.stage, e.message, str(e.data.get("rule"))) for e in ref.events) == \
        sorted((e.t, e.kind, e.stage, e.message, str(e.data.get("rule"))) for e in row.events)
    key = [(e.confirmed_s, e.rule, e.start_s, str(e.stop_s)) for e in ref.episodes]
    assert sorted(key) == sorted((e.confirmed_s, e.rule, e.start_s, str(e.stop_s)) for e in row.episodes)
    order = sorted(range(len(key)), key=key.__getitem__)
    mine = sorted(range(len(row.episodes)), key=lambda j: (row.episodes[j].confirmed_s, row.episodes[j].rule,
                                                            row.episodes[j].start_s, str(row.episodes[j].stop_s)))
    for a, b in zip(order, mine):
        assert row.episodes[b].peak == pytest.approx(ref.episodes[a].peak, rel=1e-12)
        _close(row.episodes[b].explanation, ref.episodes[a].explanation)
    assert (ref.first_t, ref.last_t) == (row.first_t, row.last_t)
    _close(ref.verdict.to_dict(), row.verdict.to_dict())
    if series:
        for k, v in ref.series.items():
            np.testing.assert_allclose(np.asarray(row.series[k], dtype=float), np.asarray(v, dtype=float),
                                       rtol=1e-12, atol=1e-12, err_msg=k)


def _close(a, b):
    """Two explanations agree: their text and names exactly, their numbers to 1e-9 (the core's arithmetic
    against numpy's)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b)
        for k in a:
            _close(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _close(x, y)
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
    else:
        assert a == b


def test_the_compiled_row_path_scores_as_the_reference(flight, compiled):
    model, frame = flight
    ref = _reference(model, frame)
    assert ref.episodes and ref.counts.grounded and ref.counts.unusable and ref.counts.repaired
    row, statuses = _rows(model, frame, compiled)
    # most rows cost one compiled call and nothing else; the others were finished by the scorer
    assert statuses[sample_row.ROW_QUIET] > 0.95 * len(frame) and statuses[sample_row.ROW_LOUD] > 0
    _same(ref, row, series=False)
    row, statuses = _rows(model, frame, compiled, keep_series=True)  # every airborne row finished: the series
    assert statuses[sample_row.ROW_LOUD] > 0.5 * len(frame)
    _same(ref, row, series=True)


def test_rows_and_chunks_fed_in_turn_score_as_the_reference(flight, compiled):
    model, frame = flight
    row, statuses = _rows(model, frame, compiled, chunk_every=3)
    assert statuses[sample_row.ROW_QUIET] > 0.5 * len(frame)
    _same(_reference(model, frame, keep_series=False), row, series=False)


def test_a_value_the_row_cannot_hold_goes_the_general_path(flight, compiled):
    """A one-element array, or text, in a sample: the general path scores that sample, with the same result."""
    model, frame = flight
    part = frame.iloc[1000:1600].reset_index(drop=True)
    sc = model.scorer(use_core=False, keep_series=False)
    sc.attach_core(compiled)
    for i, rec in enumerate(part.to_dict("records")):
        if i % 10 == 3:
            rec = {**rec, "phi": np.array([rec["phi"]])}
        sc.update_row(rec)
    sc.close()
    _same(_reference(model, part, keep_series=False), sc, series=False)


def test_samples_without_some_inputs_score_as_the_reference(flight, compiled):
    """Inputs missing between present ones (the battery, the landed flag): the row packs the runs between them."""
    model, frame = flight
    part = frame.drop(columns=["battery_v", "landed"]).iloc[800:2000].reset_index(drop=True)
    row, statuses = _rows(model, part, compiled)
    assert len(row._row._runs) > 1 and statuses[sample_row.ROW_QUIET] > 0.5 * len(part)
    _same(_reference(model, part, keep_series=False), row, series=False)


def test_the_plain_loops_of_the_row_path_score_as_the_reference(flight):
    """`score_row` uncompiled over the plain loops of the core (what numba compiles)."""
    model, frame = flight
    part = frame.iloc[900:1500].reset_index(drop=True)
    ref = _reference(model, part)
    assert ref.counts.scored > 300 and ref.counts.unusable and ref.counts.repaired and ref.episodes
    row, statuses = _rows(model, part, sample_core)
    assert statuses[sample_row.ROW_QUIET] > 0.5 * len(part)
    _same(ref, row, series=False)


SCRIPT = """
import sys
import pandas as pd
from quadfdd.flight.model import FlightFDD
from quadfdd.flight.scoring.loops import sample_core_compiled
assert not hasattr(sample_core_compiled.score_row, "py_func"), "numba compiled"
model = FlightFDD.load(sys.argv[1])
frame = pd.read_pickle(sys.argv[2])
ref = model.scorer(use_core=False, keep_series=False)
ref.update({c: frame[c].to_numpy() for c in frame.columns})
ref.close()
row = model.scorer(use_core=True, keep_series=False)
row.prepare_rows()
assert row._row is not None
for rec in frame.to_dict("records"):
    row.update_row(rec)
row.close()
assert vars(ref.counts) == vars(row.counts), (vars(ref.counts), vars(row.counts))
assert [(e.t, e.kind, e.message) for e in ref.events] == [(e.t, e.kind, e.message) for e in row.events]
assert (ref.verdict.status, ref.verdict.components) == (row.verdict.status, row.verdict.components)
assert [(e.rule, e.start_s, e.stop_s) for e in ref.episodes] == [(e.rule, e.start_s, e.stop_s) for e in row.episodes]
print("same", ref.counts.scored, len(ref.events))
"""


def test_with_numba_disabled_the_row_path_scores_as_the_reference(flight, tmp_path):
    pytest.importorskip("numba")
    model, frame = flight
    path = model.save(tmp_path / "model.zip")
    part = frame.iloc[1000:1400].reset_index(drop=True)
    part.to_pickle(tmp_path / "frame.pkl")
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run([sys.executable, "-c", SCRIPT, str(path), str(tmp_path / "frame.pkl")], env=env,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.startswith("same") and int(res.stdout.split()[1]) > 100


def test_counts_and_times_read_mid_flight_include_the_quiet_rows(flight, compiled):
    """What quiet rows counted is kept in the row path's buffers: the scorer's counts and times read it."""
    model, frame = flight
    part = frame.iloc[1000:1500].reset_index(drop=True)
    ref = model.scorer(use_core=False, keep_series=False)
    ref.update({c: part[c].to_numpy() for c in part.columns})
    sc = model.scorer(use_core=False, keep_series=False)
    sc.attach_core(compiled)
    for rec in part.to_dict("records"):
        sc.update_row(rec)
    assert sc._row.finished < len(part) // 2  # most rows were quiet: nothing of them reached the scorer's objects
    assert sc.last_t == ref.last_t  # (read first: reading any of them brings them all up to date)
    assert sc.first_t == ref.first_t and vars(sc.counts) == vars(ref.counts)


def test_a_live_monitor_loads_its_row_path_before_its_first_sample(flight):
    if core_layout.compiled_core() is None:
        pytest.skip("numba is not installed")
    from quadfdd.flight.live import LiveMonitor

    model, _ = flight
    mon = LiveMonitor(model)
    assert mon.scorer._row is not None and mon.scorer._row.kernel.signatures  # compiled (or loaded) already
