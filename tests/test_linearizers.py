"""Checks of the four linearizers: each recovers a function it can represent, and fails clearly."""

import json

import numpy as np
import pytest
import scipy.signal

from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.model.hybrid.linearizers import LINEARIZERS, LLSF, SSI, TSE, TSFI, linearizer_from_bundle


@pytest.fixture
def rng():
    return np.random.default_rng(7)


# -- known systems -------------------------------------------------------------------------------

A_TRUE = np.array([[0.9, 0.2], [-0.1, 0.8]])  # eigenvalues 0.85 ± 0.1323j
B_TRUE = np.array([[1.0, 0.3], [0.5, -1.0]])
C_TRUE = np.array([[1.0, 0.0]])
D_TRUE = np.array([[0.0, 0.4]])


def simulate(u, a=A_TRUE, b=B_TRUE, c=C_TRUE, d=D_TRUE, offset=0.0, steady=True):
    """Reference simulation of x+ = A x + B u, y = C x + D u (+ offset), written out step by step."""
    x = np.linalg.solve(np.eye(len(a)) - a, b @ u[0]) if steady else np.zeros(len(a))
    y = []
    for uk in u:
        y.append(c @ x + d @ uk)
        x = a @ x + b @ uk
    return np.array(y) + offset


def sorted_eig(m):
    ev = np.linalg.eigvals(m)
    return ev[np.lexsort((ev.imag, ev.real))]


# -- LLSF and TSE --------------------------------------------------------------------------------

def test_llsf_recovers_an_affine_map(rng):
    x = rng.normal(size=(200, 3))
    coef, intercept = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, 1.0]]), np.array([0.3, -1.0])
    model = LLSF().fit(x, x @ coef.T + intercept)
    np.testing.assert_allclose(model.coef_, coef, atol=1e-12)
    np.testing.assert_allclose(model.intercept_, intercept, atol=1e-12)
    assert model.rank_ == 4 and model.predict(x[:5]).shape == (5, 2)
    through_origin = LLSF(fit_intercept=False).fit(x, x @ coef[0])
    np.testing.assert_allclose(through_origin.coef_, coef[:1], atol=1e-12)
    assert through_origin.predict(x[:5]).shape == (5,)


def test_llsf_is_the_least_squares_line_of_a_curve(rng):
    # best line through y = x² on x uniform in [-1, 1] has slope 0 and intercept E[x²] ≈ 1/3
    x = np.linspace(-1, 1, 2001)[:, None]
    model = LLSF().fit(x, x[:, 0] ** 2)
    assert model.coef_[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert model.intercept_[0] == pytest.approx(np.mean(x**2), abs=1e-12)


def test_tse_recovers_a_linear_map_exactly(rng):
    coef = np.array([[2.0, -1.0, 0.5]])
    x = rng.normal(size=(50, 3))
    model = TSE(function=lambda z: z @ coef[0] + 4.0).fit(x, x @ coef[0] + 4.0)
    np.testing.assert_allclose(model.coef_, coef, atol=1e-9)
    np.testing.assert_allclose(model.predict(x), x @ coef[0] + 4.0, atol=1e-9)
    np.testing.assert_allclose(model.operating_point_, x.mean(axis=0))  # default operating point
    assert model.function_error_ == 0.0 and model.approximation_error_ < 1e-9


def test_tse_jacobian_of_a_gyroscopic_product_matches_the_analytic_one(rng):
    # (Jyy − Jzz) ψ̇ θ̇ at (ψ̇0, θ̇0): gradient (Jyy − Jzz)·(θ̇0, ψ̇0); value at x0 kept
    k, x0 = 0.0552 - 0.110, np.array([0.3, -0.2])
    term = lambda z: k * z[:, 0] * z[:, 1]  # noqa: E731
    model = TSE(function=term, operating_point=x0).fit(rng.normal(size=(20, 2)))
    np.testing.assert_allclose(model.coef_, [[k * x0[1], k * x0[0]]], rtol=1e-8)
    assert model.predict(x0[None, :])[0] == pytest.approx(term(x0[None, :])[0], rel=1e-10)
    supplied = TSE(function=term, operating_point=x0, jacobian=lambda p: k * p[::-1]).fit(np.zeros((1, 2)))
    np.testing.assert_allclose(supplied.coef_, model.coef_, rtol=1e-8)


def test_tse_refuses_a_function_that_does_not_describe_the_target(rng):
    x = rng.normal(size=(30, 2))
    with pytest.raises(QuadfddError, match="does not describe the target"):
        TSE(function=lambda z: z[:, 0] * z[:, 1]).fit(x, -x[:, 0] * x[:, 1])  # sign error
    noisy = x[:, 0] * x[:, 1] + 1e-3 * rng.normal(size=30)
    assert TSE(function=lambda z: z[:, 0] * z[:, 1], target_rtol=None).fit(x, noisy).function_error_ > 0


def test_tse_needs_a_function():
    with pytest.raises(QuadfddError, match="analytic function"):
        TSE().fit(np.zeros((3, 2)))


# -- TSFI ----------------------------------------------------------------------------------------

def test_tsfi_recovers_a_bilinear_term_exactly(rng):
    x = rng.uniform(-1.0, 2.0, size=(300, 2))
    model = TSFI(n_mfs=2, conjunction="product").fit(x, x[:, 0] * x[:, 1])
    inside = rng.uniform(x.min(axis=0), x.max(axis=0), size=(500, 2))
    np.testing.assert_allclose(model.predict(inside), inside[:, 0] * inside[:, 1], atol=1e-10)
    assert len(model.rules_) == 4 and model.consequents_.shape == (4, 1, 3)
    # the tangent at x0 of the blended model is the product's gradient (x1, x0)
    coef, intercept = model.local_linear([0.5, 1.2])
    np.testing.assert_allclose(coef, [[1.2, 0.5]], atol=1e-7)
    assert intercept[0] == pytest.approx(-0.6, abs=1e-7)


def test_tsfi_with_min_conjunction_cannot_represent_the_product(rng):
    x = rng.uniform(-1.0, 2.0, size=(300, 2))
    model = TSFI(conjunction="min").fit(x, x[:, 0] * x[:, 1])
    assert np.max(np.abs(model.predict(x) - x[:, 0] * x[:, 1])) > 1e-2


def test_tsfi_firing_strengths_form_a_partition_of_unity(rng):
    x = rng.normal(size=(200, 3))
    for mf in ("triangular", "gaussian"):
        model = TSFI(n_mfs=[3, 2], partition=[0, 2], mf=mf).fit(x, np.sin(x[:, 0]) * x[:, 2] + x[:, 1])
        beta = model.firing_strengths(rng.normal(size=(50, 3)) * 3)
        assert beta.shape == (50, 6)
        np.testing.assert_allclose(beta.sum(axis=1), 1.0)
        # local models fit the smooth term better than one global line
        err_fuzzy = np.std(model.predict(x) - (np.sin(x[:, 0]) * x[:, 2] + x[:, 1]))
        err_line = np.std(LLSF().fit(x, np.sin(x[:, 0]) * x[:, 2] + x[:, 1]).predict(x)
                          - (np.sin(x[:, 0]) * x[:, 2] + x[:, 1]))
        assert err_fuzzy < 0.5 * err_line


def test_tsfi_refuses_a_constant_premise_and_too_little_data(rng):
    x = np.column_stack([rng.normal(size=40), np.ones(40)])
    with pytest.raises(QuadfddError, match="empty range"):
        TSFI().fit(x, x[:, 0])
    assert TSFI(partition=[0]).fit(x, x[:, 0]).rank_ >= 1
    with pytest.raises(QuadfddError, match="only 10 samples"):
        TSFI(n_mfs=3).fit(rng.normal(size=(10, 2)), np.zeros(10))
    with pytest.raises(QuadfddError, match="partition"):
        TSFI(partition=[5]).fit(rng.normal(size=(20, 2)), np.zeros(20))
    with pytest.raises(QuadfddError, match="n_mfs"):
        TSFI(n_mfs=1).fit(rng.normal(size=(20, 2)), np.zeros(20))


# -- SSI -----------------------------------------------------------------------------------------

def test_ssi_recovers_the_eigenvalues_of_a_known_system(rng):
    u = rng.normal(size=(2000, 2))
    y = simulate(u)
    model = SSI(n_block_rows=8).fit(u, y)
    assert model.order_ == 2  # chosen from the singular-value gap
    np.testing.assert_allclose(sorted_eig(model.A_), sorted_eig(A_TRUE), atol=1e-8)
    u_new = rng.normal(size=(300, 2))
    np.testing.assert_allclose(model.predict(u_new), simulate(u_new), atol=1e-8)


def test_ssi_handles_an_operating_point_and_several_runs(rng):
    runs = [rng.normal(size=(800, 2)) + [3.5, -1.0] for _ in range(3)]
    targets = [simulate(u, offset=0.7)[:, 0] for u in runs]
    model = SSI(order=2).fit(runs, targets)
    np.testing.assert_allclose(sorted_eig(model.A_), sorted_eig(A_TRUE), atol=1e-8)
    u_new = rng.normal(size=(200, 2)) + [3.5, -1.0]
    np.testing.assert_allclose(model.predict(u_new), simulate(u_new, offset=0.7)[:, 0], atol=1e-8)
    assert [p.shape for p in model.predict(runs[:2])] == [(800,), (800,)]


def test_ssi_with_output_noise_agrees_with_nfoursid(rng):
    nfoursid = pytest.importorskip("nfoursid.nfoursid")
    import pandas as pd

    u = rng.normal(size=(1500, 2))
    y = simulate(u, steady=False) + 0.05 * rng.normal(size=(1500, 1))
    ours = SSI(order=2, n_block_rows=10, center=False).fit(u, y)
    frame = pd.DataFrame(np.hstack([u, y]), columns=["u0", "u1", "y"])
    ref = nfoursid.NFourSID(frame, output_columns=["y"], input_columns=["u0", "u1"], num_block_rows=10)
    ref.subspace_identification()
    ref_model, _ = ref.system_identification(rank=2)
    # the two estimates differ by 1.6e-4 here (different final least-squares steps; 0.4-2.5e-4 over the
    # noise seeds 0-9), both within 7e-4 of the truth
    np.testing.assert_allclose(sorted_eig(ours.A_), sorted_eig(ref_model.a), atol=3e-4)
    np.testing.assert_allclose(sorted_eig(ours.A_), sorted_eig(A_TRUE), atol=3e-3)


def test_ssi_continuous_model_matches_the_sampled_one(rng):
    ac = np.array([[0.0, 1.0], [-25.0, -4.0]])  # ωn = 5 rad/s, ζ = 0.4
    bc, cc = np.array([[0.0], [25.0]]), np.array([[1.0, 0.0]])
    dt = 0.01
    ad, bd, *_ = scipy.signal.cont2discrete((ac, bc, cc, np.zeros((1, 1))), dt)
    u = rng.normal(size=(3000, 1))
    model = SSI(dt=dt).fit(u, simulate(u, ad, bd, cc, np.zeros((1, 1))))
    a_cont, b_cont = model.to_continuous()
    np.testing.assert_allclose(sorted_eig(a_cont), sorted_eig(ac), atol=1e-6)
    # DC gain is invariant to the state basis: C (−Ac)⁻¹ Bc = 1
    assert (model.C_ @ np.linalg.solve(-a_cont, b_cont))[0, 0] == pytest.approx(1.0, abs=1e-6)


def test_ssi_refuses_short_runs_and_bad_orders(rng):
    with pytest.raises(QuadfddError, match="shorter than"):
        SSI(n_block_rows=10).fit(rng.normal(size=(15, 1)), rng.normal(size=15))
    with pytest.raises(QuadfddError, match="needs at least"):
        SSI(n_block_rows=10).fit(rng.normal(size=(40, 1)), rng.normal(size=40))
    with pytest.raises(QuadfddError, match="n_block_rows >= 13"):
        SSI(order=12, n_block_rows=5).fit(rng.normal(size=(300, 1)), rng.normal(size=300))
    with pytest.raises(QuadfddError, match="both as arrays"):
        SSI().fit([rng.normal(size=(300, 1))], rng.normal(size=300))
    model = SSI(order=2).fit(rng.normal(size=(300, 2)), simulate(rng.normal(size=(300, 2))))
    with pytest.raises(QuadfddError, match="initial_state"):
        model.predict(rng.normal(size=(10, 2)), initial_state=[1.0])


# -- the common interface ------------------------------------------------------------------------

def _fitted(name, rng):
    x = rng.uniform(-1, 1, size=(400, 2))
    y = x[:, 0] * x[:, 1] + x[:, 0]
    if name == "TSE":
        return TSE(function=lambda z: z[:, 0] * z[:, 1] + z[:, 0]).fit(x, y), x
    if name == "SSI":
        return SSI(order=2).fit(x, simulate(x)[:, 0]), x
    return LINEARIZERS[name](), x


@pytest.mark.parametrize("name", list(LINEARIZERS))
def test_round_trip_through_plain_data(name, rng):
    model, x = _fitted(name, rng)
    if not hasattr(model, "n_features_in_"):
        model.fit(x, x[:, 0] * x[:, 1] + x[:, 0])
    params, arrays = model.to_bundle()
    json.dumps(params)  # JSON-able
    assert all(isinstance(v, np.ndarray) and v.dtype != object for v in arrays.values())
    rebuilt = linearizer_from_bundle(json.loads(json.dumps(params)), arrays)
    assert type(rebuilt) is type(model)
    np.testing.assert_allclose(rebuilt.predict(x), model.predict(x), atol=1e-12)


@pytest.mark.parametrize("name", list(LINEARIZERS))
def test_unfitted_use_raises_not_fitted(name):
    model = LINEARIZERS[name]()
    with pytest.raises(NotFittedError, match="not fitted"):
        model.predict(np.zeros((3, 2)))
    with pytest.raises(NotFittedError):
        model.to_bundle()


@pytest.mark.parametrize("name", list(LINEARIZERS))
def test_bad_arrays_give_clear_errors(name, rng):
    model, x = _fitted(name, rng)
    fit = model.fit
    with pytest.raises(QuadfddError, match="NaN"):
        fit(np.where(x > 0.9, np.nan, x), x[:, 0])
    with pytest.raises(QuadfddError, match="2-D"):
        fit(x[:, 0], x[:, 0])
    with pytest.raises(QuadfddError, match="sample"):
        fit(x, x[:-1, 0])
    model.fit(x, x[:, 0] * x[:, 1] + x[:, 0]) if name != "SSI" else model.fit(x, simulate(x)[:, 0])
    with pytest.raises(QuadfddError, match="column"):
        model.predict(np.zeros((5, 3)))


def test_registry_and_dispatch():
    assert list(LINEARIZERS) == ["LLSF", "TSE", "TSFI", "SSI"]
    assert [cls.dynamic for cls in LINEARIZERS.values()] == [False, False, False, True]
    with pytest.raises(QuadfddError, match="unknown linearization method"):
        linearizer_from_bundle({"method": "PCA"}, {})
    params, arrays = LLSF().fit(np.arange(20.0).reshape(10, 2) ** 2, np.arange(10.0)).to_bundle()
    with pytest.raises(QuadfddError, match="not a TSFI"):
        TSFI.from_bundle(params, arrays)


def test_constructors_store_arguments_without_validating():
    assert TSFI(n_mfs="many").n_mfs == "many"
    assert SSI(order=-3).order == -3
    assert repr(LLSF(fit_intercept=False)) == "LLSF(fit_intercept=False)"
