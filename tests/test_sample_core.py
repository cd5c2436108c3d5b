"""The scorer's compiled sample core (`quadfdd.flight.scoring.loops.sample_core`) against the numpy reference path:
the same counts, events, episodes and verdict, and every scored sample's statistics equal bit for bit, on
synthetic flights (fed at once and sample by sample; the loops compiled and run as plain Python) and on
the shared logs (skipped when ../shared/data is absent)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import flight_sim as fs
from quadfdd.flight.scoring import core_layout
from quadfdd.flight.scoring.core_layout import CoreLayout
from quadfdd.flight.scoring.loops import sample_core
from shared_data import DATA, shared_log, shared_log_names

pytest.importorskip("pyulog")


@pytest.fixture
def compiled():
    """The compiled sample core (the test is skipped without numba)."""
    core = core_layout.compiled_core()
    if core is None:
        pytest.skip("numba is not installed")
    return core


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return fs.model_and_faulty(tmp_path_factory.mktemp("core"), duration=40, fault_at=25.0)


def _scored(model, frame, kernels, sizes=None):
    """The closed scorer of `frame` fed in chunks of `sizes` (cycled; None: at once), with `kernels` the
    sample core's loops (None: the reference path)."""
    sc = model.scorer(use_core=False)
    sc.attach_core(kernels)
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    sizes = sizes or [len(frame)]
    i, k = 0, 0
    while i < len(frame):
        n = sizes[k % len(sizes)]
        sc.update({c: v[i:i + n] for c, v in cols.items()})
        i, k = i + n, k + 1
    sc.close()
    return sc


def _document(model, log, use_core: bool) -> str:
    """The result document of `log` diagnosed by one path (JSON text: NaN compares equal to NaN there)."""
    return json.dumps(model.diagnose(log, use_core=use_core).to_dict())


def _same(a, b):
    """Two closed scorers agree: counts, events (kinds, times, rules), episodes, verdict; statistics bit for bit."""
    assert vars(a.counts) == vars(b.counts)
    # (in time order: a chunk's plausibility findings are told before its rules' events, whatever the chunking)
    assert sorted((e.t, e.kind, e.stage, str(e.data.get("rule"))) for e in a.events) == \
        sorted((e.t, e.kind, e.stage, str(e.data.get("rule"))) for e in b.events)
    assert sorted((e.confirmed_s, e.rule, e.start_s, str(e.stop_s)) for e in a.episodes) == \
        sorted((e.confirmed_s, e.rule, e.start_s, str(e.stop_s)) for e in b.episodes)
    assert (a.verdict.status, a.verdict.components) == (b.verdict.status, b.verdict.components)
    for k, v in a.series.items():
        np.testing.assert_array_equal(np.asarray(b.series[k], dtype=float), np.asarray(v, dtype=float), err_msg=k)


def _with_gaps(frame):
    """The flight with what the gate must see: a landing and a new take-off, unusable and repaired rows."""
    f = frame.copy()
    n = len(f)
    f.loc[n // 3:n // 3 + 40, "armed"] = False
    f["landed"] = False
    f.loc[n // 2:n // 2 + 5, "theta"] = np.nan
    f["repaired"] = False
    f.loc[2 * n // 3:2 * n // 3 + 30, "repaired"] = True
    return f


def test_the_compiled_core_scores_as_the_reference(flight, compiled):
    model, log = flight
    frame = _with_gaps(log.frame)
    ref = _scored(model, frame, None)
    assert ref._core is None and ref.episodes and ref.counts.grounded and ref.counts.unusable
    fast = _scored(model, frame, compiled)
    assert fast._core is not None
    _same(ref, fast)
    _same(ref, _scored(model, frame, compiled, [1, 7, 30]))


def test_the_plain_loops_score_as_the_reference(flight):
    """The same loops uncompiled (what numba compiles), on a short stretch fed sample by sample."""
    model, log = flight
    frame = _with_gaps(log.frame).iloc[900:1500].reset_index(drop=True)
    ref = _scored(model, frame, None)
    assert ref.counts.scored > 300 and ref.counts.unusable and ref.counts.repaired and ref.episodes
    _same(ref, _scored(model, frame, sample_core, [1, 50]))


def test_raw_angles_and_the_high_passed_heading_score_as_the_reference(flight, compiled):
    """A model of the raw angles (the heading high-passed: its filter in the core's state)."""
    from quadfdd.flight.model import FlightFDD

    model, log = flight
    frame = _with_gaps(log.frame)
    raw = FlightFDD(angles="raw").fit([log.before_onset(1.0)])
    assert "highpass" in raw.angles_used_.values()
    _same(_scored(raw, frame, None), _scored(raw, frame, compiled, [3, 1, 100]))


def test_without_numba_the_reference_path_runs(flight, monkeypatch):
    monkeypatch.setattr(core_layout, "compiled_core", lambda: None)
    model, log = flight
    sc = model.scorer(use_core=True)
    sc.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    assert sc._core is None and sc.counts.scored


@pytest.mark.parametrize("running", [False, True])
def test_the_default_takes_the_core_once_loading_it_pays(flight, monkeypatch, compiled, running):
    """The default chooses by what loading the core costs the process now (numba running in it or not), counting
    the samples of every flight it chose for: a process scoring many short logs takes the core after a few."""
    model, log = flight
    cols = {c: log.frame[c].to_numpy() for c in log.frame.columns}
    assert model.scorer(use_core=False)._core is None and model.scorer(use_core=True)._core is not None
    monkeypatch.setattr(core_layout, "numba_running", lambda: running)
    monkeypatch.setattr(core_layout, "core_loaded", lambda: False)
    monkeypatch.setattr(core_layout, "_chosen_samples", 0)
    monkeypatch.setattr(core_layout, "CORE_MIN_SAMPLES", 120)
    monkeypatch.setattr(core_layout, "CORE_WARM_MIN_SAMPLES", 60)
    need = 60 if running else 120
    chosen = []
    for n in (need // 2 - 1, 1, need // 2, 5):  # (the process's samples: need/2 - 1, need/2, need, need + 5)
        sc = model.scorer()  # decided at the first samples
        assert sc._core is None
        sc.update({c: v[:n] for c, v in cols.items()})
        chosen.append(sc._core is not None)
    assert chosen == [False, False, True, True]


def test_the_default_takes_the_core_once_it_is_loaded(flight, monkeypatch, compiled):
    """A process that has scored a flight by the core takes it for the next flight whatever its size."""
    model, log = flight
    cols = {c: v[:3] for c, v in ((c, log.frame[c].to_numpy()) for c in log.frame.columns)}
    monkeypatch.setattr(core_layout, "_chosen_samples", 0)
    monkeypatch.setattr(core_layout, "CORE_MIN_SAMPLES", 10**9)
    monkeypatch.setattr(core_layout, "CORE_WARM_MIN_SAMPLES", 10**9)
    sc = model.scorer(use_core=True)
    sc.update({c: log.frame[c].to_numpy() for c in log.frame.columns})
    assert core_layout.core_loaded()
    sc = model.scorer()
    sc.update(cols)
    assert sc._core is not None


def test_either_path_gives_the_same_result_document(flight, compiled):
    """What a user reads of a flight (`LogScore.to_dict`: verdict, episodes, explanations, contributions, the
    likeliest motor's level) is the same, to the last digit, whichever path scored it."""
    model, log = flight
    got = [_document(model, log, use) for use in (False, True)]
    assert got[0] == got[1] and '"contributions"' in got[0]


def test_a_variable_the_core_does_not_compute_keeps_the_reference(flight, monkeypatch):
    model, _ = flight
    sec = model.fdd_.secondary_
    stream = sec.stream()
    stream.streamable = [*stream.streamable, "tau_new_yaw"]
    monkeypatch.setattr(sec, "stream", lambda: stream)
    assert CoreLayout.build(model.scorer(use_core=False)) is None


def test_a_stage_reading_a_sample_column_reads_it_from_the_samples(flight):
    model, _ = flight
    sc = model.scorer(use_core=False)
    det = list(model.fdd_.variables_["detection"])
    model.fdd_.variables_["detection"] = det[:-1] + ["tau_r_yaw"]
    try:
        layout = CoreLayout.build(sc)
    finally:
        model.fdd_.variables_["detection"] = det
    assert layout is not None and "tau_r_yaw" in layout.required  # read from the samples, as the reference does


CUT = DATA / "ardupilot_cutprop"
RFLY = DATA / "rflymad"


@pytest.mark.skipif(core_layout.compiled_core() is None, reason="numba is not installed")
@pytest.mark.skipif(not (CUT.is_dir() and RFLY.is_dir()), reason="../shared/data is absent")
@pytest.mark.parametrize("case", ["cut", "rfly"])
def test_the_shared_logs_score_as_the_reference(case):
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    if case == "cut":
        model = FlightFDD().fit([read_log(CUT / "hover_good_prop_1.BIN"), read_log(CUT / "hover_good_prop_2.BIN")])
        log = read_log(CUT / "hover_25mm_cut_1.BIN", rate_hz=model.rate_hz_)
    else:
        names = ["TestCase_3_2000000002.ulg", "TestCase_5_2000000004.ulg"]
        rate = read_log(RFLY / names[0]).meta["rate_hz"]
        model = FlightFDD().fit([read_log(RFLY / n, rate_hz=rate).before_onset(1.0) for n in names])
        log = read_log(RFLY / "TestCase_1_2000000000.ulg", rate_hz=rate)
    ref = _scored(model, log.frame, None)
    assert ref.episodes
    _same(ref, _scored(model, log.frame, core_layout.compiled_core()))
    assert _document(model, log, False) == _document(model, log, True)


@pytest.fixture(scope="module")
def hover_model():
    """The model of the two healthy ArduPilot hover flights (as `quadfdd log --train` fits it)."""
    from quadfdd.flight.model import FlightFDD

    return FlightFDD().fit([shared_log(f"ardupilot_cutprop/hover_good_prop_{k}.BIN") for k in (1, 2)])


@pytest.mark.skipif(core_layout.compiled_core() is None, reason="numba is not installed")
@pytest.mark.parametrize("name", shared_log_names() or ["(../shared/data is absent)"])
def test_every_shared_log_reads_the_same_by_either_path(name, hover_model):
    """Every shared log's result document, the same to the last digit by either path: trained on its own first
    4 s (`diagnose_log` without a model) and, for the ArduPilot vehicle's, on its two healthy hover flights."""
    from quadfdd.flight.model import FlightFDD, diagnose_log

    if not DATA.is_dir():
        pytest.skip("../shared/data is absent")
    models = [None] + ([hover_model] if name.startswith("ardupilot") else [])
    for model in models:
        docs = []
        for use in (False, True):
            diagnose = FlightFDD.diagnose
            with pytest.MonkeyPatch.context() as mp:
                mp.setattr(FlightFDD, "diagnose", lambda self, log, *a, _use=use, **k: diagnose(self, log, *a, **{
                    **k, "use_core": _use}))
                docs.append(json.dumps(diagnose_log(DATA / name, model, train_seconds=4.0).to_dict()))
        assert docs[0] == docs[1], (name, model is not None)


@pytest.mark.parametrize("core", [False, True])
def test_forgetting_old_recent_samples_changes_nothing(flight, monkeypatch, core):
    """After a chunk the recent samples older than their window are dropped, and a long chunk's older than any
    reader reads are never added: the explanations stay the same."""
    from quadfdd.flight.scoring import scorer as scorer_module

    kernels = core_layout.compiled_core() if core else None
    if core and kernels is None:
        pytest.skip("numba is not installed")
    model, log = flight
    frame = _with_gaps(log.frame)
    kept = _scored(model, frame, kernels, [700])
    monkeypatch.setattr(scorer_module, "RECENT_FORGET_ROWS", 0)
    forgot = _scored(model, frame, kernels, [700])
    assert forgot.recent.t[:forgot.recent._n].size < kept.recent.t[:kept.recent._n].size
    _same(kept, forgot, )
    assert any(e.explanation for e in kept.episodes)
    assert [e.explanation for e in kept.episodes] == [e.explanation for e in forgot.episodes]


def test_a_slice_longer_than_the_kept_scratch_scores_the_same(flight, monkeypatch, compiled):
    """An airborne slice longer than the scratch a layout keeps (`core_layout.SCRATCH_ROWS`) is scored in one call on
    arrays of its own: the same numbers, bit for bit, and those arrays are not kept."""
    model, log = flight
    frame = _with_gaps(log.frame)
    whole = _scored(model, frame, compiled)
    monkeypatch.setattr(core_layout, "SCRATCH_ROWS", 97)
    monkeypatch.setattr(core_layout, "KEEP_ROWS", 64)
    own = _scored(model, frame, compiled, [50, 600])  # (slices of up to 600 rows: arrays of their own)
    assert own._core._size == 0 and all(b[0].shape[0] != 600 for b in own._core._spare)  # (released; none kept)
    _same(whole, own, )


def test_the_next_flight_reuses_the_scratch_and_scores_the_same(flight, compiled):
    """A model's flights share the scratch a finished flight leaves: a flight scored after others (on the shared
    scratch, written by them) gives what it gives first."""
    model, log = flight
    frame = _with_gaps(log.frame)
    first = _scored(model, frame, compiled)
    _scored(model, log.frame, compiled, [5000])
    again = _scored(model, frame, compiled)
    assert first._core is not again._core and first._core._spare is again._core._spare  # (the model's)
    assert again._core._spare and model.scorer(use_core=False)._core is None  # (kept for the next flight)
    _same(first, again, )
