"""`vehicle.motor.linear_filter`: scipy's lfilter (axis 0, with its state), one sample at a time bit for bit."""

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
