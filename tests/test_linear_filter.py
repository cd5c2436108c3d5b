"""`vehicle.motor.linear_filter`: scipy's lfilter (axis 0, with its state), one sample at a time and over a
short array bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter, lfilter_zi

from quadfdd.vehicle.motor import linear_filter

FILTERS = {
    "derivative (FIR)": (np.array([0.31, 0.12, -0.05, -0.38]), np.array([1.0])),
    "forgetting sum": (np.array([1.0]), np.array([1.0, -0.987])),
    "moving mean": (np.array([1 - 0.95]), np.array([1.0, -0.95])),
    "motor lag": (np.array([0.0, 1 - 0.9]), np.array([1.0, -0.9])),
    "second order": (np.array([0.2, 0.1]), np.array([1.0, -1.1, 0.3])),
}


@pytest.mark.parametrize("name", list(FILTERS))
def test_one_sample_at_a_time_is_lfilter_bit_for_bit(name):
    """Fed one sample at a time, as lfilter fed one sample at a time (an FIR filter over a whole array is
    a convolution there, summed in another order: equal to rounding only)."""
    b, a = FILTERS[name]
    x = np.random.default_rng(0).normal(size=(300, 4)) * 3.0
    zi = lfilter_zi(b, a)[:, None] * x[0][None, :]
    mine, theirs, rows, want = zi, zi, [], []
    for i in range(len(x)):
        y, mine = linear_filter(b, a, x[i:i + 1], mine)
        w, theirs = lfilter(b, a, x[i:i + 1], axis=0, zi=theirs)
        rows.append(y)
        want.append(w)
    np.testing.assert_array_equal(np.vstack(rows), np.vstack(want))
    np.testing.assert_array_equal(mine, theirs)
    whole, z_whole = lfilter(b, a, x, axis=0, zi=zi)
    np.testing.assert_allclose(np.vstack(rows), whole, rtol=1e-12, atol=1e-12)
    y, z2 = linear_filter(b, a, x, zi)  # a longer chunk is lfilter's own
    np.testing.assert_array_equal(y, whole)
    np.testing.assert_array_equal(z2, z_whole)


@pytest.mark.parametrize("name", [n for n, (b, a) in FILTERS.items() if len(a) > 1])
@pytest.mark.parametrize("shape", [(500,), (500, 3), (200, 2, 3)])
def test_a_short_array_is_lfilter_bit_for_bit_without_it(name, shape, monkeypatch):
    """A recursive filter over a short array (a log's rotor speeds) runs lfilter's own arithmetic in
    Python; over a long one lfilter itself: both equal lfilter bit for bit."""
    import quadfdd.vehicle.motor as motor

    b, a = FILTERS[name]
    x = np.random.default_rng(1).normal(size=shape) * 2.0
    zi = np.multiply.outer(lfilter_zi(b, a), x[0])
    want, want_z = lfilter(b, a, x, axis=0, zi=zi)
    for in_python in (True, False):
        monkeypatch.setattr(motor, "_in_python", lambda size: in_python)
        y, z = linear_filter(b, a, x, zi)
        np.testing.assert_array_equal(y, want)
        np.testing.assert_array_equal(z, want_z)


@pytest.mark.parametrize("rate_hz", [10.0, 20.0, 100.0, 222.0, 235.0, 400.0, 1000.0])
@pytest.mark.parametrize("window_s", [0.05, 0.1, 0.3])
def test_the_causal_derivative_is_scipys_savgol_bit_for_bit(rate_hz, window_s):
    """The effectiveness model's causal derivative and its starting state, computed without scipy.signal,
    are scipy's savgol_coeffs and lfilter_zi exactly."""
    from scipy.signal import savgol_coeffs

    from quadfdd.model.effectiveness import causal_derivative_filter, fir_steady_state

    dt = 1.0 / rate_hz
    b = causal_derivative_filter(dt, window_s)
    w = len(b)
    assert w == max(5, int(round(window_s / dt)) | 1)
    np.testing.assert_array_equal(b, savgol_coeffs(w, 2, deriv=1, delta=dt, pos=w - 1, use="conv"))
    np.testing.assert_array_equal(fir_steady_state(b), lfilter_zi(b, [1.0]))


def test_the_python_budget_is_spent_then_lfilter_runs(monkeypatch):
    import quadfdd.vehicle.motor as motor

    monkeypatch.setattr(motor, "_python_values", 0)
    monkeypatch.setattr(motor, "PYTHON_BUDGET_VALUES", 100)
    monkeypatch.delitem(__import__("sys").modules, "scipy.signal", raising=False)
    assert motor._in_python(60) and not motor._in_python(60) and motor._in_python(40) and not motor._in_python(1)
