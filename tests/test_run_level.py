"""The run-level stage: Hotelling's T² of run means against a textbook computation, the naming rules of
a degenerate fine stage against Eq. 12 and the stated share rule computed by hand."""

import numpy as np
import pytest
from scipy import stats

from quadfdd.fdd.isolation import degenerate
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.result import StageResult
from quadfdd.fdd.run_level import fit_run_monitors, score_run
from quadfdd.fdd.variables import component_of
from quadfdd.monitoring.batch import RunMeanMonitor
from quadfdd.monitoring.pca import PCAMonitor


def _runs(rng, n_runs, n_vars, samples=155, spread=0.1, jitter=1.0):
    """Synthetic runs: each run's own offset (spread) plus per-sample jitter; returns a list of arrays."""
    mix = rng.normal(size=(n_vars, n_vars))
    return [rng.normal(size=n_vars) @ mix * spread + rng.normal(size=(samples, n_vars)) * jitter
            for _ in range(n_runs)]


def _hotelling(train_means, new_mean, alpha=0.99):
    """Textbook Hotelling T² of one new observation and its F limit (Tracy, Young & Mason 1992)."""
    n, p = train_means.shape
    d = new_mean - train_means.mean(axis=0)
    t2 = float(d @ np.linalg.inv(np.cov(train_means, rowvar=False)) @ d)
    return t2, p * (n - 1) * (n + 1) / (n * (n - p)) * stats.f.ppf(alpha, p, n - p)


def test_run_t2_is_hotelling_on_run_means_with_the_f_limit():
    rng = np.random.default_rng(3)
    runs = _runs(rng, 20, 3)
    means = np.array([r.mean(axis=0) for r in runs])
    mon = RunMeanMonitor().fit(means)
    new = _runs(rng, 4, 3)
    for r in new:
        want, limit = _hotelling(means, r.mean(axis=0))
        assert mon.t2(r.mean(axis=0)[None])[0] == pytest.approx(want, rel=1e-9)
        assert mon.t2_limit_ == pytest.approx(limit, rel=1e-12)
    assert mon.n_components_ == 3


def test_a_constraint_the_loop_holds_is_dropped_and_t2_is_hotellings_on_the_free_variables():
    # four "commanded voltages" whose sum is held fixed: T² on the run means' own 3-D subspace equals the
    # textbook T² of the first three (an invertible map of that subspace leaves T² unchanged)
    rng = np.random.default_rng(4)
    free = np.array([r.mean(axis=0) for r in _runs(rng, 15, 3)])
    means = np.column_stack([free, 14.0 - free.sum(axis=1)])
    mon = RunMeanMonitor().fit(means)
    assert mon.n_components_ == 3
    new = np.array([0.05, -0.02, 0.01])
    want, limit = _hotelling(free, new)
    assert mon.t2(np.append(new, 14.0 - new.sum())[None])[0] == pytest.approx(want, rel=1e-6)
    assert mon.t2_limit_ == pytest.approx(limit, rel=1e-12)


def test_a_shift_below_the_sample_jitter_is_seen_in_the_run_means_only():
    rng = np.random.default_rng(5)
    runs = _runs(rng, 30, 4, spread=0.02)
    x = np.vstack(runs)
    per_sample = PCAMonitor(n_components=0.9).fit(x)
    run_level = RunMeanMonitor().fit(np.array([r.mean(axis=0) for r in runs]))
    faulty = _runs(rng, 1, 4, spread=0.02)[0] + np.array([0.5, 0.0, 0.0, 0.0])  # half a sample std
    t2, spe = per_sample.statistics(faulty)
    assert np.mean((t2 > per_sample.t2_limit_) | (spe > per_sample.spe_limit_)) < 0.1
    assert run_level.t2(faulty.mean(axis=0)[None])[0] > 2 * run_level.t2_limit_


def test_run_contributions_are_eq12_by_hand():
    rng = np.random.default_rng(6)
    means = np.array([r.mean(axis=0) for r in _runs(rng, 12, 3)])
    mon = RunMeanMonitor().fit(means)
    new = means.mean(axis=0) + np.array([0.2, -0.1, 0.05])
    z = (new - means.mean(axis=0)) / means.std(axis=0, ddof=1)
    lam, vec = np.linalg.eigh(np.cov(((means - means.mean(axis=0)) / means.std(axis=0, ddof=1)), rowvar=False))
    want = np.zeros(3)
    for a in range(3):  # Eq. 12: C(t_a, x_j) = t_a / λ_a · p_aj · z_j, positive parts summed over components
        t_a = z @ vec[:, a]
        for j in range(3):
            want[j] += max(0.0, t_a / lam[a] * vec[j, a] * z[j])
    assert np.allclose(mon.contributions(new[None])[0], want, rtol=1e-9, atol=1e-12)
    assert np.allclose(mon.shift(new[None])[0], z)


def test_too_few_training_runs_leave_no_run_level_limit():
    import pandas as pd

    rng = np.random.default_rng(7)
    feats = pd.DataFrame(rng.normal(size=(30, 4)), columns=["Vc1", "Vc2", "Vc3", "Vc4"])
    feats["run"] = 0
    monitors, skipped = fit_run_monitors(feats, {"motor": ["Vc1", "Vc2", "Vc3", "Vc4"]})
    assert monitors == {} and "1 runs" in skipped["motor"]
    # three runs span two directions: a limit exists, F(2, 1) wide (few runs never make it tighter)
    feats["run"] = np.repeat([0, 1, 2], 10)
    monitors, _ = fit_run_monitors(feats, {"motor": ["Vc1", "Vc2", "Vc3", "Vc4"]})
    assert monitors["motor"].n_components_ == 2
    assert monitors["motor"].t2_limit_ == pytest.approx(2 * 2 * 4 / (3 * 1) * stats.f.ppf(0.99, 2, 1))


def _stage(names, shift, run_t2=100.0, limit=10.0, contributions=None):
    st = StageResult(variables=names, t2=[0.0], spe=[0.0], t2_limit=1.0, spe_limit=1.0, alarmed=False,
                     first_alarm=None, strength=0.0)
    st.run_t2, st.run_t2_limit, st.run_shift = run_t2, limit, dict(zip(names, shift))
    st.run_contributions = dict(zip(names, contributions if contributions is not None else np.abs(shift)))
    return st


class _Fdd:
    """What `Namer.fine_by_run` reads of a pipeline: the airframe's motor names."""

    class params_:
        class airframe:
            motor_names = ["front", "right", "back", "left"]


@pytest.mark.parametrize("share", [0.3, 0.5, 0.9])
def test_run_shift_names_by_the_stated_share_rule(share):
    from quadfdd.fdd.result import Diagnosis

    # Fault B's picture on the commanded voltages: the loop asks more of motors 1 and 4, less of 2 and 3;
    # the per-rotor momenta all fall (no rotor spins faster than before)
    motor = _stage(["Vc1", "Vc2", "Vc3", "Vc4"], [13.1, -14.7, -15.0, 12.5])
    rotor = _stage(["tau_r_yaw", "h1", "h2", "h3", "h4"], [0.5, -83.0, -49.0, -74.0, -47.0], run_t2=3e3, limit=58)
    diag = Diagnosis(run=0, label=None, detected=True, first_alarm=0, delay=0, stages={"motor": motor, "rotor": rotor})
    Namer(fine_rule="run-shift", run_share=share).fine_by_run(_Fdd, diag, {"motor": motor, "rotor": rotor},
                                                              "run-shift")
    signed = {1: 13.1, 2: -14.7, 3: -15.0, 4: 12.5}  # V's loss direction is up (`LOSS_SIGN`)
    want = [c for c in sorted(signed, key=signed.get, reverse=True) if signed[c] >= share * max(signed.values())]
    assert diag.component_type == "motor" and diag.components == want
    assert diag.components == ([1, 4] if share < 12.5 / 13.1 else [1])


def test_run_t2_rule_ranks_by_the_contributions_over_the_limit():
    from quadfdd.fdd.result import Diagnosis

    motor = _stage(["Vc1", "Vc2", "Vc3", "Vc4"], [1, 1, 1, 1], run_t2=50, limit=10, contributions=[5, 40, 1, 30])
    rotor = _stage(["h1", "h2", "h3", "h4"], [1, 1, 1, 1], run_t2=20, limit=10, contributions=[1, 2, 3, 4])
    diag = Diagnosis(run=0, label=None, detected=True, first_alarm=0, delay=0, stages={})
    Namer(run_share=0.5).fine_by_run(_Fdd, diag, {"motor": motor, "rotor": rotor}, "run-t2")
    assert diag.component_type == "motor" and diag.components == [2, 4]  # 4.0 and 3.0 >= 0.5 x 4.0


def test_no_run_alarm_names_no_type():
    from quadfdd.fdd.result import Diagnosis

    st = _stage(["Vc1", "Vc2", "Vc3", "Vc4"], [1, 0, 0, 0], run_t2=5, limit=10)
    diag = Diagnosis(run=0, label=None, detected=True, first_alarm=0, delay=0, stages={})
    Namer().fine_by_run(_Fdd, diag, {"motor": st}, "run-shift")
    assert diag.component_type == "none" and diag.components == []


def test_score_run_attaches_the_monitors_numbers():
    rng = np.random.default_rng(8)
    runs = _runs(rng, 10, 4)
    names = ["h1", "h2", "h3", "h4"]
    mon = RunMeanMonitor().fit(np.array([r.mean(axis=0) for r in runs]), names=names)
    st = _stage(names, [0, 0, 0, 0], run_t2=None)
    score_run(st, mon, runs[0] + 1.0)
    m = (runs[0] + 1.0).mean(axis=0)[None]
    assert st.run_t2 == pytest.approx(mon.t2(m)[0]) and st.run_alarmed
    assert list(st.run_shift.values()) == pytest.approx(list(mon.shift(m)[0]))


def test_degenerate_residual_spaces():
    rng = np.random.default_rng(9)
    x = rng.normal(size=(500, 4)) @ rng.normal(size=(4, 4))
    four = PCAMonitor(n_components=3).fit(x)
    assert degenerate(four, ["Vc1", "Vc2", "Vc3", "Vc4"], component_of)  # 1 residual direction, 4 motors
    y = np.column_stack([x, rng.normal(size=(500, 4)) * [1, 3, 5, 7]])
    wide = PCAMonitor(n_components=2).fit(y)
    names = ["h1", "h2", "h3", "h4", "tau_r_yaw", "tau_r_pitch", "tau_r_roll", "other"]
    assert not degenerate(wide, names, component_of)  # 6 residual directions, uneven loadings
    assert not degenerate(four, ["a", "b", "c", "d"], component_of)  # no components to rank


def test_the_simulator_says_which_voltage_each_column_is():
    from quadfdd.core import schema
    from quadfdd.plant.experiment import make_dataset

    frame = make_dataset(0, ["B"], 1, samples=200, seed=3, log_rate=500)
    kinds = frame.attrs["voltages"]
    assert kinds["V1"] == kinds["V1_true"] == schema.VOLTAGE_KINDS["V"] and kinds["Vc1"] == schema.VOLTAGE_KINDS["Vc"]
    # Fault B: the drives of motors 1 and 4 deliver 0.8 of the command, so terminal = 0.8 x commanded there
    # (unsaturated samples), and terminal = commanded on motors 2 and 3
    ok = (frame[schema.commanded()] > 0.5).all(axis=1) & (frame[schema.commanded()] < 9).all(axis=1)
    f = frame[ok]
    np.testing.assert_allclose(f.V1_true, 0.8 * f.Vc1, rtol=1e-9)
    np.testing.assert_allclose(f.V4_true, 0.8 * f.Vc4, rtol=1e-9)
    np.testing.assert_allclose(f.V2_true, f.Vc2, rtol=1e-9)
    assert schema.voltage_kind("psi") is None


def test_the_quanser_record_logs_the_controllers_output():
    # the reading behind monitoring Vc*: over the samples with no voltage at a rail (0 or 24 V) the four logged
    # voltages sum to one constant, as the controller's output does and terminal voltages behind a faulty
    # drive could not
    from shared_data import DATA

    folder = DATA / "quanser_hover"
    if not folder.is_dir():
        pytest.skip("the shared Quanser record is not here")
    from quadfdd.logs.quanser import read_quanser_hover

    v = read_quanser_hover(folder)[["V1", "V2", "V3", "V4"]]
    free = ((v > 0) & (v < 24)).all(axis=1)
    assert free.sum() > 100
    total = v[free].sum(axis=1)
    assert total.std() < 1e-9 and total.mean() == pytest.approx(8.0, abs=1e-9)
