"""The numbers behind the fuzzy selector's rule base (docs/model-methods.md quotes them), and the
selector's choice on the hover's own terms against every alternative (the README's selector table).

Run from the project root::

    PYTHONPATH=src python3 benchmarks/selector_study.py
    PYTHONPATH=src python3 benchmarks/selector_study.py --hover [--seeds 10] [--readme README.md]

Without ``--hover``, stand-in terms with the structure of the hover's minor effects:

1. What the affine degree means for a static term: for y = u + c u² driven by sinusoids, the
   affine degree equals the relative RMS error of the least-squares line (LLSF) on the same data,
   so the "low" set (full up to 0.1, zero from 0.3) reads "a line explains the term to 10-30 %".
2. Why "analytic" is an input: a product of two rates oscillating together (the body and the
   rotor gyroscopic terms at hover, where the rates and ΣΩ are zero-mean) has degree 1 whatever
   the amplitude, so the degree alone cannot give TSE to one and TSFI to the other as the paper's
   Table 3 does. The price of TSE for such a term is shown too.
3. Why "dynamic" is an input: Jr·ΣΩ̇ behind a linear first-order motor has degree 0, like any
   linear term, yet a static fit on the voltages explains little of it; SSI explains all of it.

With ``--hover``: per seed, `HybridModel` (its default: the measure, the characteristics and the
selector, a 3 x 3 sweep) is fitted on 15 healthy runs and records the method chosen for each term;
then every linearizer (LLSF, TSE where the term's closed form is a function of its regressors, TSFI,
SSI) is fitted to each term on the same runs, as the hybrid model fits its choice
(`quadfdd.model.hybrid.term_fit`), and scored on 15 held-out runs of another seed: relative RMS
error against the term's true value from the simulator's state.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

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


METHODS = ("LLSF", "TSE", "TSFI", "SSI")


def hover_seed(seed: int, sweep: int = 3) -> dict:
    """Per term: the method the selector chose (or the fallback), each method's held-out relative error
    (None where it does not apply), and the term's held-out RMS (N·m)."""
    from quadfdd.core import schema
    from quadfdd.core.errors import QuadfddError
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.model.hybrid.term_fit import fit_linearizer, make_linearizer, relative_rms, term_series, term_targets
    from quadfdd.model.hybrid.terms import RATE_COL, hover_terms, lag_terms
    from quadfdd.model.motor_fit import sampling_period
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.vehicle.params import HoverParams

    params = HoverParams()
    train = make_dataset(15, [], 0, samples=1541, seed=1000 + seed, log_rate=500)
    test = make_dataset(15, [], 0, samples=1541, seed=2000 + seed, log_rate=500)
    model = HybridModel(sweep=sweep, lag_terms=True).fit(train)
    terms = hover_terms(params.n_motors) + lag_terms(params.n_motors)
    y_train, source = term_targets(train, terms, params)
    y_test, _ = term_targets(test, terms, params)
    u0 = np.median(train[schema.voltages(params.n_motors)].to_numpy(), axis=0)
    rates0 = {r: float(train[r].mean()) for r in RATE_COL}
    dt = sampling_period(train)
    out = {}
    for term in terms:
        errors = {}
        for method in METHODS:
            try:
                lin = make_linearizer(method, term, params, u0, dt, model.tsfi_sets, model.ssi_block_rows, rates0)
            except QuadfddError:
                errors[method] = None  # TSE without the closed form in its regressors
                continue
            fit_linearizer(lin, train, term, y_train[term.name], source)
            pred = term_series(lin, test, test[list(term.regressors)].to_numpy())
            errors[method] = relative_rms(pred - y_test[term.name], y_test[term.name])
        sel = model.selection_[term.name]
        out[term.name] = {"formula": term.formula, "paper": term.paper_method, "chosen": sel["method"],
                          "selected": sel["selected"], "errors": errors,
                          "rms": float(np.sqrt(np.mean(y_test[term.name] ** 2)))}
    return out


def hover_table(results: list[dict]) -> str:
    from scipy import stats

    def cell(values):
        v = np.asarray(values, dtype=float)
        if len(v) < 2:
            return f"{v.mean():.3g}"
        half = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / np.sqrt(len(v))
        return f"{v.mean():.3g} ± {half:.2g}"

    n = len(results)
    lines = ["| term | paper | chosen (seeds) | term RMS (N·m) | " + " | ".join(f"{m} held-out rel. error" for m in METHODS)
             + " | chosen is the best (seeds) | chosen ÷ best |", "|---|---|---|---|" + "---|" * len(METHODS) + "---|---|"]
    for name, first in results[0].items():
        rows = [r[name] for r in results]
        chosen = {}
        for r in rows:
            label = r["chosen"] + ("" if r["selected"] else " (fallback)")
            chosen[label] = chosen.get(label, 0) + 1
        rms = np.array([r["rms"] for r in rows])
        if np.all(rms == 0):
            lines.append(f"| {first['formula']} | {first['paper']} | {', '.join(f'{k} {v}/{n}' for k, v in chosen.items())}"
                         f" | 0 (identically zero: Jxx = Jyy) |" + " — |" * len(METHODS) + " — | — |")
            continue
        errs = {m: [r["errors"][m] for r in rows] for m in METHODS}
        cells = [cell(e) if all(x is not None for x in e) else "n/a (no closed form in the regressors)"
                 for e in errs.values()]
        available = [m for m in METHODS if all(x is not None for x in errs[m])]
        best_is_chosen = sum(min(available, key=lambda m: r["errors"][m]) == r["chosen"] for r in rows)
        ratio = [r["errors"][r["chosen"]] / min(r["errors"][m] for m in available) for r in rows]
        lines.append(f"| {first['formula']} | {first['paper'] or '(not in the paper)'} | "
                     f"{', '.join(f'{k} {v}/{n}' for k, v in chosen.items())} | {cell(rms)} | " + " | ".join(cells)
                     + f" | {best_is_chosen}/{n} | {cell(ratio)} |")
    lines += ["", _summary(results)]
    lines += ["", f"Mean over {n} seeds ± the half-width of its 95 % t-interval. Each seed: the selector's choice by "
              "`HybridModel` (the closed-loop measure on a 3 × 3 sweep, the measured characteristics, the Mamdani "
              "selector; '(fallback)': no rule fired) on 15 healthy runs; every method fitted on those runs as the "
              "hybrid model fits its choice, and scored on 15 held-out runs of another seed against the term's true "
              "value (relative RMS error: 1 is the error of predicting zero; `benchmarks/selector_study.py --hover`)."]
    return "\n".join(lines)


def _summary(results: list[dict]) -> str:
    """Where the choice is the best held-out method, and what the others cost, from the results."""
    n = len(results)
    live = [name for name in results[0] if any(r[name]["rms"] > 0 for r in results)]
    best, worse = [], []
    for name in live:
        rows = [r[name] for r in results]
        means = {m: np.mean([r["errors"][m] for r in rows]) for m in METHODS if all(r["errors"][m] is not None for r in rows)}
        top = min(means, key=means.get)
        chosen = max({r["chosen"] for r in rows}, key=[r["chosen"] for r in rows].count)
        if chosen == top:
            best.append(name)
        else:
            worse.append(f"{rows[0]['formula']}: {chosen} {means[chosen]:.3g} against {top} {means[top]:.3g}, for a term of "
                         f"{np.mean([r['rms'] for r in rows]):.2g} N·m RMS")
    rms = {name: np.mean([r[name]["rms"] for r in results]) for name in live}
    return (f"Over {n} seeds the method chosen (the one chosen most often) has the lowest mean held-out error of the "
            f"four for {len(best)} of the {len(live)} terms that are not identically zero" + (f"; not for {'; '.join(worse)}" if worse else "")
            + f". The terms range from {min(rms.values()):.2g} to {max(rms.values()):.2g} N·m RMS.")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hover", action="store_true", help="The selector against every method on the hover's terms.")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--readme", type=Path, default=None, help="Write the hover table into this README.")
    args = ap.parse_args(argv)
    if not args.hover:
        rng = np.random.default_rng(0)
        affine_degree_is_line_error()
        products_need_the_analytic_input(rng)
        derivative_terms_need_the_dynamic_input(rng)
        return
    results = []
    for seed in range(args.seeds):
        results.append(hover_seed(seed))
        print(f"seed {seed} done", file=sys.stderr, flush=True)
    body = hover_table(results)
    if args.readme:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from readme_tables import replace_sections

        replace_sections(args.readme, {"selector": body})
    else:
        print(body)


if __name__ == "__main__":
    main()
