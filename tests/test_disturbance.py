"""The residual term (`quadfdd.model.hybrid.disturbance`): the AR(1) of a coloured residual, its held-out
test, the angle error it removes (against a brute-force sum), and the free run it feeds."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.disturbance import ResidualAR, _residual_angle_errors, fit_residual_term
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.terms import hover_terms, lag_terms
from quadfdd.plant.experiment import make_dataset

DT = 0.002
METHODS = {t.name: t.paper_method for t in hover_terms()} | {t.name: "SSI" for t in lag_terms()}


def ou_residuals(n_runs, n, phi, rng):
    """A frame of `n_runs` runs and an AR(1) residual per axis with coefficients `phi` (3,)."""
    r = np.zeros((n_runs, n, 3))
    r[:, 0] = rng.standard_normal((n_runs, 3))
    for k in range(1, n):
        r[:, k] = phi * r[:, k - 1] + np.sqrt(1 - phi**2) * rng.standard_normal((n_runs, 3))
    frame = pd.DataFrame({schema.RUN: np.repeat(np.arange(n_runs), n), schema.TIME: np.tile(np.arange(n) * DT, n_runs)})
    return frame, r.reshape(-1, 3)


def test_ar1_recovered_and_kept_where_it_forecasts():
    rng = np.random.default_rng(0)
    frame, r = ou_residuals(8, 1200, np.array([0.96, 0.9, 0.0]), rng)
    model = fit_residual_term(frame, r, n_steps=200, dt=DT)
    np.testing.assert_allclose(model.fitted_phi_, [0.96, 0.9, 0.0], atol=0.02)
    # a coloured residual is forecast (its share of the angle error falls), a white one is not
    assert model.kept_[:2].all() and (model.gains_[:, :2] > 0).all() and (model.gains_[:, 0] > 0.05).all()
    assert np.all(np.abs(model.gains_[:, 2]) < 0.01)
    np.testing.assert_array_equal(model.phi_[:2], model.fitted_phi_[:2])


def test_angle_errors_against_a_brute_force_sum():
    rng = np.random.default_rng(1)
    frame, r = ou_residuals(2, 60, np.array([0.8, 0.5, -0.3]), rng)
    phi, n_steps, every = np.array([0.7, 0.4, 0.1]), 10, 3
    runs = [np.flatnonzero(frame[schema.RUN].to_numpy() == k) for k in (0, 1)]
    without, with_term = _residual_angle_errors(r, runs, phi, n_steps, DT, every)
    expect = np.zeros((2, 3))
    for idx in runs:
        rr = r[idx]
        for k0 in range(1, len(idx) - n_steps, every):
            for n in range(1, n_steps + 1):
                e = DT**2 * sum((n - j - 0.5) * rr[k0 + j] for j in range(n))
                f = DT**2 * sum((n - j - 0.5) * phi ** (j + 1) * rr[k0 - 1] for j in range(n))
                expect[0] += e**2
                expect[1] += (e - f) ** 2
    np.testing.assert_allclose([without, with_term], expect, rtol=1e-10)


@pytest.fixture(scope="module")
def frames():
    return (make_dataset(12, [], 0, samples=1541, seed=20, log_rate=500.0),
            make_dataset(3, [], 0, samples=1001, seed=21, log_rate=500.0))


@pytest.fixture(scope="module")
def model(frames):
    return HybridModel(sweep=None, methods=METHODS, lag_terms=True).fit(frames[0])  # lag_test.py tests the auto


def test_the_stand_disturbance_is_found_from_true_rates_only(model):
    true = model.disturbance_["true"]
    # the simulator's Ornstein-Uhlenbeck torque: phi = exp(-dt / 0.05 s) on pitch and roll
    np.testing.assert_allclose(true.fitted_phi_[1:], np.exp(-DT / 0.05), atol=0.01)
    assert true.kept_[1:].all()
    # from the derivative filter's rates the residual is the filter's noise: no forecast survives the test
    assert not model.disturbance_["measured"].kept_.any()


def test_free_run_adds_the_forecast_double_integrated(model, frames):
    test = frames[1]
    plain = model.simulate_free(test, 1.0, start="true", disturbance=False)
    fed = model.simulate_free(test, 1.0, start="true")  # default: the residual term the model has
    assert np.array_equal(plain.rows, fed.rows)
    first = np.array([test[schema.TIME].iloc[r] == 0.0 for r in plain.rows[:, 0]])
    np.testing.assert_array_equal(fed.angles[first], plain.angles[first])  # no past sample: nothing to forecast
    later = np.flatnonzero(~first)[0]
    r0 = plain.rows[later, 0]
    rates = test[schema.true_of(schema.EULER_RATES)].to_numpy()
    # the residual is the model's on the columns the run starts from: the true angles and rates
    on_true = test.copy()
    for c in schema.ANGLES + schema.EULER_RATES:
        on_true[c] = test[c + "_true"]
    accel = model.predict_accelerations(on_true).to_numpy()
    last = (rates[r0] - rates[r0 - 1]) / DT - accel[r0 - 1]
    phi = model.disturbance_["true"].phi_
    n = plain.rows.shape[1] - 1
    j = np.arange(n)
    expected = DT**2 * ((n - j - 0.5)[:, None] * phi ** (j[:, None] + 1)).sum(axis=0) * last
    # the static terms see the predicted rates, so the two runs differ by more than the forecast only
    # through the gyroscopic terms (~1e-7 N·m here: a few µrad after 1 s, against the forecast's 1e-3 rad)
    np.testing.assert_allclose(fed.angles[later, -1] - plain.angles[later, -1], expected, rtol=1e-3, atol=5e-6)


def test_residual_term_refused_where_it_does_not_belong(model, frames):
    with pytest.raises(QuadfddError, match="prior_only"):
        model.simulate_free(frames[1], 1.0, prior_only=True, disturbance=True)
    with pytest.raises(QuadfddError, match="AR coefficients"):
        ResidualAR.from_dict({"phi": [2.0, 0.0, 0.0], "sigma": [1.0, 1.0, 1.0]})
