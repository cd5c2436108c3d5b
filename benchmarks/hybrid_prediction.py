"""The README's hybrid-versus-prior prediction table, over many seeds, with 95 % intervals.

    PYTHONPATH=src python benchmarks/hybrid_prediction.py [--seeds 10] [--readme README.md]

Per seed: fit `HybridModel` on 15 healthy runs (its default: the paper's terms, the motor-lag terms
where their held-out test keeps them, the residual term where its held-out test keeps it), and with
the paper's terms alone; then on 15 held-out healthy runs of another seed compare

- the one-step angular accelerations with the full model's on the simulator's true state (an
  independent reference: `plant.dynamics`, the disturbance left out);
- 1 s free runs from the true state, against the true angles, and against the exact plant's response
  to the same voltages without the torque disturbance (what a model can be asked to predict).

What limits the free run is measured by two oracles that know the plant exactly (`full_dynamics`
from the true state with the true rotor speeds and applied voltages) but not the future disturbance:
one without it, one with its value over the step before the window's start decaying at its correlation
time (the best forecast of an Ornstein–Uhlenbeck torque from what is known at the start). The disturbance is recovered from the true state (one RK4 step without it,
the difference over the inertia); the oracle with the whole recovered disturbance reproduces the true
angles to < 1e-5 °, which checks the recovery. Prints the mean over seeds and the t-interval.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from quadfdd.core import schema  # noqa: E402

TRUE_STATE = schema.true_of(schema.ANGLES + schema.EULER_RATES + schema.rotor_speeds())
LAG = "aero_lag_"
ROWS = ("prior", "hybrid: the paper's terms", "hybrid: + motor-lag terms", "hybrid (default): + lag terms + residual term",
        "oracle: exact plant, no disturbance", "oracle: exact plant, disturbance forecast from the start")


def true_accelerations(frame, params):
    from quadfdd.plant.dynamics import RotorState, full_dynamics

    x = frame[TRUE_STATE].to_numpy()
    v = frame[schema.true_of(schema.voltages(params.n_motors))].to_numpy()
    return full_dynamics(params, x, v, RotorState.healthy(params, len(x)))[:, 3:6]


def recovered_disturbance(frame, params, dt):
    """The torque disturbance (yaw, pitch, roll), N·m, held over each step, from the true state: what one
    RK4 step of the full model without it leaves of the next step's rates, times the inertia."""
    from quadfdd.plant.dynamics import RotorState, full_dynamics
    from quadfdd.plant.simulate import rk4_step

    x = frame[TRUE_STATE].to_numpy()
    v = frame[schema.true_of(schema.voltages(params.n_motors))].to_numpy()
    nxt = rk4_step(lambda z: full_dynamics(params, z, v, RotorState.healthy(params, len(x))), x, dt)
    jxx, jyy, jzz = params.airframe.inertia
    runs = frame[schema.RUN].to_numpy()
    d = np.full((len(x), 3), np.nan)
    same = np.flatnonzero(runs[1:] == runs[:-1])
    d[same] = np.array([jzz, jyy, jxx]) * (x[same + 1, 3:6] - nxt[same, 3:6]) / dt
    return d


def oracle_angles(frame, params, rows, dt, disturbance=None):
    """The exact plant's angles over each window of `rows` from the true state, driven by the true applied
    voltages and `disturbance(step, start rows)` (N·m, (n_windows, 3)) or none."""
    from quadfdd.plant.dynamics import RotorState, full_dynamics
    from quadfdd.plant.simulate import rk4_step

    xs = frame[TRUE_STATE].to_numpy()
    v = frame[schema.true_of(schema.voltages(params.n_motors))].to_numpy()
    x = xs[rows[:, 0]].copy()
    rotors = RotorState.healthy(params, len(x))
    out = np.empty(rows.shape + (3,))
    out[:, 0] = x[:, :3]
    for k in range(rows.shape[1] - 1):
        d = None if disturbance is None else disturbance(k, rows)
        x = rk4_step(lambda z: full_dynamics(params, z, v[rows[:, k]], rotors, d), x, dt)
        out[:, k + 1] = x[:, :3]
    return out


def one_seed(seed: int, sweep: int, disturbance_tau: float = 0.05) -> dict:
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.vehicle.params import HoverParams

    params = HoverParams()
    train = make_dataset(15, [], 0, samples=1541, seed=1000 + seed, log_rate=500)
    test = make_dataset(15, [], 0, samples=1541, seed=2000 + seed, log_rate=500)
    dt = float(test[schema.TIME].iloc[1] - test[schema.TIME].iloc[0])
    truth = true_accelerations(test, params)
    model = HybridModel(sweep=sweep).fit(train)
    paper = HybridModel(sweep=sweep, lag_terms=False).fit(train)
    rms = lambda a, axis=0: np.sqrt(np.mean(np.asarray(a) ** 2, axis=axis))  # noqa: E731
    runs = {"prior": (paper.predict_accelerations(test, prior_only=True),
                      paper.simulate_free(test, 1.0, prior_only=True, start="true")),
            ROWS[1]: (paper.predict_accelerations(test), paper.simulate_free(test, 1.0, start="true", disturbance=False)),
            ROWS[2]: (model.predict_accelerations(test), model.simulate_free(test, 1.0, start="true", disturbance=False)),
            ROWS[3]: (model.predict_accelerations(test), model.simulate_free(test, 1.0, start="true", disturbance=True))}
    rows = runs["prior"][1].rows
    true_angles = test[schema.true_of(schema.ANGLES)].to_numpy()[rows]
    d = recovered_disturbance(test, params, dt)
    # what is known at a window's start: the disturbance over the step before it (none at a run's start)
    run_ids = test[schema.RUN].to_numpy()
    before = np.zeros_like(d)
    before[1:] = np.where((run_ids[1:] == run_ids[:-1])[:, None], np.nan_to_num(d[:-1]), 0.0)
    phi = np.exp(-dt / disturbance_tau)
    calm = oracle_angles(test, params, rows, dt)
    oracles = {ROWS[4]: calm,
               ROWS[5]: oracle_angles(test, params, rows, dt, lambda k, r: before[r[:, 0]] * phi ** (k + 1)),
               "check": oracle_angles(test, params, rows, dt, lambda k, r: np.nan_to_num(d[r[:, k]]))}
    out = {name: (rms(acc.to_numpy() - truth), rms(fr.angles - true_angles, (0, 1)), rms(fr.angles - calm, (0, 1)))
           for name, (acc, fr) in runs.items()}
    for name in ROWS[4:]:
        out[name] = (np.zeros(3), rms(oracles[name] - true_angles, (0, 1)), rms(oracles[name] - calm, (0, 1)))
    out["check"] = float(np.rad2deg(np.max(np.abs(oracles["check"] - true_angles))))
    # the initial state: the same free runs from the measured angles and the derivative filter's rates
    out["measured start"] = [np.array(list(m.simulate_free(test, 1.0, prior_only=p, start="measured").rms_error(test)
                                           .values())) for m, p in ((paper, True), (model, False))]
    out["lag kept"] = {k: v["kept"] for k, v in model.lag_test_.items()}
    out["lag gains"] = [g for v in model.lag_test_.values() for g in v["gains"]]
    ar = model.disturbance_["true"]
    out["residual"] = (np.array(ar.phi_), np.array(ar.kept_), np.array(model.disturbance_["measured"].kept_))
    out["phi"] = phi
    return out


def interval(values):
    from scipy import stats

    v = np.asarray(values, dtype=float)
    mean = v.mean(axis=0)
    half = stats.t.ppf(0.975, len(v) - 1) * v.std(axis=0, ddof=1) / np.sqrt(len(v))
    return mean, half


def fmt(mh, d):
    return " / ".join(f"{m:.{d}f} ± {h:.{d}f}" for m, h in zip(*mh))


def table(results, n_seeds: int) -> str:
    deg = np.rad2deg
    lines = ["| model | one-step accel. RMS error, yaw / pitch / roll (rad/s²) | 1 s free run from the true state: "
             "RMS error against the true angles (°) | … against the exact plant without the disturbance (°) |",
             "|---|---|---|---|"]
    for name in ROWS:
        acc = interval([r[name][0] for r in results])
        acc_cell = "0 (the reference)" if name.startswith("oracle") else fmt(acc, 4)
        # a forecast of the disturbance is not meant to follow the disturbance-free response
        calm_cell = "—" if name in (ROWS[3], ROWS[5]) else fmt(interval([deg(r[name][2]) for r in results]), 3)
        lines.append(f"| {name} | {acc_cell} | {fmt(interval([deg(r[name][1]) for r in results]), 3)} | {calm_cell} |")
    best = ROWS[3]
    ratio = {k: interval([r["prior"][k] / r[best if k < 2 else ROWS[2]][k] for r in results]) for k in (0, 1, 2)}
    floor = {name: interval([r[best][1] / r[name][1] for r in results]) for name in ROWS[4:]}
    met = {k: [ax for ax, m in zip(schema.AXES, ratio[k][0]) if m >= 2.0] for k in (0, 1, 2)}
    oracle_ratio = interval([r["prior"][1] / r[ROWS[5]][1] for r in results])
    lines += ["", "| ratio, yaw / pitch / roll | one-step | 1 s free run, against the true angles | 1 s free run, "
              "against the exact plant without the disturbance |", "|---|---|---|---|",
              f"| prior ÷ {ROWS[3]} (last column: ÷ {ROWS[2]}) | {fmt(ratio[0], 1)} | "
              f"{fmt(ratio[1], 3)} | {fmt(ratio[2], 1)} |",
              f"| {ROWS[3]} ÷ {ROWS[4]} | | {fmt(floor[ROWS[4]], 3)} | |",
              f"| {ROWS[3]} ÷ {ROWS[5]} | | {fmt(floor[ROWS[5]], 3)} | |"]
    kept = {k: sum(r["lag kept"].get(k, False) for r in results) for k in results[0]["lag kept"]}
    gains = np.concatenate([r["lag gains"] for r in results])
    phis = np.array([r["residual"][0] for r in results])
    ar_kept = np.array([r["residual"][1] for r in results]).sum(axis=0)
    measured_kept = np.array([r["residual"][2] for r in results]).sum(axis=0)
    check = max(r["check"] for r in results)
    lines += ["", f"Mean over {n_seeds} seeds ± the half-width of its 95 % t-interval (ratios: per seed, then the "
              "same). Each seed: 15 training and 15 held-out healthy runs of 3.08 s at 500 Hz from other seeds "
              "(`benchmarks/hybrid_prediction.py`). The one-step reference is the full model on the true state "
              "without the disturbance; the free runs start from the true state, are driven by the measured "
              "voltages and run three 1 s windows per run.",
              "",
              f"- **Motor lag (not in the paper).** The default keeps each channel's lag term when it lowers that "
              f"channel's held-out one-step error on the training runs by ≥ 10 % in both folds: kept in "
              f"{', '.join(f'{k.removeprefix(LAG)} {v}/{n_seeds}' for k, v in kept.items())} seeds "
              f"(reductions {gains.min():.3f}–{gains.max():.3f}).",
              f"- **Residual term.** The simulator's 2 % torque disturbance is an Ornstein–Uhlenbeck process "
              f"(0.05 s): coloured, so its present value is a forecast. The AR(1) fitted to the hybrid model's "
              f"residual from true rates gives φ = {' / '.join(f'{x:.4f}' for x in phis.mean(axis=0))} "
              f"(yaw / pitch / roll, mean; the simulator's e^(−dt/0.05) = {results[0]['phi']:.4f}; yaw's "
              f"residual is mostly the model's own), kept by the held-out test in "
              f"{' / '.join(str(int(k)) for k in ar_kept)} of {n_seeds} seeds; from the derivative filter's rates "
              f"(quantised angles) the residual is the filter's noise and the test keeps it in "
              f"{' / '.join(str(int(k)) for k in measured_kept)} of {n_seeds}.",
              f"- **The initial state.** From the measured start (quantised angles, the derivative filter's rates) the "
              f"1 s free-run error is {fmt(interval([deg(r['measured start'][0]) for r in results]), 3)} ° for the prior "
              f"and {fmt(interval([deg(r['measured start'][1]) for r in results]), 3)} ° for the hybrid model: there "
              "the start's rate error dominates whatever the model, which is why the table starts from the true state.",
              f"- **The floor.** The oracles know the plant exactly; what they miss is the disturbance after the "
              f"window's start, which no model driven by the voltages can know (the oracle given the whole "
              f"recovered disturbance is within {check:.1e} ° of the true angles). The hybrid model's error "
              f"is {fmt(floor[ROWS[5]], 2)} times the forecasting oracle's.",
              f"- **2× the prior** (the mean ratio ≥ 2). One-step: {_axes(met[0])}. 1 s free run "
              f"against the true angles: {_axes(met[1])}" + _why_not(met[1], oracle_ratio, floor[ROWS[5]])
              + f". Against the exact plant's disturbance-free response (the model's own error): {_axes(met[2])}."]
    return "\n".join(lines)


def _axes(axes) -> str:
    return "met on every axis" if len(axes) == 3 else (f"met on {', '.join(axes)}" if axes else "met on no axis")


def _why_not(met, oracle_ratio, to_oracle) -> str:
    """Why the free run misses 2× on the other axes, from the oracle's own ratio to the prior."""
    out = []
    for k, (ax, m, h) in enumerate(zip(schema.AXES, *oracle_ratio)):
        if ax in met:
            continue
        verdict = ("so no model driven by the voltages from this start can reach 2× here" if m < 2.0 else
                   f"and the hybrid model's error is {to_oracle[0][k]:.3f} ± {to_oracle[1][k]:.3f} times that "
                   "oracle's")
        out.append(f"{ax}, where the oracle that knows the plant and forecasts the disturbance reaches prior ÷ oracle "
                   f"= {m:.3f} ± {h:.3f}, {verdict}")
    return "" if not out else "; not on " + "; ".join(out)


def main(argv=None):
    from readme_tables import replace_sections

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--sweep", type=int, default=3, help="Amplitude-frequency sweep size of the measure (3: 3 x 3).")
    ap.add_argument("--readme", type=Path, default=None)
    args = ap.parse_args(argv)
    results = []
    for seed in range(args.seeds):
        results.append(one_seed(seed, args.sweep))
        print(f"seed {seed} done", file=sys.stderr, flush=True)
    body = table(results, args.seeds)
    if args.readme:
        replace_sections(args.readme, {"hybrid": body})
    else:
        print(body)


if __name__ == "__main__":
    main()
