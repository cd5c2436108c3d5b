"""Timing of the hybrid model's method layer: the 10 × 10 nonlinearity sweep and the linearizer fits.

Run from the project root::

    PYTHONPATH=src python3 benchmarks/hybrid.py

1. A 10 × 10 amplitude-frequency sweep of one term, goal under 10 s on a 2-core machine. Until the
   plant simulator is wired in, the term is a stand-in with the hover's structure and cost: a
   PD-controlled double integrator (J θ̈ = actuator torque) with a first-order actuator lag, at
   500 Hz, output the bilinear term θ̇ · (Ω0 + ΔΩ), a rate times a rotor-speed-like state. The
   simulator steps all experiments of the sweep at once (vectorised over rows); the reference is
   the same simulation run one experiment at a time, and the ratio is printed.
2. Fit times of the four linearizers on data of the hybrid model's size (15 runs × 2 s at
   500 Hz), and SSI against nfoursid on the largest set nfoursid handles comfortably.

3. The real hover terms: the 10 × 10 closed-loop sweep of `HybridModel` (all six terms read off one
   vectorised simulation of the LQR loop at 500 Hz, `quadfdd.model.hybrid.sweep`), against the same sweep
   one experiment at a time; and the fit of the whole hybrid model on the reproduce experiment's
   training set (15 healthy runs × 1541 samples at 500 Hz), with and without its sweep.
"""

from __future__ import annotations

import time

import numpy as np

from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.linearizers import LLSF, SSI, TSE, TSFI
from quadfdd.model.hybrid.nonlinearity import nonlinearity_measure
from quadfdd.model.hybrid.sweep import Sweep, measure_terms
from quadfdd.model.hybrid.terms import hover_terms
from quadfdd.plant.experiment import make_dataset
from quadfdd.vehicle.params import HoverParams

DT = 0.002                  # 500 Hz, the stand's control rate
J, KP, KD = 0.0552, 0.9, 0.25  # roll inertia (kg m²), PD gains (N m / rad, N m s / rad)
TAU_M, OMEGA0 = 0.05, 700.0    # actuator lag (s), base rotor speed (rad/s)
AMPLITUDES = np.deg2rad(np.linspace(0.5, 10.0, 10))   # reference amplitudes (rad)
FREQUENCIES = np.logspace(np.log10(0.5), np.log10(20.0), 10)  # rad/s


def closed_loop_term(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """θ̇ · (Ω0 + ΔΩ) for reference rows r (n_signals, n_t), stepped explicitly like a simulator."""
    n = r.shape[0]
    theta, rate, torque = np.zeros(n), np.zeros(n), np.zeros(n)
    out = np.empty_like(r)
    a_m = np.exp(-DT / TAU_M)
    for k in range(r.shape[1]):
        out[:, k] = rate * (OMEGA0 + 2000.0 * torque)
        command = KP * (r[:, k] - theta) - KD * rate
        torque = a_m * torque + (1.0 - a_m) * command
        rate = rate + DT * torque / J
        theta = theta + DT * rate
    return out


#: the headline times, for the closing summary line (`benchmarks/readme_benchmarks.py` reads it)
FOUND: dict = {}


def time_sweep() -> None:
    t0 = time.perf_counter()
    res = nonlinearity_measure(closed_loop_term, AMPLITUDES, FREQUENCIES, dt=DT, n_periods=4,
                               n_transient_periods=6)
    vectorised = FOUND["stand_in"] = time.perf_counter() - t0
    print(f"10x10 sweep (vectorised): {vectorised:.2f} s  (goal < 10 s); degree {res.sup:.3f} "
          f"at A = {np.rad2deg(res.argmax[0]):.1f} deg, w = {res.argmax[1]:.2f} rad/s")

    # reference: one experiment per call, each only as long as its own frequency needs (5 s of
    # transient, about 4 settling times), timed on one row of the grid (10 cells) and scaled to 100
    t0 = time.perf_counter()
    for a in AMPLITUDES[:1]:
        for w in FREQUENCIES:
            nonlinearity_measure(closed_loop_term, [a], [w], dt=DT, n_periods=4, n_transient_periods=0,
                                 transient_time=5.0)
    one_at_a_time = (time.perf_counter() - t0) * len(AMPLITUDES)
    print(f"  one experiment per call (10 cells timed, x10): {one_at_a_time:.1f} s; "
          f"vectorised / one-at-a-time = {vectorised / one_at_a_time:.3f}")


def time_fits(rng: np.random.Generator) -> None:
    n_runs, n_t = 15, 1000
    # static terms: (rate, rate) products and (rate, 4 voltages) -> the TSE / TSFI inputs
    rates = rng.normal(scale=0.05, size=(n_runs * n_t, 2))
    volts = 3.5 + rng.normal(scale=0.3, size=(n_runs * n_t, 4))
    gyro = -0.0548 * rates[:, 0] * rates[:, 1]
    x_rotor = np.column_stack([rates[:, 0], volts])
    rotor = 1.91e-6 * rates[:, 0] * (200 * (volts[:, 0] + volts[:, 2] - volts[:, 1] - volts[:, 3]))

    def clock(label, fn, repeat=3):
        best = min(_elapsed(fn) for _ in range(repeat))
        print(f"  {label:<44s} {best * 1e3:8.1f} ms")

    print(f"linearizer fits on {n_runs} runs x {n_t} samples:")
    clock("LLSF  (5 inputs)", lambda: LLSF().fit(x_rotor, rotor))
    clock("TSE   (2 inputs, numerical Jacobian)",
          lambda: TSE(function=lambda z: -0.0548 * z[:, 0] * z[:, 1], operating_point=[0, 0]).fit(rates, gyro))
    clock("TSFI  (5 inputs, 2 sets each: 32 rules)", lambda: TSFI().fit(x_rotor, rotor))
    clock("TSFI  (partition rate and V1: 2 x 3 sets)",
          lambda: TSFI(n_mfs=[2, 3], partition=[0, 1]).fit(x_rotor, rotor))

    runs_u = [3.5 + rng.normal(scale=0.3, size=(n_t, 4)) for _ in range(n_runs)]
    a_m = np.exp(-DT / TAU_M)
    runs_y = []
    for u in runs_u:
        s = u @ [1.0, -1.0, 1.0, -1.0]
        omega = np.zeros(n_t)
        for k in range(1, n_t):
            omega[k] = a_m * omega[k - 1] + (1 - a_m) * 200.0 * s[k - 1]
        runs_y.append(1.91e-6 * np.gradient(omega, DT))
    clock("SSI   (4 inputs, 15 runs, 10 block rows)", lambda: SSI(dt=DT).fit(runs_u, runs_y), repeat=1)

    try:
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
    except ImportError:
        print("  (nfoursid not installed: reference timing skipped)")
        return
    u, y = runs_u[0], runs_y[0][:, None]
    u3, y3 = np.vstack(runs_u[:3]), np.vstack([r[:, None] for r in runs_y[:3]])

    def nfoursid_fit(u, y):
        frame = pd.DataFrame(np.hstack([u, y]), columns=["u1", "u2", "u3", "u4", "y"])
        ref = NFourSID(frame, output_columns=["y"], input_columns=["u1", "u2", "u3", "u4"], num_block_rows=10)
        ref.subspace_identification()
        ref.system_identification(rank=1)

    for label, (uu, yy) in {"1 run (1000 samples)": (u, y), "3 runs (3000 samples)": (u3, y3)}.items():
        ours = min(_elapsed(lambda: SSI(order=1, dt=DT).fit(uu, yy)) for _ in range(3))
        ref = min(_elapsed(lambda: nfoursid_fit(uu, yy)) for _ in range(3))
        print(f"  SSI vs nfoursid, {label}: {ours * 1e3:.0f} ms vs {ref * 1e3:.0f} ms, ratio {ours / ref:.2f}")


def time_hover_sweep() -> None:
    params, terms, sweep = HoverParams(), hover_terms(), Sweep.grid(10)
    t0 = time.perf_counter()
    res = measure_terms(params, terms, sweep)
    vectorised = FOUND["hover"] = time.perf_counter() - t0
    degrees = ", ".join(f"{k} {r.sup:.3f}" for k, r in res.items())
    print(f"hover terms, 10x10 closed-loop sweep (one simulation for all 6 terms): {vectorised:.2f} s "
          f"(goal < 10 s)\n  degrees: {degrees}")
    # reference: one experiment per call (all six terms still read off it), 5 cells timed, x20
    cells = [(a, w) for a in sweep.amplitudes[:1] for w in sweep.frequencies[::2]]
    t0 = time.perf_counter()
    for a, w in cells:
        measure_terms(params, terms, Sweep((a,), (w,)))
    one_at_a_time = (time.perf_counter() - t0) * 100 / len(cells)
    print(f"  one experiment per call ({len(cells)} cells timed, scaled to 100): {one_at_a_time:.1f} s; "
          f"vectorised / one-at-a-time = {vectorised / one_at_a_time:.3f}")


def time_model_fit() -> None:
    train = make_dataset(15, [], 0, samples=1541, seed=0, log_rate=500.0)
    methods = {t.name: t.paper_method for t in hover_terms()}
    for label, kwargs in {"10x10 sweep + selector + fits": {"sweep": 10},
                          "3x3 sweep from 2 rad/s (table3)": {"sweep": Sweep.grid(3, low_frequency=2.0)},
                          "fits only (methods given, no sweep)": {"sweep": None, "methods": methods},
                          "fits only, with the 3 aerodynamic-lag terms": {"sweep": None, "lag_terms": True,
                                                                          "methods": {**methods, **{
                                                                              f"aero_lag_{a}": "SSI" for a in
                                                                              ("roll", "pitch", "yaw")}}}}.items():
        t0 = time.perf_counter()
        HybridModel(**kwargs).fit(train)
        FOUND[label] = time.perf_counter() - t0
        print(f"  HybridModel.fit, 15 runs x 1541 samples, {label:<44s} {FOUND[label]:6.2f} s")


def _elapsed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    time_sweep()
    time_fits(np.random.default_rng(0))
    time_hover_sweep()
    print("whole hybrid model:")
    time_model_fit()
    print(f"summary: 10 x 10 sweep of the stand-in term {FOUND['stand_in']:.1f} s, of the six hover terms "
          f"{FOUND['hover']:.1f} s (goal < 10 s: {'met' if FOUND['hover'] < 10 else 'not met'}); HybridModel.fit on "
          f"15 x 1541 samples {FOUND['10x10 sweep + selector + fits']:.1f} s with the 10 x 10 sweep, "
          f"{FOUND['3x3 sweep from 2 rad/s (table3)']:.1f} s with the report's 3 x 3, "
          f"{FOUND['fits only (methods given, no sweep)']:.1f} s for the fits alone")
