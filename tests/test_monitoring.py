"""PCAMonitor, limits, component selection and contributions against independent computations."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import optimize, stats

from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.monitoring import (
    PCAMonitor,
    empirical_limit,
    group_contributions,
    n_components_cpv,
    n_components_parallel_analysis,
    parallel_analysis_eigenvalues,
    spe_limit_box,
    spe_limit_jackson_mudholkar,
    t2_limit_chi2,
    t2_limit_f,
    t2_limit_f_paper,
)


def correlated(rng, n=300, m=6, factors=2, noise=0.3):
    """n samples of m variables driven by a few latent factors, with uneven means and scales."""
    latent = rng.standard_normal((n, factors))
    weights = rng.standard_normal((factors, m))
    x = latent @ weights + noise * rng.standard_normal((n, m))
    return x * rng.uniform(0.1, 50.0, m) + rng.uniform(-100.0, 100.0, m)


def reference_model(x_train, a):
    """Scaling and loadings by an independent route: np.corrcoef and an SVD of the scaled data."""
    mean, std = x_train.mean(axis=0), x_train.std(axis=0, ddof=1)
    z = (x_train - mean) / std
    _, s, vt = np.linalg.svd(z, full_matrices=False)
    eigenvalues = s**2 / (len(x_train) - 1)
    np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(np.corrcoef(x_train.T)))[::-1],
                               eigenvalues, atol=1e-10)
    return mean, std, vt[:a].T, eigenvalues


@pytest.fixture
def fitted():
    rng = np.random.default_rng(11)
    x = correlated(rng, n=400, m=6)
    return PCAMonitor(n_components=3).fit(x), x, rng


# ------------------------------------------------------------------------------ statistics
def test_statistics_match_a_direct_eigendecomposition():
    rng = np.random.default_rng(1)
    x_train, x_new = correlated(rng, n=500), correlated(rng, n=40) * 1.3
    monitor = PCAMonitor(n_components=3).fit(x_train)
    mean, std, p, lam = reference_model(x_train, 3)

    z = (x_new - mean) / std
    t = z @ p
    t2 = np.sum(t**2 / lam[:3], axis=1)
    spe = np.sum((z - t @ p.T) ** 2, axis=1)

    np.testing.assert_allclose(monitor.mean_, mean)
    np.testing.assert_allclose(monitor.scale_, std)
    np.testing.assert_allclose(monitor.eigenvalues_, lam, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.abs(monitor.components_), np.abs(p.T), atol=1e-10)
    np.testing.assert_allclose(np.abs(monitor.scores(x_new)), np.abs(t), atol=1e-9)
    np.testing.assert_allclose(monitor.t2(x_new), t2, rtol=1e-10)
    np.testing.assert_allclose(monitor.spe(x_new), spe, rtol=1e-10)
    np.testing.assert_allclose(monitor.explained_variance_ratio_, lam[:3] / lam.sum())


def test_t2_with_all_components_is_hotellings_t2():
    rng = np.random.default_rng(2)
    x_train, x_new = correlated(rng, n=60, m=4), correlated(rng, n=10, m=4)
    monitor = PCAMonitor(n_components=4).fit(x_train)
    d = x_new - x_train.mean(axis=0)
    hotelling = np.einsum("ij,ij->i", d, np.linalg.solve(np.cov(x_train.T), d.T).T)
    np.testing.assert_allclose(monitor.t2(x_new), hotelling, rtol=1e-9)
    np.testing.assert_array_equal(monitor.spe(x_new), 0.0)
    assert monitor.spe_limit_ == 0.0
    assert not monitor.alarms(x_train).spe.any()


def test_statistics_are_not_refitted_on_new_data(fitted):
    monitor, x, _ = fitted
    before = {k: getattr(monitor, k).copy() for k in ("mean_", "scale_", "components_")}
    shifted = x[:20] + 1000.0
    first = monitor.t2(shifted)
    monitor.spe(shifted), monitor.contributions(shifted), monitor.alarms(shifted)
    for key, value in before.items():
        np.testing.assert_array_equal(getattr(monitor, key), value)
    # a sample's statistic does not depend on the batch it arrives in
    np.testing.assert_allclose(monitor.t2(shifted[:1]), first[:1])
    assert first.min() > monitor.t2_limit_


def test_long_input_is_scored_in_chunks_like_short_input(fitted, monkeypatch):
    import quadfdd.monitoring.pca as pca_module

    monitor, x, _ = fitted
    whole = monitor.statistics(x)
    monkeypatch.setattr(pca_module, "_ROWS_PER_CHUNK", 7)
    chunked = monitor.statistics(x)
    np.testing.assert_allclose(chunked[0], whole[0])
    np.testing.assert_allclose(chunked[1], whole[1])


def test_score_one_equals_the_batch_path(fitted):
    monitor, x, _ = fitted
    t2, spe = monitor.statistics(x[:25])
    online = np.array([monitor.score_one(row) for row in x[:25]])
    np.testing.assert_allclose(online[:, 0], t2, rtol=1e-12)
    np.testing.assert_allclose(online[:, 1], spe, rtol=1e-10)
    assert all(isinstance(v, float) for v in monitor.score_one(x[0]))


def test_score_one_takes_a_named_series_in_any_order():
    rng = np.random.default_rng(3)
    frame = pd.DataFrame(correlated(rng, n=200, m=4), columns=["a", "b", "c", "d"])
    monitor = PCAMonitor(n_components=2).fit(frame)
    row = frame.iloc[5]
    assert monitor.score_one(row[["d", "b", "a", "c"]]) == pytest.approx(monitor.score_one(row.values))
    with pytest.raises(QuadfddError, match="lacks the variable"):
        monitor.score_one(row[["a", "b", "c"]])
    with pytest.raises(QuadfddError, match="NaN or inf"):
        monitor.score_one([np.nan, 0, 0, 0])
    with pytest.raises(QuadfddError, match=r"one sample of 4 variables, got shape \(2,\)"):
        monitor.score_one([1.0, 2.0])


def test_alarms_frame_keeps_index_and_compares_with_limits():
    rng = np.random.default_rng(4)
    train = pd.DataFrame(correlated(rng, n=300, m=5), columns=list("vwxyz"))
    test = train.iloc[:40].copy() * 1.0
    test.iloc[20:] += 30 * train.std().to_numpy()
    test.index = pd.RangeIndex(100, 140)
    monitor = PCAMonitor(n_components=2).fit(train)
    alarms = monitor.alarms(test)
    assert list(alarms.columns) == ["T2", "SPE", "t2", "spe", "any"]
    assert alarms.index.equals(test.index)
    np.testing.assert_array_equal(alarms.t2, alarms.T2 > monitor.t2_limit_)
    np.testing.assert_array_equal(alarms.spe, alarms.SPE > monitor.spe_limit_)
    np.testing.assert_array_equal(alarms["any"], alarms.t2 | alarms.spe)
    assert alarms["any"].iloc[20:].all()
    assert alarms.attrs["t2_limit"] == monitor.t2_limit_


def test_dataframe_columns_are_matched_by_name():
    rng = np.random.default_rng(5)
    train = pd.DataFrame(correlated(rng, n=200, m=4), columns=["psi", "theta", "phi", "V1"])
    monitor = PCAMonitor(n_components=2).fit(train)
    shuffled = train[["V1", "phi", "psi", "theta"]].assign(run=1, t=0.0)
    np.testing.assert_allclose(monitor.t2(shuffled), monitor.t2(train))
    np.testing.assert_allclose(monitor.t2(train.to_numpy()), monitor.t2(train))
    assert list(monitor.feature_names_in_) == ["psi", "theta", "phi", "V1"]
    assert monitor.units_ == ["rad", "rad", "rad", "V"]
    assert list(monitor.contributions(train).columns) == ["psi", "theta", "phi", "V1"]


# ---------------------------------------------------------------------------------- limits
def test_t2_limits_are_the_f_quantiles():
    a, n, alpha = 11, 500, 0.99
    f = stats.f.ppf(alpha, a, n - a)
    assert t2_limit_f(a, n, alpha) == pytest.approx(a * (n**2 - 1) / (n * (n - a)) * f)
    assert t2_limit_f_paper(a, n, alpha) == pytest.approx(a * (n - 1) / (n - a) * f)
    assert t2_limit_chi2(a, alpha) == pytest.approx(stats.chi2.ppf(alpha, a))
    assert t2_limit_f_paper(a, n, alpha) < t2_limit_f(a, n, alpha)
    assert t2_limit_f(a, 10**7, alpha) == pytest.approx(t2_limit_chi2(a, alpha), rel=1e-4)


def test_t2_limit_forms_are_exact_for_gaussian_data_by_simulation():
    # new observation vs training mean and covariance: the new-observation F form is exact;
    # against the true mean with the estimated covariance: the paper's form is exact
    rng = np.random.default_rng(6)
    reps, n, m, alpha = 40000, 12, 3, 0.95
    train = rng.standard_normal((reps, n, m))
    new = rng.standard_normal((reps, m))
    mean = train.mean(axis=1)
    centred = train - mean[:, None, :]
    cov = np.einsum("rni,rnj->rij", centred, centred) / (n - 1)

    def quad(d):
        return np.einsum("ri,ri->r", d, np.linalg.solve(cov, d[..., None])[..., 0])

    tolerance = 4 * np.sqrt(alpha * (1 - alpha) / reps)
    assert np.mean(quad(new - mean) > t2_limit_f(m, n, alpha)) == pytest.approx(1 - alpha, abs=tolerance)
    assert np.mean(quad(new) > t2_limit_f_paper(m, n, alpha)) == pytest.approx(1 - alpha, abs=tolerance)
    # and the paper's form under-covers a new observation compared with the estimated mean
    assert np.mean(quad(new - mean) > t2_limit_f_paper(m, n, alpha)) > 1 - alpha + tolerance


def weighted_chi2_quantile(eigenvalues, alpha, rng, size=400_000):
    """Quantile of Q = Σ λ_j z_j² by simulation (SPE of normal data in the residual subspace)."""
    return np.quantile((rng.standard_normal((size, len(eigenvalues))) ** 2) @ eigenvalues, alpha)


@pytest.mark.parametrize("eigenvalues", [[1.0, 0.8, 0.5, 0.3, 0.1], [2.0, 0.1, 0.05],
                                         list(np.linspace(1, 0.01, 40))])
@pytest.mark.parametrize("alpha", [0.95, 0.99])
def test_spe_limits_approximate_the_weighted_chi2_quantile(eigenvalues, alpha):
    lam = np.asarray(eigenvalues)
    exact = weighted_chi2_quantile(lam, alpha, np.random.default_rng(8))
    assert spe_limit_jackson_mudholkar(lam, alpha) == pytest.approx(exact, rel=0.03)
    assert spe_limit_box(lam, alpha) == pytest.approx(exact, rel=0.03)


def test_jackson_mudholkar_formula_as_printed_for_positive_h0():
    lam = np.array([0.9, 0.7, 0.4, 0.2])
    t1, t2, t3 = (np.sum(lam**i) for i in (1, 2, 3))
    h0 = 1 - 2 * t1 * t3 / (3 * t2**2)
    c = stats.norm.ppf(0.99)
    printed = t1 * (c * np.sqrt(2 * t2 * h0**2) / t1 + 1 + t2 * h0 * (h0 - 1) / t1**2) ** (1 / h0)
    assert h0 > 0
    assert spe_limit_jackson_mudholkar(lam, 0.99) == pytest.approx(printed, rel=1e-12)
    g, h = t2 / t1, t1**2 / t2
    assert spe_limit_box(lam, 0.99) == pytest.approx(g * stats.chi2.ppf(0.99, h), rel=1e-12)


def test_jackson_mudholkar_stays_meaningful_when_h0_is_negative():
    # one dominant residual eigenvalue among many small ones drives h0 below zero; the printed
    # |h0| form then returns a "limit" below the mean of SPE
    lam = np.array([1.0] + [0.01] * 100)
    exact = weighted_chi2_quantile(lam, 0.95, np.random.default_rng(9))
    limit = spe_limit_jackson_mudholkar(lam, 0.95)
    assert limit > lam.sum()
    assert limit == pytest.approx(exact, rel=0.12)


def test_spe_limits_are_zero_without_a_residual_subspace():
    assert spe_limit_jackson_mudholkar([], 0.99) == 0.0
    assert spe_limit_box([0.0, 0.0], 0.99) == 0.0


def test_empirical_limits_bound_the_training_statistics():
    rng = np.random.default_rng(10)
    x = correlated(rng, n=2000, m=6)
    monitor = PCAMonitor(n_components=2, t2_limit="empirical", spe_limit="empirical",
                         alpha=0.95).fit(x)
    assert monitor.t2_limit_ == pytest.approx(np.quantile(monitor.t2(x), 0.95))
    assert monitor.spe_limit_ == pytest.approx(np.quantile(monitor.spe(x), 0.95))
    assert empirical_limit(np.arange(101.0), 0.9) == pytest.approx(90.0)


@pytest.mark.parametrize("t2_limit, spe_limit", [("f-paper", "box"), ("chi2", "jackson-mudholkar")])
def test_monitor_uses_the_chosen_limit(t2_limit, spe_limit, fitted):
    _, x, _ = fitted
    monitor = PCAMonitor(n_components=3, t2_limit=t2_limit, spe_limit=spe_limit).fit(x)
    expected_t2 = {"f-paper": t2_limit_f_paper(3, len(x)), "chi2": t2_limit_chi2(3)}[t2_limit]
    residual = monitor.eigenvalues_[3:]
    expected_spe = {"box": spe_limit_box(residual),
                    "jackson-mudholkar": spe_limit_jackson_mudholkar(residual)}[spe_limit]
    assert monitor.t2_limit_ == pytest.approx(expected_t2)
    assert monitor.spe_limit_ == pytest.approx(expected_spe)


def test_false_alarm_rates_on_healthy_gaussian_data_are_near_one_minus_alpha():
    rng = np.random.default_rng(12)
    mix = rng.standard_normal((8, 8))
    train = rng.standard_normal((5000, 8)) @ mix
    test = rng.standard_normal((20000, 8)) @ mix
    monitor = PCAMonitor(n_components=4, alpha=0.99).fit(train)
    alarms = monitor.alarms(test)
    assert alarms.t2.mean() == pytest.approx(0.01, abs=0.004)
    assert alarms.spe.mean() == pytest.approx(0.01, abs=0.004)


# ---------------------------------------------------------------------- number of components
def test_cumulative_percent_variance():
    lam = np.array([5.0, 3.0, 1.0, 0.5, 0.5])  # shares .5, .8, .9, .95, 1
    assert n_components_cpv(lam, 0.5) == 1
    assert n_components_cpv(lam, 0.85) == 3
    assert n_components_cpv(lam, 0.90) == 3  # exactly on the boundary counts as reached
    assert n_components_cpv(lam, 0.91) == 4


def test_monitor_cpv_default_is_ninety_percent(fitted):
    _, x, _ = fitted
    monitor = PCAMonitor().fit(x)
    share = np.cumsum(monitor.eigenvalues_) / monitor.eigenvalues_.sum()
    assert share[monitor.n_components_ - 1] >= 0.90 > share[monitor.n_components_ - 2]


def test_parallel_analysis_simulation_matches_random_data_directly():
    n, m, reps = 40, 5, 3000
    rng = np.random.default_rng(13)
    direct = np.mean([np.linalg.eigvalsh(np.corrcoef(rng.standard_normal((n, m)).T))[::-1]
                      for _ in range(reps)], axis=0)
    simulated = parallel_analysis_eigenvalues(n, m, n_iter=reps, random_state=14)
    np.testing.assert_allclose(simulated, direct, rtol=0.02)
    q95 = parallel_analysis_eigenvalues(n, m, n_iter=reps, quantile=0.95, random_state=14)
    assert np.all(q95[:2] > simulated[:2])


def test_parallel_analysis_finds_the_latent_factors_and_is_seeded():
    rng = np.random.default_rng(15)
    x = correlated(rng, n=500, m=10, factors=3, noise=0.5)
    a = PCAMonitor(n_components="pa", random_state=0).fit(x).n_components_
    assert a == 3
    lam = PCAMonitor(n_components=10).fit(x).eigenvalues_
    assert n_components_parallel_analysis(lam, 500, random_state=1) == 3
    np.testing.assert_array_equal(parallel_analysis_eigenvalues(500, 10, 20, random_state=5),
                                  parallel_analysis_eigenvalues(500, 10, 20, random_state=5))


# ---------------------------------------------------------------------------- contributions
def test_t2_paper_contributions_follow_eq_12_term_by_term(fitted):
    monitor, x, rng = fitted
    samples = x[:5] + rng.normal(0, 3, (5, 6)) * monitor.scale_
    z = (samples - x.mean(axis=0)) / x.std(axis=0, ddof=1)
    p, lam = monitor.components_.T, monitor.eigenvalues_[:3]
    expected = np.zeros_like(z)
    for i in range(len(z)):
        for a in range(3):
            t = z[i] @ p[:, a]
            for j in range(z.shape[1]):
                expected[i, j] += max(0.0, t / lam[a] * p[j, a] * z[i, j])
    got = monitor.contributions(samples, "t2", "paper").to_numpy()
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert np.all(got.sum(axis=1) >= monitor.t2(samples) - 1e-9)


def test_t2_complete_decomposition_uses_the_matrix_square_root(fitted):
    monitor, x, rng = fitted
    samples = x[:8] * 1.5
    z = (samples - monitor.mean_) / monitor.scale_
    p, lam = monitor.components_.T, monitor.eigenvalues_[:3]
    d = p @ np.diag(1 / lam) @ p.T
    root = np.real(scipy.linalg.sqrtm(d))
    got = monitor.contributions(samples, "t2", "complete").to_numpy()
    np.testing.assert_allclose(got, (z @ root) ** 2, atol=1e-8)
    np.testing.assert_allclose(got.sum(axis=1), monitor.t2(samples), rtol=1e-9)


@pytest.mark.parametrize("statistic", ["t2", "spe"])
def test_rbc_is_the_drop_of_the_index_reconstructed_along_each_variable(statistic, fitted):
    # the definition of Alcala & Qin (2009): RBC_j = Index(z) - min_f Index(z - f ξ_j)
    monitor, x, rng = fitted
    sample = x[:1] + rng.normal(0, 2, (1, 6)) * monitor.scale_
    z = ((sample - monitor.mean_) / monitor.scale_)[0]
    p, lam = monitor.components_.T, monitor.eigenvalues_[:3]
    index = {"t2": lambda v: v @ p @ np.diag(1 / lam) @ p.T @ v,
             "spe": lambda v: v @ (np.eye(6) - p @ p.T) @ v}[statistic]
    expected = []
    for j in range(6):
        xi = np.eye(6)[j]
        best = optimize.minimize_scalar(lambda f: index(z - f * xi)).fun
        expected.append(index(z) - best)
    got = monitor.contributions(sample, statistic, "rbc").to_numpy()[0]
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-9)


def test_spe_contributions_paper_and_complete(fitted):
    monitor, x, _ = fitted
    samples = x[:10] * 1.2
    z = (samples - monitor.mean_) / monitor.scale_
    p = monitor.components_.T
    e = z - z @ p @ p.T
    signed = monitor.contributions(samples, "spe", "paper").to_numpy()
    np.testing.assert_allclose(signed, np.sign(e) * e**2 / np.sum(e**2, axis=1, keepdims=True))
    complete = monitor.contributions(samples, "spe", "complete").to_numpy()
    np.testing.assert_allclose(complete.sum(axis=1), monitor.spe(samples), rtol=1e-10)


def test_group_contributions_sum_within_groups():
    frame = pd.DataFrame([[1.0, 2.0, 3.0, 4.0], [0.5, -1.0, 0.0, 2.0]], columns=list("abcd"),
                         index=[10, 11])
    groups = {"first": ["a", "b"], "rest": ["c", "d"], "one": ["d"]}
    got = group_contributions(frame, groups)
    expected = pd.DataFrame({"first": [3.0, -0.5], "rest": [7.0, 2.0], "one": [4.0, 2.0]},
                            index=[10, 11])
    pd.testing.assert_frame_equal(got, expected)
    pd.testing.assert_frame_equal(PCAMonitor.group_contributions(frame, groups), expected)
    np.testing.assert_allclose(group_contributions(frame.to_numpy(), {"g": [0, 3]})["g"], [5.0, 2.5])
    with pytest.raises(QuadfddError, match=r"\['zz'\]"):
        group_contributions(frame, {"g": ["a", "zz"]})
    with pytest.raises(QuadfddError, match="list no variables"):
        group_contributions(frame, {"g": []})


# ---------------------------------------------------------------------- property-based tests
@st.composite
def model_and_samples(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    m = draw(st.integers(2, 8))
    n = draw(st.integers(m + 2, 60))
    rng = np.random.default_rng(seed)
    x = correlated(rng, n=n, m=m, factors=draw(st.integers(1, m)), noise=draw(st.floats(0.05, 2)))
    a = draw(st.integers(1, m))
    samples = x[: draw(st.integers(1, 5))] + rng.normal(0, 3, (1, m)) * x.std(axis=0)
    return x, a, samples, rng


def _fit_or_skip(x, a):
    try:
        return PCAMonitor(n_components=a).fit(x)
    except QuadfddError:
        return None  # a drawn data set too collinear for `a` components: refused clearly


@settings(max_examples=40, deadline=None, derandomize=True)
@given(model_and_samples())
def test_statistics_are_non_negative_and_decompositions_add_up(case):
    x, a, samples, _ = case
    monitor = _fit_or_skip(x, a)
    if monitor is None:
        return
    t2, spe = monitor.statistics(samples)
    assert np.all(t2 >= 0) and np.all(spe >= 0)
    np.testing.assert_allclose(monitor.contributions(samples, "t2", "complete").sum(axis=1), t2,
                               rtol=1e-7, atol=1e-9 * (1.0 + t2.max()))
    assert np.all(monitor.contributions(samples, "t2", "paper").to_numpy() >= 0)
    shares = monitor.contributions(samples, "spe", "paper").abs().sum(axis=1).to_numpy()
    positive = spe > 1e-12 * (1 + np.sum(((samples - monitor.mean_) / monitor.scale_) ** 2, axis=1))
    np.testing.assert_allclose(shares[positive], 1.0, rtol=1e-9)
    assert monitor.t2_limit_ > 0 and monitor.spe_limit_ >= 0


@settings(max_examples=25, deadline=None, derandomize=True)
@given(model_and_samples())
def test_spe_vanishes_when_all_components_are_kept(case):
    x, _, samples, _ = case
    monitor = _fit_or_skip(x, x.shape[1])
    if monitor is None:
        return
    np.testing.assert_array_equal(monitor.spe(samples), 0.0)
    assert monitor.score_one(samples[0])[1] == 0.0


@settings(max_examples=40, deadline=None, derandomize=True)
@given(model_and_samples(), st.data())
def test_rbc_of_a_fault_along_one_variable_picks_that_variable(case, draw):
    x, a, _, _ = case
    monitor = _fit_or_skip(x, a)
    if monitor is None:
        return
    m = x.shape[1]
    j = draw.draw(st.integers(0, m - 1))
    magnitude = draw.draw(st.floats(0.5, 50)) * draw.draw(st.sampled_from([-1, 1]))
    sample = monitor.mean_ + magnitude * monitor.scale_ * np.eye(m)[j]
    for statistic in ("t2", "spe"):
        rbc = monitor.contributions(sample[None, :], statistic, "rbc").to_numpy()[0]
        if rbc[j] == 0.0:
            continue  # the index cannot see this direction at all
        assert rbc[j] >= rbc.max() * (1 - 1e-9)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(model_and_samples(), st.floats(0.01, 100), st.floats(-1e3, 1e3))
def test_statistics_do_not_depend_on_the_units_of_a_variable(case, factor, offset):
    x, a, samples, _ = case
    monitor = _fit_or_skip(x, a)
    if monitor is None:
        return
    convert = np.ones(x.shape[1])
    convert[0] = factor
    other = PCAMonitor(n_components=monitor.n_components_).fit(x * convert + offset)
    np.testing.assert_allclose(other.t2(samples * convert + offset), monitor.t2(samples),
                               rtol=1e-6, atol=1e-8)


# -------------------------------------------------------------------------------- bad input
def test_unfitted_monitor_raises_one_clear_error():
    monitor = PCAMonitor()
    for call in (lambda: monitor.t2([[1, 2]]), lambda: monitor.spe([[1, 2]]),
                 lambda: monitor.scores([[1, 2]]), lambda: monitor.alarms([[1, 2]]),
                 lambda: monitor.contributions([[1, 2]]), lambda: monitor.score_one([1, 2]),
                 lambda: monitor.to_bundle()):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()


def test_nan_and_inf_are_refused_with_the_columns_named():
    rng = np.random.default_rng(16)
    frame = pd.DataFrame(correlated(rng, n=100, m=3), columns=["a", "b", "c"])
    bad = frame.copy()
    bad.iloc[3, 1] = np.nan
    with pytest.raises(QuadfddError, match=r"NaN or inf in 1 sample.*\['b'\]"):
        PCAMonitor(2).fit(bad)
    monitor = PCAMonitor(2).fit(frame)
    bad.iloc[4, 2] = np.inf
    with pytest.raises(QuadfddError, match=r"2 sample.*\['b', 'c'\]"):
        monitor.t2(bad)
    with pytest.raises(QuadfddError, match="NaN or inf"):
        monitor.contributions(bad.to_numpy())


def test_wrong_columns_are_refused(fitted):
    monitor, x, _ = fitted
    with pytest.raises(QuadfddError, match="has 5 features, but PCAMonitor is expecting 6 features"):
        monitor.t2(x[:, :5])
    with pytest.raises(QuadfddError, match="must be 2-D.*score_one"):
        monitor.t2(x[0])
    named = PCAMonitor(2).fit(pd.DataFrame(x, columns=list("abcdef")))
    with pytest.raises(QuadfddError, match=r"lacks the column\(s\) \['f'\]"):
        named.spe(pd.DataFrame(x[:, :5], columns=list("abcde")))
    with pytest.raises(QuadfddError, match="non-numeric"):
        named.spe(pd.DataFrame(x, columns=list("abcdef")).assign(f="x"))


def test_constant_column_and_too_few_samples_are_refused():
    rng = np.random.default_rng(17)
    x = correlated(rng, n=50, m=4)
    x[:, 2] = 3.5
    with pytest.raises(QuadfddError, match=r"column\(s\) \['2'\] are constant"):
        PCAMonitor(2).fit(x)
    with pytest.raises(QuadfddError, match="more samples than variables: got 4 samples of 5"):
        PCAMonitor(2).fit(rng.standard_normal((4, 5)))
    with pytest.raises(QuadfddError, match="no samples"):
        PCAMonitor(2).fit(np.empty((0, 3)))


def test_collinear_data_with_too_many_components_is_refused():
    rng = np.random.default_rng(18)
    base = rng.standard_normal((100, 2))
    x = np.column_stack([base, base @ [1.0, 2.0]])
    with pytest.raises(QuadfddError, match="only 2 independent directions"):
        PCAMonitor(3).fit(x)
    assert PCAMonitor(2).fit(x).spe(x).max() < 1e-20


@pytest.mark.parametrize("params, message", [
    ({"n_components": 0}, "n_components"), ({"n_components": 1.5}, "n_components"),
    ({"n_components": "auto"}, "n_components"), ({"n_components": True}, "n_components"),
    ({"n_components": 9}, "exceeds the 6 variables"), ({"alpha": 1.0}, "alpha"),
    ({"t2_limit": "beta"}, "t2_limit"), ({"spe_limit": "chi2"}, "spe_limit"),
])
def test_bad_parameters_are_refused_at_fit_not_construction(params, message, fitted):
    _, x, _ = fitted
    monitor = PCAMonitor(**params)  # the estimator contract: __init__ only stores
    assert monitor.get_params()[next(iter(params))] == next(iter(params.values()))
    with pytest.raises(QuadfddError, match=message):
        monitor.fit(x)


def test_unknown_contribution_method_is_refused(fitted):
    monitor, x, _ = fitted
    with pytest.raises(QuadfddError, match="statistic is one of"):
        monitor.contributions(x, "q", "rbc")
    with pytest.raises(QuadfddError, match="method one of"):
        monitor.contributions(x, "t2", "partial")


def test_estimator_contract(fitted):
    _, x, _ = fitted
    monitor = PCAMonitor(n_components=2, alpha=0.95)
    assert monitor.fit(x) is monitor
    assert monitor.get_params()["alpha"] == 0.95
    assert monitor.set_params(alpha=0.9).fit(x).alpha == 0.9
    assert "alpha=0.9" in repr(monitor)
    with pytest.raises(QuadfddError, match="unknown PCAMonitor parameter"):
        monitor.set_params(alhpa=0.9)
    assert not hasattr(PCAMonitor(), "components_")


def test_refit_on_an_array_forgets_previous_names():
    rng = np.random.default_rng(19)
    x = correlated(rng, n=100, m=3)
    monitor = PCAMonitor(2).fit(pd.DataFrame(x, columns=list("abc")))
    monitor.fit(x)
    assert not hasattr(monitor, "feature_names_in_")
    assert list(monitor.contributions(x[:2]).columns) == [0, 1, 2]


# ------------------------------------------------------------------------------ persistence
def test_save_and_load_round_trip(tmp_path):
    rng = np.random.default_rng(20)
    frame = pd.DataFrame(correlated(rng, n=300, m=5), columns=["psi", "theta", "phi", "V1", "x"])
    monitor = PCAMonitor(n_components="pa", random_state=3, t2_limit="empirical").fit(
        frame, units={"x": "N·m"})
    path = monitor.save(tmp_path / "monitor.qfdd")
    loaded = PCAMonitor.load(path)
    for name in ("mean_", "scale_", "components_", "eigenvalues_"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(monitor, name))
    assert loaded.get_params() == monitor.get_params()
    assert (loaded.t2_limit_, loaded.spe_limit_, loaded.n_components_) == (
        monitor.t2_limit_, monitor.spe_limit_, monitor.n_components_)
    assert list(loaded.feature_names_in_) == list(monitor.feature_names_in_)
    assert loaded.units_ == ["rad", "rad", "rad", "V", "N·m"]
    pd.testing.assert_frame_equal(loaded.alarms(frame), monitor.alarms(frame))
    assert loaded.score_one(frame.iloc[0]) == monitor.score_one(frame.iloc[0])


def test_from_bundle_refuses_inconsistent_data(fitted):
    monitor, x, _ = fitted
    meta, arrays = monitor.to_bundle()
    assert PCAMonitor.from_bundle(meta, arrays).t2(x[:3]) == pytest.approx(monitor.t2(x[:3]))
    with pytest.raises(QuadfddError, match="'mean' has shape"):
        PCAMonitor.from_bundle(meta, {**arrays, "mean": np.zeros(2)})
    with pytest.raises(QuadfddError, match="incomplete"):
        PCAMonitor.from_bundle(meta, {})


def test_a_generator_seed_is_not_stored(fitted):
    _, x, _ = fitted
    monitor = PCAMonitor("pa", random_state=np.random.default_rng(0)).fit(x)
    assert monitor.to_bundle()[0]["params"]["random_state"] is None


def test_scoring_leaves_the_callers_array_untouched(fitted):
    monitor, x, _ = fitted
    sample = np.ascontiguousarray(x[:10] * 2.0)
    copy = sample.copy()
    monitor.scores(sample), monitor.statistics(sample), monitor.contributions(sample, "spe", "rbc")
    np.testing.assert_array_equal(sample, copy)


def test_load_refuses_a_bundle_of_another_kind_or_a_newer_monitor(tmp_path):
    from quadfdd.core.persist import save_bundle

    other = save_bundle(tmp_path / "other.qfdd", "hybrid-model", {}, {})
    with pytest.raises(QuadfddError, match="holds a 'hybrid-model', not a 'pca-monitor'"):
        PCAMonitor.load(other)
    rng = np.random.default_rng(21)
    path = PCAMonitor(2).fit(correlated(rng, n=50, m=3)).save(tmp_path / "newer.qfdd")
    with zipfile.ZipFile(path) as zf:
        meta, arrays = json.loads(zf.read("meta.json")), zf.read("arrays.npz")
    with zipfile.ZipFile(path, "w") as zf:  # as a later quadfdd with a new monitor layout would write it
        zf.writestr("meta.json", json.dumps({**meta, "kind_version": 2}))
        zf.writestr("arrays.npz", arrays)
    with pytest.raises(QuadfddError, match="pca-monitor in layout 2.*reads up to layout 1: upgrade quadfdd"):
        PCAMonitor.load(path)


def test_trajectory_centering_is_the_per_index_mean_and_spread_across_runs():
    """Against numpy directly (no smoothing, no floor): at each sample index the deviation from the
    runs' mean there, scaled by their spread there and by the variable's overall spread; it learns every
    variable of the frame it is given (not its run and time columns)."""
    from quadfdd.monitoring.trajectory import TrajectoryCentering

    rng = np.random.default_rng(8)
    n_runs, n = 6, 40
    base = np.sin(np.linspace(0, 3, n))[:, None] * [1.0, -2.0]
    x = base[None] + rng.normal(scale=[0.1, 0.3], size=(n_runs, n, 2))
    frame = pd.DataFrame({"run": np.repeat(np.arange(n_runs), n), "t": np.tile(np.arange(n) * 0.02, n_runs),
                          "a": x[..., 0].ravel(), "b": x[..., 1].ravel()})
    cen = TrajectoryCentering(smooth=1, floor=0.0).fit(frame)
    assert cen.columns_ == ["a", "b"]
    mean, std = x.mean(axis=0), x.std(axis=0, ddof=1)
    overall = np.sqrt(((x - mean) ** 2).mean(axis=(0, 1)))
    np.testing.assert_allclose(cen.mean_, mean, rtol=1e-12)
    np.testing.assert_allclose(cen.spread_, std, rtol=1e-12)
    got = cen.transform(frame)[["a", "b"]].to_numpy().reshape(n_runs, n, 2)
    np.testing.assert_allclose(got, (x - mean) * overall / std, rtol=1e-10)
    assert cen.transform(frame)["t"].equals(frame["t"])


def test_the_quantiles_are_scipy_stats_bit_for_bit():
    """The limits' quantiles come from scipy.special without importing scipy.stats: the same numbers as
    scipy.stats gives, bit for bit, over levels and degrees of freedom the limits use and beyond."""
    from scipy import stats

    from quadfdd.monitoring.limits import chi2_quantile, f_quantile, normal_quantile, normal_tail

    rng = np.random.default_rng(0)
    for q in [*rng.uniform(0, 1, 50), 0.9, 0.95, 0.99, 0.999, 1e-9, 0.5]:
        assert normal_quantile(q) == stats.norm.ppf(q)
        for df in (1, 2, 3, 5.5, 17, 100.3):
            assert chi2_quantile(q, df) == stats.chi2.ppf(q, df)
            for dfd in (3, 10, 250, 10_000):
                assert f_quantile(q, df, dfd) == stats.f.ppf(q, df, dfd)
    for z in rng.normal(0, 3, 50):
        assert normal_tail(z) == stats.norm.sf(z)
