"""One causal scorer: a flight fed at once, in chunks or sample by sample, gives the same
alarms, explanations and verdict; its recursions carry their state across chunks."""

from __future__ import annotations

import numpy as np
import pytest

import flight_sim as fs
from quadfdd.core import schema

pytest.importorskip("pyulog")

from quadfdd.flight.live import LiveMonitor  # noqa: E402
from quadfdd.flight.prep import HeadingHighPass  # noqa: E402


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    return fs.model_and_faulty(tmp_path_factory.mktemp("live"))


def _fed(model, frame, sizes):
    """The scorer's result with the frame fed in chunks of the given sizes (cycled)."""
    sc = model.scorer()
    cols = {c: frame[c].to_numpy() for c in frame.columns}
    i, k = 0, 0
    while i < len(frame):
        n = sizes[k % len(sizes)]
        sc.update({c: v[i:i + n] for c, v in cols.items()})
        i, k = i + n, k + 1
    sc.close()
    return sc.verdict, sc


def _key(result):
    eps = [(e["rule"], e["start_s"], e["confirmed_s"], e["stop_s"],
            None if e["explanation"] is None else tuple(e["explanation"]["components"])) for e in result["episodes"]]
    return result["status"], tuple(result["components"]), eps, result["counts"]


def test_chunks_of_any_size_give_the_same_flight(flight):
    model, log = flight
    whole, sc = _fed(model, log.frame, [len(log.frame)])
    assert whole["status"] == "fault" and whole["episodes"], whole
    for sizes in ([1], [7, 1, 30], [250]):
        again, sc2 = _fed(model, log.frame, sizes)
        assert _key(again) == _key(whole), sizes
        np.testing.assert_allclose(sc2.series["ratio"], sc.series["ratio"], rtol=1e-12, atol=0)


def test_the_effectiveness_stream_equals_the_causal_estimate(flight):
    """The streamed effectiveness estimate (state carried from chunk to chunk) is the run's estimate."""
    model, log = flight
    eff = model.fdd_.secondary_.effectiveness_
    assert eff.causal
    frame = log.frame.iloc[300:900].reset_index(drop=True)
    whole = eff.estimate(frame).to_numpy(dtype=float)
    stream = eff.stream()
    t, rates, u = (frame[schema.TIME].to_numpy(), frame[schema.BODY_RATES].to_numpy(dtype=float),
                   frame[eff.commands_].to_numpy(dtype=float))
    parts = [stream.update(t[a:a + 13], rates[a:a + 13], u[a:a + 13]) for a in range(0, len(frame), 13)]
    np.testing.assert_allclose(np.vstack(parts), whole, rtol=1e-10, atol=1e-12)


def test_the_causal_derivative_is_exact_on_a_quadratic():
    """The causal Savitzky-Golay slope of a quadratic is its derivative at the newest sample."""
    from scipy.signal import lfilter

    from quadfdd.model.effectiveness import causal_derivative_filter

    dt = 0.01
    t = np.arange(60) * dt
    x = 3.0 * t**2 - 2.0 * t + 1.0
    d = lfilter(causal_derivative_filter(dt, 0.05), [1.0], x)
    w = len(causal_derivative_filter(dt, 0.05))
    np.testing.assert_allclose(d[w:], (6.0 * t - 2.0)[w:], rtol=1e-9, atol=1e-9)


def test_live_monitor_in_a_thread_gives_the_offline_verdict(flight):
    model, log = flight
    offline = model.diagnose(log)
    mon = LiveMonitor(model, background=True)
    for rec in log.frame.to_dict("records"):
        mon.update(rec)
    s = mon.summary()
    assert (s["status"], s["components"]) == (offline.status, offline.components)
    assert s["episodes"] == [{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s")} for e in offline.episodes]
    assert sum(e.kind == "verdict" for e in mon.events) == sum(e["explanation"] is not None for e in offline.episodes)


def test_a_flip_is_a_fault_of_its_own_kind_naming_the_pinned_motor(flight):
    """A 40 deg roll error within one sample, held, motor 1 pinned at its maximum before it: `fault`, loss of
    control once held for `LOSS_OF_CONTROL_HOLD_S`, the roll channel, motor 1; the rows after it are not scored."""
    from quadfdd.flight.scoring.judge import LOSS_OF_CONTROL_HOLD_S

    model, log = flight
    frame = log.frame.copy()
    t = frame[schema.TIME].to_numpy()
    at = 30.0
    bat = frame[schema.BATTERY_V].to_numpy()
    pinned = (t >= at - 0.5) & (t < at)
    frame.loc[pinned, "V1"] = bat[pinned]  # command 1.0 x battery
    flip = t >= at
    frame.loc[flip, "phi"] = frame.loc[flip, "phi_ref"] + np.deg2rad(40.0)
    s = model.diagnose(log.__class__(frame, log.meta, log.airframe))
    assert s.status == "fault"
    held = at + LOSS_OF_CONTROL_HOLD_S
    assert s.loss_of_control is not None and s.loss_of_control["t"] == pytest.approx(held, abs=0.05)
    assert s.loss_of_control["channel"] == "roll" and s.loss_of_control["components"] == [1]
    assert 1 in s.components and "loss of control" in s.verdict
    assert s.scored_to_s <= held + 1e-9


@pytest.mark.parametrize("use_core", [False, True])
def test_an_error_beyond_the_limit_for_less_than_the_hold_is_no_loss_of_control(flight, use_core):
    """One damaged sample, or a setpoint step the vehicle follows within the hold: 40 deg of roll error
    for less than `LOSS_OF_CONTROL_HOLD_S`, twice, is no loss of control, on either path."""
    from quadfdd.flight.scoring.judge import LOSS_OF_CONTROL_HOLD_S

    pytest.importorskip("numba") if use_core else None
    model, log = flight
    frame = log.frame.copy()
    t = frame[schema.TIME].to_numpy()
    for at in (25.0, 30.0):
        brief = (t >= at) & (t < at + 0.6 * LOSS_OF_CONTROL_HOLD_S)
        frame.loc[brief, "phi"] = frame.loc[brief, "phi_ref"] + np.deg2rad(40.0)
    s = model.diagnose(log.__class__(frame, log.meta, log.airframe), use_core=use_core)
    assert s.loss_of_control is None and "loss of control" not in s.verdict


def test_repaired_rows_are_not_scored_and_mostly_repaired_is_inconclusive(flight):
    model, log = flight
    frame = log.frame.copy()
    frame["repaired"] = False
    frame.loc[frame.index[::3], "repaired"] = True
    s = model.diagnose(log.__class__(frame, log.meta, log.airframe))
    assert s.counts["repaired"] > 0 and 0.2 < s.repaired_share < 0.5
    frame["repaired"] = frame[schema.TIME] > 15.0
    s = model.diagnose(log.__class__(frame, log.meta, log.airframe))
    assert s.status == "inconclusive" and "repaired by the log reader" in s.reason


def test_non_finite_and_grounded_samples_are_counted_not_scored(flight):
    model, log = flight
    frame = log.frame.copy()
    frame.loc[frame.index[100:110], "theta"] = np.nan
    mon = LiveMonitor(model)
    for rec in frame.to_dict("records"):
        mon.update(rec)
    assert mon.n_skipped == 10
    grounded = frame.assign(armed=False)
    mon = LiveMonitor(model)
    for rec in grounded.iloc[:300].to_dict("records"):
        mon.update(rec)
    s = mon.summary()
    assert s["scored"] == 0 and s["status"] == "inconclusive" and "no airborne sample" in s["reason"]


def test_the_heading_high_pass_steps_as_it_applies():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.0, 0.05, 300))
    t[50] = t[49] - 0.01  # a step back in time counts as no time
    psi = np.cumsum(rng.standard_normal(300)) * 0.1
    ref = HeadingHighPass(2.5).apply(t, psi)
    f = HeadingHighPass(2.5)
    assert np.array_equal([f.step(a, b) for a, b in zip(t, psi)], ref)
    a = np.exp(-np.diff(t[:3]) / 2.5)
    m1 = psi[0] + (1 - a[0]) * (psi[1] - psi[0])
    assert ref[1] == pytest.approx(psi[1] - m1)
