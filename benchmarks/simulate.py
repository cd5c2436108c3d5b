"""Simulated samples per second of `simulate` against scipy's solve_ivp on quadfdd's own model.

    PYTHONPATH=src python3 benchmarks/simulate.py [--runs 1000] [--seconds 10] [--ref-runs 3] [--repeat 3]

Times, in one process: `simulate` with the compiled closed loop (numba, the ``speed`` extra) and with
the numpy loop (vectorised over runs), and two solve_ivp references of the same closed loop
(`dynamics.full_dynamics`, the LQR, zero-order hold at 500 Hz, no noise):

- fair: ONE solve_ivp (RK45, rtol 1e-8) per run over the whole run, the controller's voltage held in the
  right-hand side for the 2 ms period that contains t (a zero-order hold a user would write);
- restarted: solve_ivp restarted at every 2 ms control step (rtol 1e-6), the loop the README's first
  "282×" figure compared against: no one would write it, so it flatters the ratio.

Prints samples (run-steps at 500 Hz) per second and each ratio with the goal (>= 5 M samples/s and
>= 100× the fair solve_ivp; `docs/performance.md` § Goals), the machine and its load. The references integrate
`--ref-runs` runs of `--ref-seconds` and are scaled per simulated second.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import RotorState, full_dynamics
from quadfdd.plant.simulate import compiled_loop, simulate
from quadfdd.vehicle.params import HoverParams

DT = 1 / 500


def ours(runs: int, seconds: float, compiled: bool, repeat: int = 1) -> float:
    """Shortest of `repeat` wall times of `simulate` (the least disturbed by other jobs)."""
    simulate(2, samples=3, seed=0, compiled=compiled)  # compile or load the kernel outside the timing
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        simulate(runs, samples=int(seconds * 50) + 1, seed=0, compiled=compiled)
        best = min(best, time.perf_counter() - t0)
    return best


def closed_loop_reference(params, ctl):
    k, ref = ctl.gain(params), ctl.reference()
    rot = RotorState.healthy(params, 1)

    def control(x):
        return np.clip(params.v_base + (ref - x[:6]) @ k.T, params.v_min, params.v_max)

    def rhs(x, v):
        return full_dynamics(params, x[None], v[None], rot)[0]

    return control, rhs


def _x0(params):
    return np.concatenate([np.zeros(6), np.full(params.n_motors, params.omega_base)])


def fair_reference(seconds: float, runs: int) -> float:
    """One solve_ivp per run; the voltage of the control period containing t held in the rhs."""
    from scipy.integrate import solve_ivp

    params, ctl = HoverParams(), LQRController()
    control, rhs = closed_loop_reference(params, ctl)
    t0 = time.perf_counter()
    for _ in range(runs):
        held = {"k": -1, "v": None, "x": _x0(params)}

        def zoh(t, x):
            k = int(t / DT + 1e-9)
            if k != held["k"]:  # a new control period: sample the state, compute and hold the voltage
                held["k"], held["v"] = k, control(x)
            return rhs(x, held["v"])

        solve_ivp(zoh, (0, seconds), held["x"], rtol=1e-8, atol=1e-9)
    return time.perf_counter() - t0


def restarted_reference(seconds: float) -> float:
    from scipy.integrate import solve_ivp

    params, ctl = HoverParams(), LQRController()
    control, rhs = closed_loop_reference(params, ctl)
    x = _x0(params)
    t0 = time.perf_counter()
    for _ in range(int(seconds / DT)):
        v = control(x)
        x = solve_ivp(lambda t, z: rhs(z, v), (0, DT), x, rtol=1e-6, atol=1e-9).y[:, -1]
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--numpy-runs", type=int, default=None, help="runs of the numpy loop (default --runs)")
    ap.add_argument("--ref-runs", type=int, default=3, help="runs the fair solve_ivp reference integrates")
    ap.add_argument("--ref-seconds", type=float, default=2.0, help="seconds per reference run")
    ap.add_argument("--repeat", type=int, default=3, help="timings of the compiled loop (the best is kept)")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start "
          f"(above {os.cpu_count()}: other jobs share the cores; the ratios are measured in this one process)")
    steps = a.seconds / DT
    rows = {}
    n_numpy = a.numpy_runs or a.runs
    loops = [("compiled", True)] if compiled_loop() is not None else []
    if not loops:
        print("numba not installed: the compiled closed loop is skipped (pip install 'quadfdd[speed]')")
    for name, flag in [*loops, ("numpy", False)]:
        runs = a.runs if flag else n_numpy
        repeat = a.repeat if flag else 1  # the numpy loop takes tens of seconds per call
        rows[(name, runs)] = runs * steps / ours(runs, a.seconds, flag, repeat)
        rows[(name, 1)] = steps / ours(1, a.seconds, flag, a.repeat)  # one run alone: the "per run" figure
    fair = a.ref_runs * a.ref_seconds / DT / fair_reference(a.ref_seconds, a.ref_runs)
    restarted = a.ref_seconds / DT / restarted_reference(a.ref_seconds)
    print(f"solve_ivp, one per run (RK45 rtol 1e-8, ZOH in the rhs): {fair:12,.0f} samples/s  <- the fair reference")
    print(f"solve_ivp restarted every 2 ms (rtol 1e-6):             {restarted:12,.0f} samples/s")
    for (name, runs), value in rows.items():
        print(f"quadfdd simulate, {name:8s} loop, {runs:5d} run(s) x {a.seconds:g} s: {value:12,.0f} samples/s  "
              f"{value / fair:7,.0f}× the fair solve_ivp (goal >= 100: {'met' if value / fair >= 100 else 'not met'}), "
              f"{value / restarted:7,.0f}× the restarted one"
              + (f"; goal >= 5,000,000 samples/s: {'met' if value >= 5e6 else 'not met'}" if runs > 1 else ""))
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    if loops:
        print(f"compiled / numpy loop: {rows[('compiled', a.runs)] / rows[('numpy', n_numpy)]:.1f}× batched, "
              f"{rows[('compiled', 1)] / rows[('numpy', 1)]:.1f}× for one run")
    best = "compiled" if loops else "numpy"
    batch, one = rows[(best, a.runs)], rows[(best, 1)]
    print(f"summary: {best} loop {batch / 1e6:.2f} M samples/s for {a.runs} runs x {a.seconds:g} s (goal >= 5 M: "
          f"{'met' if batch >= 5e6 else 'not met'})"
          + (f", {batch / rows[('numpy', n_numpy)]:.0f}x the numpy loop" if loops else "")
          + f"; against one solve_ivp per run ({fair:,.0f} samples/s) {batch / fair:,.0f}x batched (goal >= 100: "
          f"{'met' if batch / fair >= 100 else 'not met'}), {one / fair:,.0f}x one run alone")


if __name__ == "__main__":
    main()
