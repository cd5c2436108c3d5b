"""The live path's stacked linear map (issue 16) against the secondary-variable transform it replaces."""

from __future__ import annotations

import numpy as np
import pytest

import flight_sim as fs
from quadfdd import schema

pytest.importorskip("pyulog")

from quadfdd.diagnosis.flight import FlightFDD  # noqa: E402
from quadfdd.diagnosis.live import LinearStages, LiveMonitor  # noqa: E402
from quadfdd.io.logs import read_log  # noqa: E402


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("live")
    model = FlightFDD().fit([read_log(fs.write_hover_ulog(d / "healthy.ulg", 2))])
    faulty = read_log(fs.write_hover_ulog(d / "faulty.ulg", 1, fault_at=30.0), rate_hz=model.rate_hz_)
    return model, faulty.frame.to_dict("records")


def _events(mon):
    return sorted((e.t, e.kind, e.stage, e.message) for e in mon.events)


def test_stacked_map_gives_each_stages_score_one(flight):
    model, records = flight
    mon = LiveMonitor(model)
    rng = np.random.default_rng(3)
    for rec in rng.choice(records, 20):
        keys, values = mon._values(rec)
        linear = mon._linear_map(keys)
        assert linear is not None  # angles, rates, voltages and gyro products only: the map exists
        t2, spe = linear.statistics(LinearStages.monomials(values, [keys.index(r) for r in schema.RATES]))
        xs = mon._stage_inputs(dict(zip(keys, values)))
        ref = np.array([model.fdd_.monitors_[s].score_one(x) for s, x in zip(mon.stages, xs)])
        np.testing.assert_allclose(np.c_[t2, spe], ref, rtol=1e-9, atol=1e-12)


def test_live_events_equal_the_transform_path_and_the_threaded_verdicts(flight):
    model, records = flight
    fast, slow, threaded = LiveMonitor(model), LiveMonitor(model), LiveMonitor(model, background=True)
    slow._linear_map = lambda keys: None  # forces the per-sample transform
    for rec in records:
        fast.update(rec)
        slow.update(rec)
        threaded.update(rec)
    threaded.close()
    assert any(e.kind == "verdict" for e in fast.events)
    assert _events(fast) == _events(slow) == _events(threaded)
    assert fast.n_scored == slow.n_scored == threaded.n_scored


def test_a_stage_that_is_not_affine_in_the_sample_keeps_the_transform():
    calls = []

    def squared(row):
        calls.append(row)
        return [np.array([row["a"] ** 2, row["psi_dot"]])]

    class Mon:  # the monitor is never reached: the probe fails first
        pass

    assert LinearStages.build(["a", *schema.RATES], squared, [Mon()]) is None
    assert calls


def test_the_python_step_equals_the_compiled_one(flight, monkeypatch):
    """Without numba the live kernel's functions run as plain Python: the same events and counts."""
    import importlib.util
    import sys

    from quadfdd.diagnosis import _live_kernel, live

    model, records = flight
    compiled = LiveMonitor(model)
    for rec in records:
        compiled.update(rec)
    monkeypatch.setitem(sys.modules, "numba", None)  # `import numba` fails
    spec = importlib.util.spec_from_file_location("_live_kernel_python", _live_kernel.__file__)
    python = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(python)
    assert not python.COMPILED
    monkeypatch.setattr(live, "_lk", python)
    plain = LiveMonitor(model)
    for rec in records:
        plain.update(rec)
    assert _events(plain) == _events(compiled)
    assert (plain.n_scored, plain.n_skipped) == (compiled.n_scored, compiled.n_skipped)


def test_the_heading_high_pass_is_the_offline_recursion():
    from quadfdd.diagnosis import _live_kernel as lk
    from quadfdd.diagnosis.flight import HeadingHighPass

    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.0, 0.05, 300))
    t[50] = t[49] - 0.01  # a step back in time counts as no time
    psi = np.cumsum(rng.standard_normal(300)) * 0.1
    layout = np.zeros(lk.LAYOUT_SIZE, dtype=np.int64)
    layout[lk.L_NU], layout[lk.L_BAT], layout[lk.L_RATE0] = 7, 7, 4
    layout[lk.L_MODE] = lk.HIGHPASS
    model, state, work = np.array([0.0, 2.5, 30.0]), np.zeros(lk.S_STAGES), np.zeros(11)
    ref = HeadingHighPass(2.5).apply(t, psi)
    ours = []
    for ti, p in zip(t, psi):
        x = np.array([ti, p, 0.1, 0.2, 1.0, 2.0, 3.0, 12.0])
        assert lk.transform(x, layout, model, state, work) == 0
        ours.append(work[1])
    assert np.array_equal(ours, ref)
    assert work[7:11].tolist() == [2.0 * 3.0, 1.0 * 3.0, 1.0 * 2.0, 1.0]  # the gyro products, then 1


def test_the_ring_holds_the_recent_scored_samples(flight):
    """What the verdict diagnoses: the scored samples of the last `buffer_seconds`, oldest first,
    through the ring's growth (it starts at 256 rows)."""
    model, records = flight
    mon = LiveMonitor(model, buffer_seconds=8.0)
    kept = []
    for rec in records:
        n = mon.n_scored
        mon.update(rec)
        if mon.n_scored > n:
            path = mon._last_path
            kept.append(path.work[: len(path.keys)].copy())
            while kept[-1][0] - kept[0][0] > 8.0:
                kept.pop(0)
    assert mon._ring.shape[0] > 256
    rows = mon._ring_rows()
    assert len(rows) == len(kept)
    width = len(kept[0])
    np.testing.assert_array_equal(rows[:, :width], np.array(kept))
