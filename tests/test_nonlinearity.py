"""Checks of the harmonic nonlinearity measure against values worked out by hand or by a plain FFT."""

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.nonlinearity import nonlinearity_measure

DT = 0.01


def square_plus(u, t):
    return u + 0.5 * u**2


def lowpass(u, t, tau=0.3):
    """First-order lag, exact for piecewise-constant input: a linear dynamic system."""
    a = np.exp(-DT / tau)
    return scipy.signal.lfilter([0.0, 1.0 - a], [1.0, -a], u, axis=-1)


def closed_loop_states(r, kp=4.0, kd=3.0):
    """Angle and rate of a PD-controlled double integrator (θ̈ = kp (r − θ) − kd θ̇), per row of r."""
    a = np.array([[0.0, 1.0], [-kp, -kd]])
    b = np.array([[0.0], [kp]])
    ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(2), np.zeros((2, 1))), DT)
    x = np.zeros((r.shape[0], 2))
    out = np.empty(r.shape + (2,))
    for k in range(r.shape[1]):
        out[:, k] = x
        x = x @ ad.T + r[:, k:k + 1] @ bd.T
    return out[..., 0], out[..., 1]


def test_square_map_gives_the_documented_value():
    # y = u + u²/2 with u = sin: A0 = 1/4, A1 = 1, A2 = 1/4 -> sqrt(0.09375 / 0.59375)
    res = nonlinearity_measure(square_plus, [1.0], [1.0, 2.5, 7.0], dt=DT)
    assert res.sup == pytest.approx(0.3974, abs=1e-3)
    np.testing.assert_allclose(res.measure, np.sqrt(0.09375 / 0.59375), atol=1e-9)
    np.testing.assert_allclose(res.dc, 0.25, atol=1e-9)
    np.testing.assert_allclose(res.harmonic_amplitudes[..., :3], np.broadcast_to([1.0, 0.25, 0.0], (1, 3, 3)),
                               atol=1e-9)


def test_affine_option_drops_the_dc_part():
    res = nonlinearity_measure(square_plus, [1.0], [1.0], dt=DT, affine=True)
    assert res.sup == pytest.approx(np.sqrt(0.03125 / 0.53125), abs=1e-9)
    # an affine map is "linear" once affine operators are allowed
    assert nonlinearity_measure(lambda u, t: 3.0 + 2.0 * u, [0.5, 2.0], [1.0], dt=DT, affine=True).sup <= 1e-6
    assert nonlinearity_measure(lambda u, t: 3.0 + 2.0 * u, [2.0], [1.0], dt=DT).sup > 0.5


def test_cubic_term_supremum_is_at_the_largest_amplitude():
    # u + c u³: A1 = A + 3cA³/4, A3 = cA³/4 (sin³ = (3 sin − sin 3x) / 4)
    c, amps = 0.2, np.array([0.5, 1.0, 2.0])
    res = nonlinearity_measure(lambda u, t: u + c * u**3, amps, [1.0, 3.0], dt=DT)
    a1, a3 = amps + 0.75 * c * amps**3, 0.25 * c * amps**3
    expected = np.sqrt(a3**2 / (a1**2 + a3**2))
    np.testing.assert_allclose(res.measure, np.repeat(expected[:, None], 2, axis=1), atol=1e-9)
    assert res.argmax[0] == 2.0
    assert res.sup == pytest.approx(expected[-1], abs=1e-9)


@pytest.mark.parametrize("system", [lambda u, t: -4.2 * u, lowpass], ids=["gain", "lowpass"])
def test_linear_systems_measure_zero(system):
    res = nonlinearity_measure(system, [0.1, 1.0, 10.0], [0.5, 2.0, 9.0], dt=DT)
    assert res.sup <= 1e-6


def test_closed_loop_double_integrator_is_linear_and_its_product_term_is_not():
    angle = nonlinearity_measure(lambda r, t: closed_loop_states(r)[0], [1.0], [1.0, 4.0], dt=DT)
    assert angle.sup <= 1e-6
    product = nonlinearity_measure(lambda r, t: np.prod(closed_loop_states(r), axis=0), [1.0], [1.0, 4.0], dt=DT)
    # θ·θ̇ = ½ d(θ²)/dt of a sinusoid: all of it at 2ω, none at ω
    np.testing.assert_allclose(product.measure, 1.0, atol=1e-6)


def test_matches_a_plain_fft_over_whole_periods():
    # dt chosen so that a period is a whole number of samples: compare with numpy's FFT directly
    w, dt, n_per = 2 * np.pi, 0.01, 100

    def saturating(u, t):
        return np.tanh(1.5 * lowpass(u, t) + 0.3)

    res = nonlinearity_measure(saturating, [0.7, 1.5], [w], dt=dt, n_periods=4, n_transient_periods=10)
    t = np.arange(int(np.ceil(14 * n_per)) + 1) * dt
    y = saturating(np.array([[0.7], [1.5]]) * np.sin(w * t), t)[:, -4 * n_per:]
    spec = np.fft.rfft(y, axis=1) / y.shape[1]
    power = np.abs(spec[:, 0]) ** 2 + 2 * np.sum(np.abs(spec[:, 1:]) ** 2, axis=1)
    fundamental = 2 * np.abs(spec[:, 4]) ** 2  # bin 4 = 4 periods in the window
    np.testing.assert_allclose(res.measure[:, 0], np.sqrt(1 - fundamental / power), atol=1e-9)


def test_operating_point_uses_deviation_variables():
    # u = 2 + s: y − y(2) = 3 s + s²/2 -> DC 1/4, A1 = 3, A2 = 1/4
    res = nonlinearity_measure(square_plus, [1.0], [1.0], dt=DT, offset=2.0)
    assert res.sup == pytest.approx(np.sqrt(0.09375 / (0.09375 + 4.5)), abs=1e-9)


def test_vector_offset_drives_one_channel_of_a_multi_input_system():
    seen = {}

    def bilinear(u, t):
        seen["shape"] = u.shape
        return u[:, 0] * u[:, 1]

    # exciting x0 around x1 = 2 leaves 2 s: linear in the deviation
    res = nonlinearity_measure(bilinear, [0.5, 1.0], [1.0], dt=DT, offset=[0.0, 2.0], channel=0)
    assert seen["shape"][:2] == (3, 2)  # two experiments plus the constant baseline, two inputs
    assert res.sup <= 1e-9
    # x0² + x1 excited on x0 around 1: 2 s + s² -> DC A²/2, A1 = 2A, A2 = A²/2
    res = nonlinearity_measure(lambda u, t: u[:, 0] ** 2 + u[:, 1], [1.0], [1.0], dt=DT, offset=[1.0, 0.0])
    assert res.sup == pytest.approx(np.sqrt(0.375 / (0.375 + 2.0)), abs=1e-9)


def test_zero_output_counts_as_linear():
    res = nonlinearity_measure(lambda u, t: 0.0 * u, [1.0], [1.0], dt=DT)
    assert res.sup == 0.0


@pytest.mark.parametrize("system, message", [
    (lambda u, t: np.cumsum(np.cumsum(u, axis=1), axis=1) * DT**2, "not periodic"),       # double integrator
    (lambda u, t: scipy.signal.lfilter([1.0], [1.0, -1.002], u, axis=1), "not periodic"),  # unstable pole
    (lambda u, t: np.where(t > 50.0, np.inf, u), "not finite"),
], ids=["double-integrator", "unstable-pole", "overflow"])
def test_unstable_responses_are_refused(system, message):
    with pytest.raises(QuadfddError, match=message):
        nonlinearity_measure(system, [1.0], [1.0], dt=DT, n_transient_periods=20)


def test_an_unfinished_transient_is_refused_with_advice():
    slow = lambda u, t: lowpass(u, t, tau=20.0) + np.exp(-t / 20.0)  # noqa: E731
    with pytest.raises(QuadfddError, match="n_transient_periods"):
        nonlinearity_measure(slow, [1.0], [1.0], dt=DT, n_transient_periods=1)
    # a longer transient in seconds lets it settle (e^-12 of the start left)
    assert nonlinearity_measure(slow, [1.0], [1.0], dt=DT, n_transient_periods=1, transient_time=240.0).sup < 1e-3


@pytest.mark.parametrize("kwargs, message", [
    ({"amplitudes": [1.0, np.nan]}, "NaN"),
    ({"amplitudes": [-1.0]}, "positive"),
    ({"frequencies": [0.0]}, "positive"),
    ({"frequencies": [1000.0]}, "samples per period"),
    ({"dt": -0.1}, "dt"),
    ({"n_periods": 1}, "n_periods"),
    ({"offset": [0.0, 1.0], "channel": 2}, "channel"),
    ({"system": "not callable"}, "callable"),
    ({"system": lambda u, t: u[:, :-1]}, "shape"),
])
def test_bad_arguments_give_clear_errors(kwargs, message):
    args = {"system": square_plus, "amplitudes": [1.0], "frequencies": [1.0], "dt": DT, **kwargs}
    with pytest.raises(QuadfddError, match=message):
        nonlinearity_measure(args.pop("system"), args.pop("amplitudes"), args.pop("frequencies"), **args)


def test_result_object_frame_and_plot():
    import matplotlib

    matplotlib.use("Agg")
    res = nonlinearity_measure(lambda u, t: u + 0.1 * u**3, [0.5, 1.0, 2.0], [1.0, 2.0], dt=DT)
    frame = res.to_frame()
    assert len(frame) == 6 and {"amplitude", "frequency", "measure", "dc", "A1", "A3"} <= set(frame.columns)
    assert frame["measure"].max() == res.sup
    fig = res.plot()
    assert fig.axes[0].get_lines()


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.lists(st.floats(-3, 3), min_size=4, max_size=4), st.floats(0.1, 3.0))
def test_measure_lies_in_the_unit_interval(coefs, amplitude):
    poly = np.polynomial.Polynomial(coefs)
    res = nonlinearity_measure(lambda u, t: poly(u), [amplitude], [1.0], dt=0.05, n_transient_periods=0)
    assert 0.0 <= res.sup <= 1.0
