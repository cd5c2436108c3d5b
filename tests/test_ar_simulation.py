"""The flight-minute calibration on arrays (`quadfdd.fdd.budget.ar_simulation`, its compiled loop in
`ar_compiled`) against the calibration as it was written before it (kept below as the reference: one
AR fit per replicate, lagged block by block, scipy's Gumbel fit) with the minutes' levels by brute force
as the scorer sees them (each sample's last `span` samples, none before the first: the first span − 1
samples have no level, a minute without a level is left out): the same limits to rounding, on synthetic
held-out series and on the held-out blocks of the shared ArduPilot hover logs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.signal import lfilter

from quadfdd.fdd.budget import ar_simulation, calibrator
from quadfdd.fdd.budget import peak_limits as calibration
from quadfdd.fdd.budget.peak_limits import (
    AR_MAX_ORDER,
    BOOT_MINUTES,
    CONSERVATIVE_QUANTILE,
    MAX_BOOT_SAMPLES,
    MAX_SIM_SAMPLES,
    N_BOOT,
    SIM_MINUTES,
    ar_calibrate,
)
from shared_data import DATA


# ------------------------------------------------------------------------------ the reference
def ref_fit_ar(series, max_order=AR_MAX_ORDER):
    ys = [np.asarray(y, dtype=float) for y in series if len(y) > max_order + 2]
    if not ys:
        ys = [np.asarray(y, dtype=float) for y in series if len(y) >= 3]
        max_order = 1
    mu = float(np.mean(np.concatenate(ys)))
    best = None
    for p in range(1, max_order + 1):
        xs, ts = [], []
        for y in ys:
            z = y - mu
            xs.append(np.column_stack([z[p - j - 1:len(z) - j - 1] for j in range(p)]))
            ts.append(z[p:])
        x, t = np.vstack(xs), np.concatenate(ts)
        phi = np.linalg.lstsq(x, t, rcond=None)[0]
        res = t - x @ phi
        bic = len(t) * np.log(max(float(np.mean(res**2)), 1e-300)) + p * np.log(max(len(t), 2))
        if np.all(np.abs(np.roots(np.concatenate([[1.0], -phi]))) < 0.999) and (best is None or bic < best[0]):
            best = (bic, phi, res, p)
    return {"mean": mu, "phi": best[1], "residuals": best[2], "order": best[3]}


def ref_gumbel_quantile(peaks, exceedance):
    loc, scale = stats.gumbel_r.fit(np.log(np.maximum(np.asarray(peaks, dtype=float), 1e-12)))
    return float(np.exp(stats.gumbel_r.ppf(1.0 - exceedance, loc=loc, scale=scale)))


def ref_trailing(v, span, how):
    """At each sample the minimum ("min") or the mean of the last `span` samples, by shifted copies (NaN
    for the first span − 1)."""
    n = len(v)
    out = np.full(n, np.nan)
    if n >= span:
        acc = v[span - 1:].copy()
        for j in range(1, span):
            acc = np.minimum(acc, v[span - 1 - j:n - j]) if how == "min" else acc + v[span - 1 - j:n - j]
        out[span - 1:] = acc if how == "min" else acc / span
    return out


def ref_minute_peaks_loop(y, per_minute, k, window, clip):
    """Each minute's peak of exp(`y`) by a plain loop over every sample's own last `span` samples (−inf
    for a minute where none has a full window; 0 after the exponential)."""
    v = np.exp(y) if window is None else np.minimum(np.exp(y), clip)
    span = max(k, 1) if window is None else window
    peaks = []
    for m in range(len(y) // per_minute):
        best = -np.inf
        for i in range(m * per_minute, (m + 1) * per_minute):
            if i >= span - 1:
                last = v[i - span + 1:i + 1]
                best = max(best, float(last.min()) if window is None else float(last.sum()) / span)
        peaks.append(0.0 if window is None and best == -np.inf else best)
    return np.array(peaks)


def ref_level_at(ar, minutes, dt, k, window, budget, rng, max_samples=MAX_SIM_SAMPLES, clip=None):
    per_minute = max(int(round(60.0 / dt)), 1)
    n_min = int(max(20, min(minutes, max_samples // per_minute)))
    burn = 50 * len(ar["phi"]) + 200
    e = ar["residuals"][rng.integers(0, len(ar["residuals"]), size=n_min * per_minute + burn)]
    ratio = np.exp(ar["mean"] + lfilter([1.0], np.concatenate([[1.0], -ar["phi"]]), e)[burn:])
    if window is None:
        level = ref_trailing(ratio, k, "min")
    else:
        level = ref_trailing(np.minimum(ratio, clip) if clip is not None else ratio, window, "mean")
    peaks = np.fmax.reduce(level.reshape(-1, per_minute), axis=1)
    peaks = peaks[~np.isnan(peaks)]
    return ref_gumbel_quantile(peaks, min(budget, 0.5))


def ref_ar_calibrate(series, budget, dt, persistence, window=None, seed=0, clip=None):
    """The limits (point, bootstrap bound and interval) as `ar_calibrate` computed them before."""
    series = [np.log(np.maximum(np.asarray(r, dtype=float), 1e-9)) for r in series if len(r)]
    rng = np.random.default_rng(seed)
    k = max(int(persistence), 1)
    point = ref_level_at(ref_fit_ar(series), SIM_MINUTES, dt, k, window, budget, rng, clip=clip)
    reps = []
    for _ in range(N_BOOT):
        pick = rng.integers(0, len(series), size=len(series))
        reps.append(ref_level_at(ref_fit_ar([series[i] for i in pick]), BOOT_MINUTES, dt, k, window, budget, rng,
                                 MAX_BOOT_SAMPLES, clip))
    logs = np.log(reps)
    bound = float(np.exp(np.mean(logs) + stats.norm.ppf(CONSERVATIVE_QUANTILE) * np.std(logs, ddof=1)))
    return {"point": point, "bound": bound,
            "interval": [float(np.quantile(reps, 0.05)), float(np.quantile(reps, 0.95))]}


# ---------------------------------------------------------------------------------- the tests
def _same_limits(series, budget, dt, persistence, window=None, clip=None, seed=0, rtol=1e-9):
    got = ar_calibrate(series, budget, dt, persistence, window, seed=seed, clip=clip)
    ref = ref_ar_calibrate(series, budget, dt, persistence, window, seed=seed, clip=clip)
    assert got["scale_point"] == pytest.approx(max(ref["point"], 1.0), rel=rtol)
    assert got["scale_interval"] == pytest.approx([max(v, 1.0) for v in ref["interval"]], rel=rtol)
    assert got["scale"] >= max(ref["bound"], ref["point"], 1.0) * (1 - rtol)
    return got


def _held_out(rng, n_groups=8, n=60, phi=(0.7, -0.2)):
    """Held-out ratio series of an AR(2) log statistic, one per group (one group too short to fit)."""
    out = []
    for g in range(n_groups):
        y = lfilter([1.0], [1.0, *(-np.asarray(phi))], 0.3 * rng.standard_normal(n + 100))[100:]
        out.append(np.exp(y - 0.5))
    return out + [np.array([1.2, 0.9])]


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_the_limits_are_the_reference_limits_on_either_path(monkeypatch, path):
    """10 Hz blocks (a point estimate of 240 000 simulated samples): the fast rule, the slow rule with its
    clip and the motor rule's trailing mean, on the numpy path and on the compiled loop."""
    monkeypatch.setattr(ar_simulation, "COMPILED_MIN_SAMPLES", 0 if path == "compiled" else 10**12)
    if path == "numpy":
        monkeypatch.setattr(ar_simulation, "_compiled", lambda: None)
    elif ar_simulation._compiled() is None:
        pytest.fail("numba is in the test extra: the compiled loop must be tested")
    series = _held_out(np.random.default_rng(3))
    fast = _same_limits(series, 0.0033, 0.1, 2)
    _same_limits(series, 0.0033, 0.1, 2, window=50, clip=fast["scale"], seed=1)
    _same_limits(series, 0.0033, 0.1, 2, window=50, seed=2)


def test_the_compiled_peaks_equal_a_plain_loop_where_windows_cross_minutes_and_the_start():
    """Windows longer than a minute and the start (no window before the first sample): each minute's peak
    as a plain loop over every sample's last `span` samples gives it, on either path."""
    kernels = ar_simulation._compiled()
    assert kernels is not None, "numba is in the test extra: the compiled loop must be tested"
    rng = np.random.default_rng(0)
    for phi in ([0.99], [0.6, 0.2], [0.5, 0.1, -0.1, 0.05, 0.02]):
        phi = np.asarray(phi)
        for per_minute, k, window in ((600, 22, None), (13, 22, None), (600, 1, None), (600, 0, 50), (13, 0, 50),
                                      (600, 0, 2)):
            e = rng.standard_normal(per_minute * 30 + 300)
            y = 0.3 + lfilter([1.0], np.concatenate([[1.0], -phi]), e)[300:]
            want = ar_simulation.minute_peaks(y, per_minute, k, window, None if window is None else 1.5)
            got = kernels.ar_minute_peaks(e, phi, 0.3, np.zeros(len(e) // per_minute + 1), 300, per_minute, k, window or 0, 1.5 if window else np.inf)
            np.testing.assert_allclose(got, want, rtol=1e-12)
            loop = ref_minute_peaks_loop(y, per_minute, k, window, 1.5)
            np.testing.assert_allclose(want, loop, rtol=1e-12)
            assert np.isfinite(loop[-1]) and loop[-1] > 0


def test_brent_root_takes_scipys_steps():
    """The same root as scipy's brentq to the last bit, on smooth, kinked and flat-ended brackets."""
    from scipy.optimize import brentq
    rng = np.random.default_rng(3)
    tried = 0
    for _ in range(400):
        c = rng.normal(size=4)

        def f(x, c=c):
            return float(c[0] * x ** 3 + c[1] * abs(x) + c[2] + np.sin(c[3] * x))

        if np.sign(f(-5.0)) == np.sign(f(5.0)):
            continue
        for xtol in (1e-14, 1e-6):
            assert ar_simulation.brent_root(f, -5.0, 5.0, xtol, 1e-14) == brentq(f, -5.0, 5.0, xtol=xtol, rtol=1e-14)
        tried += 1
    assert tried > 100
    assert ar_simulation.brent_root(lambda x: x - 2.0, 0.0, 2.0, 1e-14, 1e-14) == 2.0
    with pytest.raises(ValueError, match="different signs"):
        ar_simulation.brent_root(lambda x: x * x + 1.0, -1.0, 1.0, 1e-14, 1e-14)


def test_the_gumbel_fit_is_scipys():
    for seed in range(5):
        x = np.random.default_rng(seed).gumbel(2.0, 0.3 + seed, size=40 + 50 * seed)
        assert ar_simulation.gumbel_fit(x) == pytest.approx(stats.gumbel_r.fit(x), rel=1e-12)


def test_the_lagged_fit_is_the_fit_of_the_lagged_blocks():
    """Every bootstrap replicate's fit from the one stack: the reference's coefficients and residuals."""
    rng = np.random.default_rng(1)
    series = [np.log(s) for s in _held_out(rng)]
    lagged, used, order = calibration._lagged(series, AR_MAX_ORDER)
    where = {i: j for j, i in enumerate(used)}
    for _ in range(5):
        pick = rng.integers(0, len(series), size=len(series))
        got = calibration._fit_pick(series, pick, lagged, where, order)
        want = ref_fit_ar([series[i] for i in pick])
        assert got["order"] == want["order"] and got["mean"] == want["mean"]
        np.testing.assert_array_equal(got["phi"], want["phi"])
        np.testing.assert_array_equal(got["residuals"], want["residuals"])


CUTPROP = DATA / "ardupilot_cutprop"


@pytest.mark.skipif(not (CUTPROP / "hover_good_prop_2.BIN").is_file(), reason="shared ArduPilot logs absent")
def test_the_limits_on_the_shared_hover_logs_are_the_reference_limits(monkeypatch):
    """The held-out blocks of the two healthy ArduPilot hover logs, each rule as the fit calibrates it."""
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    calls = []

    def recording(*args, **kwargs):
        calls.append((args, kwargs))
        return ar_calibrate(*args, **kwargs)

    monkeypatch.setattr(calibrator, "ar_calibrate", recording)
    model = FlightFDD().fit([read_log(CUTPROP / n) for n in ("hover_good_prop_1.BIN", "hover_good_prop_2.BIN")])
    # the fast and slow rules are simulated; the motor rule's share goes to each motor's own limit instead
    assert [c[1]["seed"] for c in calls] == [0, 1]
    cal = model.fdd_.calibration_
    assert cal["rules"]["motor"]["method"] == "per-motor limits" and "motor_scale" not in cal
    assert sorted(cal["motors"]) == ["1", "2", "3", "4"]
    for (series, budget, dt, persistence, window, _minutes), kw in calls:
        _same_limits(series, budget, dt, persistence, window, clip=kw["clip"], seed=kw["seed"])


def test_the_conservative_bound_is_the_quantile_of_a_normal_law_of_the_replicates_logarithms():
    from quadfdd.fdd.budget.peak_limits import replicate_quantile

    rng = np.random.default_rng(3)
    reps = np.exp(rng.normal(2.0, 0.5, 20_000))
    assert replicate_quantile(reps, 0.9) == pytest.approx(np.exp(2.0 + stats.norm.ppf(0.9) * 0.5), rel=0.02)
    assert replicate_quantile(np.full(5, 7.0), 0.9) == pytest.approx(7.0)
    # ten replicates, one far out: the fitted bound is not the outlier itself
    few = np.array([4.0, 4.2, 3.9, 4.1, 4.3, 3.8, 4.0, 4.2, 4.1, 40.0])
    assert np.quantile(few, 0.9) < replicate_quantile(few, 0.9) < few.max()


@pytest.mark.parametrize("phi", [[0.96], [0.99], [-0.7], [0.6, 0.2], [0.5, 0.1, -0.1, 0.05, 0.02], [1.2, -0.5]])
def test_the_ar_recursion_is_lfilters(phi):
    """The blocked AR recursion of the numpy path is scipy's lfilter to rounding, for lengths that do and
    do not fill its last block, from one sample up."""
    rng = np.random.default_rng(3)
    for n in (1, 5, ar_simulation.AR_BLOCK, ar_simulation.AR_BLOCK + 1, 1000, 30_001):
        e = rng.standard_normal(n)
        want = lfilter([1.0], np.concatenate([[1.0], -np.asarray(phi)]), e)
        got = ar_simulation.ar_filter(phi, e)
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * max(np.max(np.abs(want)), 1.0))
