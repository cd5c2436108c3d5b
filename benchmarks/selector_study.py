"""The numbers behind the fuzzy selector's rule base (docs/model-methods.md quotes them).

Run from the project root::

    PYTHONPATH=src python3 benchmarks/selector_study.py

Stand-in terms with the structure of the hover's minor effects, until the plant simulator is
wired in (the lead's `quadfdd model` command measures the real ones):

1. What the affine degree means for a static term: for y = u + c u² driven by sinusoids, the
   affine degree equals the relative RMS error of the least-squares line (LLSF) on the same data,
   so the "low" set (full up to 0.1, zero from 0.3) reads "a line explains the term to 10-30 %".
2. Why "analytic" is an input: a product of two rates oscillating together (the body and the
   rotor gyroscopic terms at hover, where the rates and ΣΩ are zero-mean) has degree 1 whatever
   the amplitude, so the degree alone cannot give TSE to one and TSFI to the other as the paper's
   Table 3 does. The price of TSE for such a term is shown too.
3. Why "dynamic" is an input: Jr·ΣΩ̇ behind a linear first-order motor has degree 0, like any
   linear term, yet a static fit on the voltages explains little of it; SSI explains all of it.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from quadfdd.model.hybrid.linearizers import LLSF, SSI, TSE, TSFI
from quadfdd.model.hybrid.nonlinearity import nonlinearity_measure
from quadfdd.model.hybrid.selector import select_method

DT = 0.002
JR, TAU_M, K_OMEGA = 1.91e-6, 0.05, 200.0


def affine_degree_is_line_error() -> None:
    print("1. y = u + c u^2, u = sin: degree vs the error of a least-squares line (LLSF)")
    print(f"   {'c':>5} {'degree':>7} {'affine':>7} {'LLSF err':>9} {'TSFI(3) err':>11}  selected (unknown form)")
    u = np.sin(np.linspace(0, 2 * np.pi, 4000, endpoint=False))[:, None]
    for c in (0.0, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0):
        f = lambda z, c=c: z + c * z**2  # noqa: E731
        deg = nonlinearity_measure(lambda s, t: f(s), [1.0], [1.0], dt=0.01).sup
        aff = nonlinearity_measure(lambda s, t: f(s), [1.0], [1.0], dt=0.01, affine=True).sup
        y = f(u[:, 0])
        llsf = _rel_err(LLSF().fit(u, y).predict(u), y)
        tsfi = _rel_err(TSFI(n_mfs=3).fit(u, y).predict(u), y)
        try:
            method = select_method(aff).method
        except Exception as exc:  # a tie on a set boundary is refused, say so
            method = f"refused ({str(exc)[:40]}...)"
        print(f"   {c:5.1f} {deg:7.4f} {aff:7.4f} {llsf:9.4f} {tsfi:11.4f}  {method}")


def products_need_the_analytic_input(rng) -> None:
    print("2. products of zero-mean rates (gyroscopic terms at hover)")
    for amp in (0.01, 0.1, 1.0):
        deg = nonlinearity_measure(lambda s, t: -0.0548 * s * (0.8 * s), [amp], [1.0, 5.0], dt=0.01).sup
        print(f"   rates of amplitude {amp:5.2f} rad/s, in phase: degree {deg:.4f}")
    deg_q = nonlinearity_measure(lambda s, t: s * np.cos(2 * np.pi * t), [0.1], [2 * np.pi], dt=0.001).sup
    print(f"   rates in quadrature: degree {deg_q:.4f}")
    print(f"   -> body term (known form):   {select_method(1.0, analytic=True).method}"
          f";  rotor term (learned): {select_method(1.0, analytic=False).method}")
    # cost of TSE for the body term around hover: the tangent at zero rates is zero
    rates = 0.05 * rng.standard_normal((3000, 2))
    tau_b = -0.0548 * rates[:, 0] * rates[:, 1]
    tse = TSE(function=lambda z: -0.0548 * z[:, 0] * z[:, 1], operating_point=[0.0, 0.0]).fit(rates, tau_b)
    tsfi = TSFI().fit(rates, tau_b)
    print(f"   body term on hover data (rates ~ 0.05 rad/s): TSE rel. error {tse.approximation_error_:.3f} "
          f"(coefficients {tse.coef_.ravel()}), TSFI rel. error {_rel_err(tsfi.predict(rates), tau_b):.1e}")
    print(f"   its RMS {np.sqrt(np.mean(tau_b**2)):.1e} N m against an aerodynamic torque of "
          f"Kf l 0.3 V = {0.1188 * 0.197 * 0.3:.1e} N m")


def derivative_terms_need_the_dynamic_input(rng) -> None:
    print("3. Jr * dSigmaOmega/dt behind a first-order motor (tau = 0.05 s)")
    a = np.exp(-DT / TAU_M)

    def yaw_rotor(volts):  # volts (..., n_t): signed voltage sum V1 + V3 - V2 - V4
        omega = scipy.signal.lfilter([0.0, (1 - a) * K_OMEGA], [1.0, -a], volts, axis=-1)
        return JR * np.diff(omega, axis=-1, prepend=0.0) / DT

    deg = nonlinearity_measure(lambda s, t: yaw_rotor(s), [0.1, 1.0], [1.0, 10.0, 50.0], dt=DT).sup
    print(f"   degree {deg:.2e}  (linear dynamic)")
    n_t = 20000
    for band in (5.0, 20.0, 100.0):
        b, a_f = scipy.signal.butter(2, band / (np.pi / DT))
        volts = 3.5 + scipy.signal.lfilter(b, a_f, rng.standard_normal((4, n_t)), axis=1).T
        signed = volts @ [1.0, -1.0, 1.0, -1.0]
        y = yaw_rotor(signed)
        half = n_t // 2
        llsf = LLSF().fit(volts[:half], y[:half])
        ssi = SSI(dt=DT).fit(volts[:half], y[:half])
        # SSI's small error is its start: the held-out half does not begin at rest
        print(f"   voltages band-limited to {band:5.0f} rad/s: held-out rel. error LLSF "
              f"{_rel_err(llsf.predict(volts[half:]), y[half:]):.3f}, SSI "
              f"{_rel_err(ssi.predict(volts[half:]), y[half:]):.1e} (order {ssi.order_})")
    print(f"   -> {select_method(deg, dynamic=True).method}; a degree-only rule would say "
          f"{select_method(deg).method}")


def _rel_err(pred, y) -> float:
    return float(np.sqrt(np.mean((pred - y) ** 2)) / np.std(y))


if __name__ == "__main__":
    rng = np.random.default_rng(0)
    affine_degree_is_line_error()
    products_need_the_analytic_input(rng)
    derivative_terms_need_the_dynamic_input(rng)
