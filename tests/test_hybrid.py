"""HybridModel: Table 3 selection from measured characteristics, predictions against the simulator's true accelerations, A_hybrid,
persistence, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.selector import select_method
from quadfdd.model.hybrid.sweep import Sweep, closed_loop_terms
from quadfdd.model.hybrid.table3 import table3
from quadfdd.model.hybrid.terms import hover_terms
from quadfdd.model.secondary import SecondaryVariables
from quadfdd.plant.dynamics import RotorState, full_dynamics
from quadfdd.plant.experiment import make_dataset
from quadfdd.plant.prior import prior_model
from quadfdd.vehicle.params import HoverParams
from result_schema import valid

SAMPLES = 1001  # 2 s at 500 Hz
SWEEP = Sweep.grid(2, low_frequency=3.0)
PARAMS = HoverParams()


@pytest.fixture(scope="module")
def train():
    return make_dataset(8, [], 0, samples=SAMPLES, seed=10, log_rate=500.0)


@pytest.fixture(scope="module")
def test_frame():
    return make_dataset(4, [], 0, samples=SAMPLES, seed=11, log_rate=500.0)


@pytest.fixture(scope="module")
def calm():
    """Held-out runs without the random torque disturbance: a free run then measures the model alone
    (in closed loop the disturbance and the voltages that fight it correlate with the model errors)."""
    return make_dataset(4, [], 0, samples=SAMPLES, seed=12, log_rate=500.0, disturbance=0.0)


@pytest.fixture(scope="module")
def model(train):
    """The paper's terms (the lag terms and their held-out test: tests/test_lag_test.py)."""
    return HybridModel(sweep=SWEEP, lag_terms=False).fit(train)


@pytest.fixture(scope="module")
def lag_model(train):
    """The default: the lag terms where the held-out test keeps them (it does on the stand), the residual term."""
    return HybridModel(sweep=SWEEP).fit(train)


def true_accelerations(frame):
    """Angular accelerations of the full model on the simulator's true state (disturbance left out)."""
    x = frame[schema.true_of(schema.ANGLES + schema.EULER_RATES + schema.rotor_speeds())].to_numpy()
    v = frame[schema.true_of(schema.voltages())].to_numpy()
    return full_dynamics(PARAMS, x, v, RotorState.healthy(PARAMS, len(x)))[:, 3:6]


def rms(a, axis=0):
    return np.sqrt(np.mean(np.asarray(a) ** 2, axis=axis))


# -- Table 3 --------------------------------------------------------------------------------------


def test_characteristics_are_measured_on_the_training_data(model):
    sel = model.selection_
    # body terms: products of two rates, exactly a quadratic of the (noise-free) regressors
    for name in ("body_roll", "body_pitch"):
        assert sel[name]["dynamic"]["static_r2"] > 1 - 1e-9 and not sel[name]["dynamic"]["dynamic"]
    assert "zero map" in sel["body_yaw"]["dynamic"]["note"]  # Jxx = Jyy
    # rotor roll / pitch: rate times the rotor speeds, which lag the voltages (tau_m = 0.05 s): a static
    # map of (rate, voltages) misses most of it, a first-order ARX almost nothing
    for name in ("rotor_roll", "rotor_pitch"):
        d = sel[name]["dynamic"]
        assert d["static_r2"] < 0.6 and d["arx_r2"] > 0.99 and d["dynamic"]
    # yaw rotor term: Jr * the derivative of the lagged rotor speeds: the ARX(1) equation is exact
    assert sel["rotor_yaw"]["dynamic"]["arx_r2"] > 1 - 1e-6
    # analytic: the simulated stand measures rates and rotor speeds; a derivative does not count
    for name in ("body_roll", "body_pitch", "body_yaw", "rotor_roll", "rotor_pitch"):
        a = sel[name]["analytic"]
        assert a["analytic"] and a["r2"] > 1 - 1e-9 and a["independent"]
    assert not sel["rotor_yaw"]["analytic"]["analytic"] and "derivative" in sel["rotor_yaw"]["analytic"]["reason"]


def test_selection_follows_the_measurements(model):
    for row, (name, s) in zip(model.to_table(), model.selection_.items()):
        flags = {"dynamic": s["dynamic"]["dynamic"], "analytic": s["analytic"]["analytic"]}
        try:
            expected = select_method(s["nonlinearity"], **flags).method
        except QuadfddError:
            expected = None  # no rule fires: recorded, and the fallback is fitted
        assert s["selected"] == expected and s["method"] == (expected or model.fallback)
        assert row["agrees"] == (expected is not None and expected == s["paper_method"])


def test_no_rule_firing_raises_without_a_fallback(train):
    with pytest.raises(QuadfddError, match="no rule"):
        HybridModel(sweep=SWEEP, fallback=None).fit(train)


def test_degrees_of_the_terms(model):
    rows = {r["term"]: r for r in model.to_table()}
    deg = {name: s["nonlinearity"] for name, s in model.selection_.items()}
    # products of two zero-mean rates: all output at DC and 2ω
    for name in ("body_roll", "body_pitch", "rotor_roll", "rotor_pitch"):
        assert deg[name] > 0.99
    assert deg["body_yaw"] == 0.0          # Jxx = Jyy: identically zero, the zero map
    assert deg["rotor_yaw"] < 0.05         # a linear dynamic map of the voltages (no saturation)
    assert rows["Jr theta_dot sum(Omega)"]["entries changed"] == "a65, b61, b62, b63, b64"


def test_closed_loop_terms_vanish_at_hover():
    t = np.arange(200) * 0.002
    y = closed_loop_terms(PARAMS, hover_terms(), np.zeros((1, len(t))), t)
    assert np.max(np.abs(y)) < 1e-12


def test_table3_for_the_reproduce_report(train):
    out = table3(train, sweep=SWEEP)
    assert [r["paper_method"] for r in out["terms"]] == ["TSE", "TSE", "TSE", "TSFI", "TSFI", "SSI"]
    assert {"term", "channel", "effect", "nonlinearity", "dynamic", "analytic", "method", "paper_method",
            "entries changed"} <= set(out["terms"][0])
    agree = sum(r["agrees"] for r in out["terms"])
    assert f"agrees with the paper's for {agree} of 6 terms" in out["note"]
    json.dumps(out)


# -- prediction against the simulator -------------------------------------------------------------


def test_hybrid_predicts_yaw_acceleration_better_than_prior(model, test_frame):
    truth = true_accelerations(test_frame)
    prior = rms(model.predict_accelerations(test_frame, prior_only=True).to_numpy() - truth)
    hybrid = rms(model.predict_accelerations(test_frame).to_numpy() - truth)
    # the yaw rotor term cancels part of the prior's error: by the ratio of the drag to the
    # back-EMF damping, c_Q / (Jr/tau_m - c_Q) = 0.89 (both errors follow Omega - k_omega V)
    p = PARAMS
    expected = p.drag_coeff / (p.total_damping - p.drag_coeff)
    assert hybrid[0] / prior[0] == pytest.approx(expected, abs=0.03)
    # the roll and pitch minor terms are ~1e-6 N·m against the prior's lag error: no change
    np.testing.assert_allclose(hybrid[1:], prior[1:], rtol=1e-4)


def test_prior_only_is_the_prior_model(model, test_frame):
    _, b, _ = prior_model(PARAMS)
    got = model.predict_accelerations(test_frame, prior_only=True).to_numpy()
    np.testing.assert_allclose(got, test_frame[schema.voltages()].to_numpy() @ b[3:].T, rtol=1e-12)


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_lag_terms_beat_the_prior_in_every_channel(lag_model, test_frame, calm):
    truth = true_accelerations(test_frame)
    prior = rms(lag_model.predict_accelerations(test_frame, prior_only=True).to_numpy() - truth)
    hybrid = rms(lag_model.predict_accelerations(test_frame).to_numpy() - truth)
    assert np.all(hybrid < 0.05 * prior)
    assert all(r["kept"] for r in lag_model.lag_test_.values()) and len(lag_model.terms_) == 9
    for frame, factor in ((test_frame, 1.0), (calm, 0.2)):
        free_prior = lag_model.simulate_free(frame, 1.0, prior_only=True, start="true").rms_error(frame)
        free_hybrid = lag_model.simulate_free(frame, 1.0, start="true").rms_error(frame)
        assert all(free_hybrid[a] < factor * free_prior[a] for a in schema.ANGLES)


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_hybrid_free_run_of_yaw_beats_prior(model, calm):
    # started from the true state: the measured rates' noise (~0.017 rad/s RMS from the encoder
    # quantisation through the derivative filter, 4x the true rates) would swamp both models
    prior = model.simulate_free(calm, 1.0, prior_only=True, start="true").rms_error(calm)
    hybrid = model.simulate_free(calm, 1.0, start="true", disturbance=False).rms_error(calm)
    assert hybrid["psi"] < 0.95 * prior["psi"]
    for a in ("theta", "phi"):
        assert hybrid[a] == pytest.approx(prior[a], rel=0.01)
    measured = model.simulate_free(calm, 1.0)
    assert measured.rows.shape == (4 * 2, 501)


def test_free_run_of_the_prior_is_a_double_integrator(model, test_frame):
    fr = model.simulate_free(test_frame, 0.5, prior_only=True)
    _, b, _ = prior_model(PARAMS)
    w = 3
    rows = fr.rows[w]
    dt = 0.002
    ang = test_frame[schema.ANGLES].to_numpy()[rows[0]]
    rate = test_frame[schema.EULER_RATES].to_numpy()[rows[0]]
    acc = test_frame[schema.voltages()].to_numpy()[rows[:-1]] @ b[3:].T
    # closed form: angle(k) = angle0 + rate0 k dt + sum_j (k - j - 1/2) a_j dt^2
    k = len(rows) - 1
    expected = ang + rate * k * dt + ((k - np.arange(k) - 0.5)[:, None] * acc).sum(axis=0) * dt**2
    np.testing.assert_allclose(fr.angles[w, -1], expected, rtol=1e-9, atol=1e-12)
    assert fr.horizon_s == pytest.approx(0.5)


# -- the linear-in-form model -----------------------------------------------------------------------


def test_a_hybrid_b_hybrid(model):
    a6, b6, _ = prior_model(PARAMS)
    a, b = model.A_hybrid_, model.B_hybrid_
    assert model.state_names_[:6] == schema.ANGLES + schema.EULER_RATES
    n_z = len(model.state_names_) - 6
    assert a.shape == (6 + n_z, 6 + n_z) and b.shape == (6 + n_z, 4) and n_z >= 1
    # TSE of a product of rates k·x·y at the training data's mean rates (x0, y0): tangent k·(y0, x0), not
    # the zero of an expansion at zero rates; the yaw term's k = Jxx - Jyy is 0 (Table 5): a45, a46 stay 0.
    # a64 and a54 are reached by the body terms alone (a65, a56 also by the rotor terms' TSFI)
    jxx, jyy, jzz = PARAMS.airframe.inertia
    for name, k in (("body_roll", jyy - jzz), ("body_pitch", jzz - jxx), ("body_yaw", jxx - jyy)):
        lin = model.linearizers_[name]
        x0 = lin.operating_point_
        assert np.all(np.abs(x0) > 1e-5)  # the runs' mean rates (a step to the setpoints): not zero
        coef, intercept = lin.local_linear(np.zeros(2))
        np.testing.assert_allclose(coef.ravel(), k * x0[::-1], rtol=1e-6, atol=1e-18)
        np.testing.assert_allclose(intercept, -k * x0[0] * x0[1], rtol=1e-6, atol=1e-18)
    assert a[5, 3] != 0.0 and a[4, 3] != 0.0 and a[3, 4] == 0.0 and a[3, 5] == 0.0
    np.testing.assert_array_equal(a[:3], np.hstack([a6[:3], np.zeros((3, n_z))]))
    # the yaw rotor term: its state is the motor lag, pole -1/tau_m
    z = slice(6, 6 + n_z)
    assert np.sort(np.linalg.eigvals(a[z, z]).real)[-1] == pytest.approx(-1 / PARAMS.tau_m, rel=0.05)
    # instantaneous gain -spin Jr k_omega / (tau_m Jzz) added to b41..b44 ...
    spin = np.array(PARAMS.airframe.spin)
    jzz = PARAMS.airframe.jzz
    np.testing.assert_allclose(b[3] - b6[3], -spin * PARAMS.jr * PARAMS.k_omega / PARAMS.tau_m / jzz, rtol=0.05)
    # ... and zero steady-state gain (a derivative): the DC yaw row is the prior's
    dc = b[3] - a[3, z] @ np.linalg.solve(a[z, z], b[z])
    np.testing.assert_allclose(dc, b6[3], atol=0.05 * np.abs(b6[3]).max())


# -- secondary variables ----------------------------------------------------------------------------


def test_secondary_variables(model, train, test_frame):
    physics = model.secondary_variables(test_frame)
    ref = SecondaryVariables(PARAMS).fit(train).transform(test_frame)
    np.testing.assert_array_equal(physics.to_numpy(), ref.to_numpy())
    from_model = model.secondary_variables(test_frame, source="model")
    yaw = hover_terms()[-1]
    truth = yaw.value(PARAMS, test_frame[schema.true_of(schema.EULER_RATES)].to_numpy(),
                      test_frame[schema.true_of(schema.rotor_speeds())].to_numpy(),
                      test_frame[schema.true_of(schema.voltages())].to_numpy())
    assert rms(from_model["tau_r_yaw"] - truth) < 0.05 * rms(truth)
    assert {"h1", "h4", "r_omega1", "tau_a_roll"} <= set(from_model.columns)


def test_fit_from_measurements_without_true_columns(train):
    measured = train[[c for c in train.columns if not c.endswith("_true")]]
    m = HybridModel(sweep=None, methods={t.name: t.paper_method for t in hover_terms()}).fit(measured)
    assert m.target_source_ == "measurements"
    assert all(s["forced"] and s["selected"] is None for s in m.selection_.values())
    # targets computed from the same measured columns: the closed form's check is not independent
    assert not any(s["analytic"]["independent"] for s in m.selection_.values())
    assert m.fit_error_["rotor_yaw"] < 0.5


# -- persistence and errors ----------------------------------------------------------------------------


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_save_load_round_trip(lag_model, test_frame, tmp_path):
    path = lag_model.save(tmp_path / "hybrid.zip")
    back = HybridModel.load(path)
    np.testing.assert_array_equal(back.A_hybrid_, lag_model.A_hybrid_)
    np.testing.assert_array_equal(back.B_hybrid_, lag_model.B_hybrid_)
    np.testing.assert_allclose(back.predict_accelerations(test_frame).to_numpy(),
                               lag_model.predict_accelerations(test_frame).to_numpy(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(back.simulate_free(test_frame).angles, lag_model.simulate_free(test_frame).angles,
                               rtol=1e-12, atol=1e-15)
    assert back.to_table() == lag_model.to_table()
    with pytest.raises(QuadfddError, match="not a 'hybrid-model'|holds"):
        from quadfdd.core.persist import save_bundle

        save_bundle(tmp_path / "other.zip", "pca-monitor", {}, {})
        HybridModel.load(tmp_path / "other.zip")


def test_bad_input(model, train, test_frame):
    with pytest.raises(NotFittedError, match="fit"):
        HybridModel().predict_accelerations(test_frame)
    with pytest.raises(QuadfddError, match="V3"):
        model.predict_accelerations(test_frame.drop(columns=["V3"]))
    with pytest.raises(QuadfddError, match="theta_dot"):
        HybridModel(sweep=SWEEP).fit(train.drop(columns=["theta_dot"]))
    with pytest.raises(QuadfddError, match="sampled every"):
        model.predict_accelerations(test_frame.iloc[::10])
    with pytest.raises(QuadfddError, match="unknown term"):
        HybridModel(methods={"rotor_spin": "LLSF"}).fit(train)
    with pytest.raises(QuadfddError, match="unknown method"):
        HybridModel(methods={"rotor_yaw": "PCA"}).fit(train)
    with pytest.raises(QuadfddError, match="methods must name every term"):
        HybridModel(sweep=None).fit(train)
    with pytest.raises(QuadfddError, match="closed form"):
        HybridModel(sweep=None, methods={t.name: "TSE" for t in hover_terms()}).fit(train)
    bad = test_frame.copy()
    bad.loc[bad.index[5], "phi_dot"] = np.nan
    with pytest.raises(QuadfddError, match="NaN"):
        model.predict_accelerations(bad)
    with pytest.raises(QuadfddError, match="horizon_s"):
        model.simulate_free(test_frame, horizon_s=0)
    with pytest.raises(QuadfddError, match="psi_true"):
        model.simulate_free(test_frame.drop(columns=["psi_true"]), start="true")
    with pytest.raises(QuadfddError, match="start"):
        model.simulate_free(test_frame, start="guess")
    with pytest.raises(QuadfddError, match="source"):
        model.secondary_variables(test_frame, source="guess")


def test_cli_model_json():
    result = CliRunner().invoke(main, ["model", "--json", "--sweep", "1", "--runs", "3"])
    assert result.exit_code == 0, result.output
    out = valid(result.output)["results"]
    for r in out["terms"]:
        assert r["agrees"] == (r["selected"] is not None and r["selected"] == r["paper_method"])
        assert {"static R2", "ARX R2", "memory gap", "dynamic", "analytic", "analytic because"} <= set(r)
    assert np.asarray(out["A_hybrid"]).shape[0] == len(out["state_names"])
