"""An alarm's explanation reads the recent samples' arrays as they are: the namer's angle offsets from an array
are the frame's to the bit (NaN rows included), an explanation computed at once (no pauses) is the one a worker
computes (with them), the scorer's series joined from its chunks are those of one sample at a time, and a log's
score builds its charts' frame and diagnosis when they are read (pickled, their values)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import flight_sim as fs

pytest.importorskip("pyulog")

from quadfdd.core import schema  # noqa: E402
from quadfdd.fdd.namer import _nan_mean  # noqa: E402
from quadfdd.fdd.result import Diagnosis  # noqa: E402
from quadfdd.flight.scoring import explain as explain_module  # noqa: E402
from quadfdd.flight.scoring.scored import ScoredSeries  # noqa: E402


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return fs.model_and_faulty(tmp_path_factory.mktemp("explain"))


def test_the_column_means_of_an_array_are_the_frames_to_the_bit():
    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 8, 9, 17, 130, 1001):
        x = rng.normal(size=(n, 5)) * 10.0 ** rng.uniform(-3, 3, size=5)
        x[rng.random(x.shape) < 0.2] = np.nan
        x[:, 4] = np.nan  # a column without a number: NaN, as the frame's mean
        want = pd.DataFrame(x[:, 1:4], columns=schema.ANGLES).mean().to_numpy()
        np.testing.assert_array_equal(_nan_mean(x[:, 1:4]), want)
        assert np.isnan(_nan_mean(x[:, 4:])[0])


def test_the_namer_reads_the_angles_from_an_array_as_from_the_frame(flight):
    model, log = flight
    fdd = model.fdd_
    assert fdd.namer.angles_direct(fdd)  # the flight models' coarse monitor has the angles
    angles = log.frame[schema.ANGLES].to_numpy()[-300:].copy()
    angles[5] = np.nan
    run = pd.DataFrame({schema.TIME: np.arange(len(angles)) * 0.01, **dict(zip(schema.ANGLES, angles.T))})
    for first in (0, 17):
        a, b = (Diagnosis(run=0, label=None, detected=True, first_alarm=first, delay=None, stages={}) for _ in "ab")
        fdd.namer.coarse(fdd, a, run)
        fdd.namer.coarse(fdd, b, None, angles=angles)
        assert a.angle_offsets == b.angle_offsets and a.channels == b.channels and a.evidence == b.evidence


def test_an_explanation_at_once_is_the_one_a_worker_computes(flight, monkeypatch):
    model, log = flight
    calls = []
    real = explain_module.explain

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return real(*args, **kwargs)

    monkeypatch.setattr("quadfdd.flight.scoring.explain_queue.explain", spy)
    sc = model.scorer(use_core=False)
    sc.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    sc.close()
    assert calls and all(kw == {"pause": None} for _, kw in calls)  # offline: no pauses
    paused = []
    monkeypatch.setattr(explain_module, "_pause", lambda: paused.append(1))
    for args, _ in calls:
        assert explain_module.explain(*args, pause=explain_module._pause) == real(*args, pause=None)
    assert paused  # the worker's explanation paused between its steps


def test_the_series_joined_from_chunks_are_those_of_one_sample_at_a_time(flight):
    model, log = flight
    cols = {c: log.frame[c].to_numpy() for c in log.frame.columns}
    whole = model.scorer(use_core=False)
    whole.update(cols)
    whole.close()
    rows = model.scorer(use_core=False)
    n = len(log.frame)
    for a in range(0, n, 997):  # chunks of several sizes, joined by `ScoredSeries.data` at each read
        rows.update({c: v[a:a + 997] for c, v in cols.items()})
        assert len(rows.series["t"]) == rows.counts.scored
    rows.close()
    assert set(whole.series) == set(rows.series)
    np.testing.assert_array_equal(rows.series["t"], whole.series["t"])
    for k, v in whole.series.items():
        np.testing.assert_allclose(rows.series[k], v, rtol=1e-12, atol=1e-300)  # chunked products: to rounding
    assert whole.series["motor_x"].shape == (len(whole.series["t"]), len(model.fdd_.variables_["motor"]))
    empty = ScoredSeries(["detection"]).data
    assert empty["t"].shape == (0,) and empty["motor_x"].shape == (0, 0)


def test_a_scores_frame_and_diagnosis_are_computed_when_read_and_pickled_as_values(flight):
    import pickle

    from quadfdd.flight.log_score import _Deferred

    model, log = flight
    score = model.diagnose(log)
    assert isinstance(score.__dict__["_diagnosis"], _Deferred)  # not built by diagnose
    copy = pickle.loads(pickle.dumps(score))  # pickled: the values, computed
    assert not isinstance(copy.__dict__["_frame"], _Deferred)
    diag = score.diagnosis
    assert diag is score.diagnosis  # computed once, then kept
    assert len(diag.t) == score.n_scored == len(diag.stages["detection"].t2) == len(score.frame)
    np.testing.assert_array_equal(score.frame[schema.TIME].to_numpy(), diag.t)
    assert copy.diagnosis.to_dict() == diag.to_dict() and copy.frame.equals(score.frame)
    assert diag.verdict() == score.verdict or score.loss_of_control is not None or score.status == "inconclusive"
