"""The selector's term characteristics measured on data: known-answer terms for `dynamic` (a static
product, first-order lags) and `analytic` (a closed form of measured columns, a wrong one, one needing
an unmeasured signal or a derivative)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scipy.signal

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.characteristics import DYNAMIC_THRESHOLD, measure_analytic, measure_dynamic
from quadfdd.model.hybrid.terms import Term, hover_terms
from quadfdd.vehicle.params import HoverParams

PARAMS = HoverParams()
TERMS = {t.name: t for t in hover_terms()}


@pytest.fixture(scope="module")
def rng():
    return np.random.default_rng(7)


def _runs(n_runs, n):
    return np.repeat(np.arange(n_runs), n)


# -- dynamic ----------------------------------------------------------------------------------------


def test_static_product_is_not_dynamic(rng):
    x = rng.standard_normal((6000, 2))
    m = measure_dynamic(x[:, 0] * x[:, 1], x, runs=_runs(6, 1000))
    # a quadratic represents x1 x2 exactly, with or without the past
    assert m.static_r2 == pytest.approx(1.0, abs=1e-9) and m.arx_r2 == pytest.approx(1.0, abs=1e-9)
    assert not m.dynamic and abs(m.gap) < 1e-4


def test_first_order_lag_of_an_input_is_dynamic(rng):
    # y[k] = a y[k-1] + (1 - a) u[k] with white u: y is Gaussian with var (1-a)^2 / (1-a^2), its
    # covariance with u[k] is (1-a), so the best static map of u[k] explains R^2 = 1 - a^2
    a = 0.5
    u = rng.standard_normal((4, 5000))
    y = scipy.signal.lfilter([1 - a], [1, -a], u, axis=1)
    m = measure_dynamic(y.ravel(), u.ravel()[:, None], runs=_runs(4, 5000))
    assert m.static_r2 == pytest.approx(1 - a**2, abs=0.03)
    assert m.arx_r2 == pytest.approx(1.0, abs=1e-9)  # the ARX(1) equation is exact
    assert m.gap == pytest.approx(a, abs=0.03)       # sqrt(1 - static R^2) - 0
    assert m.dynamic


def test_lag_of_the_previous_input_leaves_nothing_to_a_static_map(rng):
    # y[k] = a y[k-1] + (1 - a) u[k-1]: independent of the current white input
    u = rng.standard_normal(20000)
    y = scipy.signal.lfilter([0, 0.2], [1, -0.8], u)
    m = measure_dynamic(y, u[:, None])
    assert abs(m.static_r2) < 0.01 and m.arx_r2 > 1 - 1e-9 and m.dynamic


def test_slow_lag_whose_static_fit_is_good_in_r2_but_not_in_rms(rng):
    # a = 0.3: static R^2 = 0.91 (an R^2 gap of 0.09), relative RMS error 0.3 -> dynamic
    u = rng.standard_normal(20000)
    y = scipy.signal.lfilter([0.7], [1, -0.3], u)
    m = measure_dynamic(y, u[:, None])
    assert m.static_r2 == pytest.approx(0.91, abs=0.01)
    assert m.arx_r2 - m.static_r2 < DYNAMIC_THRESHOLD < m.gap
    assert m.dynamic


def test_zero_map_is_static():
    m = measure_dynamic(np.zeros(500), np.ones((500, 2)))
    assert not m.dynamic and m.static_r2 == 1.0 and "zero map" in m.note


def test_lags_stay_inside_runs(rng):
    x = rng.standard_normal((3000, 1))
    m = measure_dynamic(x[:, 0] ** 2, x, runs=_runs(3, 1000), lags=2, validation=0.34)
    assert m.n_train + m.n_valid == 3000 - 3 * 2
    assert m.n_valid == 1000 - 2  # one whole run held out


@pytest.mark.parametrize("kwargs, message", [
    ({"y": np.zeros(10), "inputs": np.zeros((9, 1))}, "samples"),
    ({"y": np.r_[np.nan, np.ones(99)], "inputs": np.ones((100, 1))}, "NaN"),
    ({"y": np.ones(100), "inputs": np.ones((100, 1)), "lags": 0}, "whole numbers"),
    ({"y": np.ones(100), "inputs": np.ones((100, 1)), "validation": 1.0}, "share"),
    ({"y": np.ones(100), "inputs": np.ones((100, 1)), "runs": np.zeros(5)}, "one label per sample"),
    ({"y": np.ones(5), "inputs": np.ones((5, 1))}, "too few samples"),
])
def test_bad_input_is_refused(kwargs, message):
    with pytest.raises(QuadfddError, match=message):
        measure_dynamic(**kwargs)


# -- analytic ---------------------------------------------------------------------------------------


def _rates_frame(rng, n=2000, noise=0.0):
    true = 0.05 * rng.standard_normal((n, 3))
    frame = pd.DataFrame(true + noise * rng.standard_normal((n, 3)), columns=schema.EULER_RATES)
    return frame, true


def test_closed_form_of_measured_columns_is_analytic(rng):
    frame, true = _rates_frame(rng)
    jyy, jzz = 0.0552, 0.110  # paper Table 5
    target = (jyy - jzz) * true[:, 0] * true[:, 1]  # the paper's roll body term (Jyy - Jzz) psi_dot theta_dot
    m = measure_analytic(TERMS["body_roll"], frame.columns, frame, target, PARAMS)
    assert m.analytic and m.r2 == pytest.approx(1.0, abs=1e-12) and m.independent


def test_wrong_closed_form_is_refused(rng):
    frame, true = _rates_frame(rng)
    target = -(0.0552 - 0.110) * true[:, 0] * true[:, 1]  # sign flipped: residual 2 y
    m = measure_analytic(TERMS["body_roll"], frame.columns, frame, target, PARAMS)
    expected = 1 - 4 * np.sum(target**2) / np.sum((target - target.mean()) ** 2)  # ~ -3
    assert not m.analytic and m.r2 == pytest.approx(expected, rel=1e-9)


def test_noise_free_counterparts_are_preferred(rng):
    frame, true = _rates_frame(rng, noise=0.05)
    target = (0.0552 - 0.110) * true[:, 0] * true[:, 1]
    noisy = measure_analytic(TERMS["body_roll"], frame.columns, frame, target, PARAMS)
    assert not noisy.analytic and noisy.r2 < 0.5  # the form is right, the measured rates are not
    both = frame.join(pd.DataFrame(true, columns=schema.true_of(schema.EULER_RATES)))
    assert measure_analytic(TERMS["body_roll"], frame.columns, both, target, PARAMS).analytic


def test_rotor_term_closed_form_is_jr_rate_times_signed_rotor_sum(rng):
    n = 500
    frame = pd.DataFrame({"theta_dot": 0.05 * rng.standard_normal(n),
                          **{w: 700 + 50 * rng.standard_normal(n) for w in schema.rotor_speeds()}})
    f = TERMS["rotor_roll"].closed_form(PARAMS)
    got = f(frame[list(TERMS["rotor_roll"].signals)].to_numpy())
    omega = frame[schema.rotor_speeds()].to_numpy()
    expected = 1.91e-6 * frame["theta_dot"].to_numpy() * (omega[:, 0] + omega[:, 2] - omega[:, 1] - omega[:, 3])
    np.testing.assert_allclose(np.abs(got), np.abs(expected), rtol=1e-12)  # the paper's rotor term, in magnitude
    m = measure_analytic(TERMS["rotor_roll"], frame.columns, frame, got, PARAMS, independent=False)
    assert m.analytic and not m.independent


def test_term_needing_an_unmeasured_signal_is_not_analytic():
    columns = schema.EULER_RATES + schema.voltages()  # the paper's stand: no rotor speeds
    m = measure_analytic(TERMS["rotor_roll"], columns)
    assert not m.analytic and "Omega1" in m.reason and "not measured" in m.reason


def test_derivative_of_a_measured_signal_does_not_count():
    m = measure_analytic(TERMS["rotor_yaw"], schema.EULER_RATES + schema.voltages() + schema.rotor_speeds())
    assert not m.analytic and "derivative" in m.reason
    assert TERMS["rotor_yaw"].closed_form(PARAMS) is None


def test_terms_hold_formula_signals_not_selector_flags():
    term = TERMS["body_pitch"]
    assert not hasattr(term, "dynamic") and not hasattr(term, "analytic")
    assert term.signals == ("psi_dot", "phi_dot") and term.derivatives == ()
    custom = Term("x", "body gyroscopic", "roll", "f", ("psi_dot",), ("psi_dot", "Omega9"), (), "", "")
    assert not measure_analytic(custom, schema.EULER_RATES).analytic
