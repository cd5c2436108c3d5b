"""Fused PCA kernels: numpy path against the independent formulas, numba against numpy."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.monitoring import PCAMonitor, kernels, pca
from quadfdd.monitoring import contributions as contrib

N_ROWS = 700  # not a multiple of any block size: the last block is partial


def _problem(seed=0, m=9, a=3):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((N_ROWS, m)) * rng.uniform(0.5, 4, m) + rng.uniform(-5, 5, m)
    mean, scale = rng.uniform(-5, 5, m), rng.uniform(0.5, 4, m)
    q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    loadings_t = np.ascontiguousarray(q[:, :a].T)
    eigenvalues = np.sort(rng.uniform(0.5, 3, a))[::-1]
    return x, mean, 1.0 / scale, loadings_t, 1.0 / eigenvalues


def _weights(loadings_t, inv_lam):
    return kernels.rbc_weights(loadings_t, inv_lam, "t2"), kernels.rbc_weights(loadings_t, inv_lam, "spe")


def test_numpy_path_matches_the_textbook_formulas():
    x, mean, inv_scale, pt, inv_lam = _problem()
    t2, spe, c_t2, c_spe = kernels.fused_numpy(x, mean, inv_scale, pt, inv_lam, True, True, *_weights(pt, inv_lam))
    z = (x - mean) * inv_scale
    t = z @ pt.T
    np.testing.assert_allclose(t2, np.sum(t**2 * inv_lam, axis=1), rtol=1e-12)
    np.testing.assert_allclose(spe, np.sum((z - t @ pt) ** 2, axis=1), rtol=1e-12)
    np.testing.assert_allclose(c_t2, contrib.t2_contributions_rbc(z, pt.T, 1.0 / inv_lam), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c_spe, contrib.spe_contributions_rbc(z, pt.T), rtol=1e-12, atol=1e-15)


# 1, 3: padded to the four-component kernel; 4: it exactly; 6: the general one with two padded rows;
# 9 of 9 components: no residual subspace, SPE is zero
@pytest.mark.parametrize("a", [1, 3, 4, 6, 9])
def test_compiled_kernels_equal_the_numpy_path(a):
    if not kernels.have_numba():
        pytest.skip("numba is not installed (the speed extra)")
    x, mean, inv_scale, pt, inv_lam = _problem(a=a)
    args = (x, mean, inv_scale, pt, inv_lam, a < x.shape[1], True, *_weights(pt, inv_lam))
    for ours, ref in zip(kernels.numba_kernels().fused(*args), kernels.fused_numpy(*args)):
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    p = np.ascontiguousarray(pt.T)
    packed = kernels.pack_one(mean, inv_scale, p, inv_lam)
    for row in x[:5]:
        ref = kernels.score_one_numpy(row, mean, inv_scale, p, inv_lam, a < 9)
        np.testing.assert_allclose(kernels.numba_kernels().score_one(row, mean, inv_scale, p, inv_lam, a < 9), ref,
                                   rtol=1e-12)
        np.testing.assert_allclose(kernels.numba_kernels().score_one_packed(row, packed, a), ref, rtol=1e-12)


def test_monitor_gives_the_same_numbers_through_either_path(monkeypatch):
    x, *_ = _problem(seed=1)
    frame = pd.DataFrame(x, columns=[f"v{j}" for j in range(x.shape[1])])
    mon = PCAMonitor(n_components=3).fit(frame.iloc[:400])
    test = frame.iloc[400:]
    monkeypatch.setattr(kernels, "numba_kernels", lambda: None)
    monkeypatch.setattr(pca, "_ONE", [None])  # score_one finds its kernel again: the numpy one
    ref = mon.statistics(test), mon.contributions(test, "t2", "rbc"), mon.contributions(test, "spe", "rbc")
    ref_one = [mon.score_one(row) for row in test.to_numpy()[:5]]
    monkeypatch.undo()
    monkeypatch.setattr(kernels, "COMPILED_MIN_ROWS", 0)  # the compiled path even for a short input
    ours = mon.statistics(test), mon.contributions(test, "t2", "rbc"), mon.contributions(test, "spe", "rbc")
    np.testing.assert_allclose(ours[0], ref[0], rtol=1e-12)
    pd.testing.assert_frame_equal(ours[1], ref[1], rtol=1e-12)
    pd.testing.assert_frame_equal(ours[2], ref[2], rtol=1e-12)
    np.testing.assert_allclose([mon.score_one(row) for row in test.to_numpy()[:5]], ref_one, rtol=1e-12)


def test_a_nan_sample_is_named_from_the_outputs(monkeypatch):
    x, *_ = _problem(seed=2)
    mon = PCAMonitor(n_components=3).fit(pd.DataFrame(x, columns=[f"v{j}" for j in range(x.shape[1])]))
    bad = pd.DataFrame(x[:50].copy(), columns=mon.feature_names_in_)
    bad.iloc[7, 4] = np.nan
    for compiled in (False, True):
        monkeypatch.setattr(kernels, "COMPILED_MIN_ROWS", 0 if compiled else 1 << 30)
        with pytest.raises(QuadfddError, match=r"NaN or inf in 1 sample\(s\), in column\(s\) \['v4'\]"):
            mon.statistics(bad)
        with pytest.raises(QuadfddError, match=r"\['v4'\]"):
            mon.contributions(bad, "spe", "rbc")
    with pytest.raises(QuadfddError, match=r"\['v4'\]"):
        mon.score_one(bad.to_numpy()[7].copy())


def test_stacked_statistics_compiled_equal_numpy_and_per_stage_formulas():
    rng = np.random.default_rng(5)
    m_, w = rng.standard_normal((7, 5)), rng.standard_normal(5)
    q, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    pt = np.zeros((3, 7))
    pt[:2, :4], pt[2, 4:] = q[:, :2].T, [0.6, 0.8, 0.0]  # two stages: 4 variables A=2, 3 variables A=1
    l_ = np.zeros((2, 3))
    l_[0, :2], l_[1, 2] = [0.5, 2.0], 1.5
    e_ = np.zeros((2, 7))
    e_[0, :4], e_[1, 4:] = 1.0, 1.0
    t2, spe = kernels.stacked_statistics_numpy(m_, w, pt, np.ascontiguousarray(pt.T), l_, e_)
    z = m_ @ w
    for g, (rows, comps) in enumerate(((slice(0, 4), slice(0, 2)), (slice(4, 7), slice(2, 3)))):
        p = pt[comps, rows].T
        t = z[rows] @ p
        assert t2[g] == pytest.approx(np.sum(t**2 * l_[g, comps]), rel=1e-12)
        assert spe[g] == pytest.approx(np.sum((z[rows] - p @ t) ** 2), rel=1e-12)
    if kernels.have_numba():
        ours = kernels.numba_kernels().stacked_statistics(m_, w, pt, np.ascontiguousarray(pt.T), l_, e_)
        np.testing.assert_allclose(ours, (t2, spe), rtol=1e-12)


@pytest.mark.parametrize("a", [4, 6])
def test_compiled_kernels_over_many_blocks_and_one_output_at_a_time(a):
    """Rows split over parallel blocks (the last one partial), a Fortran-ordered input, and each
    output asked for alone: the numbers of the numpy path."""
    if not kernels.have_numba():
        pytest.skip("numba is not installed (the speed extra)")
    compiled = kernels.numba_kernels()
    rng = np.random.default_rng(4)
    x, mean, inv_scale, pt, inv_lam = _problem(seed=2, m=11, a=a)
    x = np.asfortranarray(rng.standard_normal((2 * compiled.BLOCK + 37, 11)) * 3 + 1)
    w_t2, w_spe = _weights(pt, inv_lam)
    ref = kernels.fused_numpy(x, mean, inv_scale, pt, inv_lam, True, True, w_t2, w_spe)
    for statistics, wt, ws in ((True, None, None), (False, w_t2, None), (False, None, w_spe)):
        ours = compiled.fused(x, mean, inv_scale, pt, inv_lam, True, statistics, wt, ws)
        for got, want in zip(ours, ref):
            if got is not None:
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        assert [o is None for o in ours] == [not statistics, not statistics, wt is None, ws is None]


@pytest.mark.parametrize("a", [1, 3, 4, 16])
def test_one_pass_statistics_of_orthonormal_loadings_equal_the_residual_itself(a):
    """T² + SPE alone with orthonormal loadings (a PCA's) take one pass per row, SPE = ‖z‖² − ‖t‖²: the
    numbers of the numpy path to 1e-12 of each SPE, also for samples on the model plane (SPE ~ 0,
    where the difference would lose every digit) and for non-finite samples."""
    if not kernels.have_numba():
        pytest.skip("numba is not installed (the speed extra)")
    compiled = kernels.numba_kernels()
    m = 16
    x, mean, inv_scale, pt, inv_lam = _problem(seed=6, m=m, a=a)
    x = np.vstack([x, np.zeros((2 * compiled.BLOCK, m))])
    t = np.random.default_rng(7).standard_normal((len(x), a))
    on_plane = mean + (t @ pt) / inv_scale  # z = P t exactly, to rounding
    x[::3] = on_plane[::3]
    x[5, 2], x[8, 0], x[11, 7] = np.nan, np.inf, -np.inf
    ref = kernels.fused_numpy(x, mean, inv_scale, pt, inv_lam, a < m, True)  # (quietly NaN for inf - inf)
    ours = compiled.fused(x, mean, inv_scale, pt, inv_lam, a < m, True, None, None, True)
    finite = np.isfinite(ref[0])
    bad = [5, 8, 11]
    assert not finite[bad].any() and not np.isfinite(ours[0][bad]).any()
    if a < m:  # (with every component kept SPE is zero, whatever the sample)
        assert not np.isfinite(ref[1][bad]).any() and not np.isfinite(ours[1][bad]).any()
    np.testing.assert_allclose(ours[0][finite], ref[0][finite], rtol=1e-12)
    spe_scale = np.maximum(ref[1][finite], 1e-12 * np.sum(((x[finite] - mean) * inv_scale) ** 2, axis=1))
    assert np.max(np.abs(ours[1][finite] - ref[1][finite]) / np.maximum(spe_scale, 1e-300)) < 1e-11
    if a < m:
        assert np.median(ref[1][::3][np.isfinite(ref[1][::3])]) < 1e-20  # the plane's samples were tested


def test_the_monitor_knows_its_loadings_are_orthonormal():
    x, *_ = _problem(seed=1)
    mon = PCAMonitor(n_components=3).fit(x)
    assert mon._orthonormal
    mon.components_ = mon.components_ * 1.01
    mon._prepare()
    assert not mon._orthonormal  # then the two-pass kernel: the residual itself
