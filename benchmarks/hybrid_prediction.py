"""The README's hybrid-versus-prior prediction table, over many seeds, with 95 % intervals.

    PYTHONPATH=src python benchmarks/hybrid_prediction.py [--seeds 10] [--readme README.md]

Per seed: fit `HybridModel` (the paper's terms; and with the aerodynamic-lag terms) on 15 healthy
runs, then on 15 held-out healthy runs compare (a) the predicted angular accelerations with the
full model's on the simulator's true state (an independent reference: `plant.dynamics`), and (b)
1 s free runs from the true state with the true angles. Prints mean over seeds and the t-interval
of that mean per channel (yaw / pitch / roll).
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


def true_accelerations(frame, params):
    from quadfdd.plant.dynamics import RotorState, full_dynamics

    x = frame[schema.true_of(schema.ANGLES + schema.EULER_RATES + schema.rotor_speeds(params.n_motors))].to_numpy()
    v = frame[schema.true_of(schema.voltages(params.n_motors))].to_numpy()
    return full_dynamics(params, x, v, RotorState.healthy(params, len(x)))[:, 3:6]


def one_seed(seed: int, sweep: int) -> dict:
    from quadfdd.model.hybrid.hybrid_model import HybridModel
    from quadfdd.plant.experiment import make_dataset
    from quadfdd.vehicle.params import HoverParams

    params = HoverParams()
    train = make_dataset(15, [], 0, samples=1541, seed=1000 + seed, log_rate=500)
    test = make_dataset(15, [], 0, samples=1541, seed=2000 + seed, log_rate=500)
    truth = true_accelerations(test, params)
    out = {}
    models = {"hybrid": HybridModel(sweep=sweep).fit(train), "hybrid + lag terms": HybridModel(sweep=sweep,
                                                                                                lag_terms=True).fit(train)}
    rms = lambda a: np.sqrt(np.mean(np.asarray(a) ** 2, axis=0))  # noqa: E731
    prior = models["hybrid"]
    out["prior"] = (rms(prior.predict_accelerations(test, prior_only=True).to_numpy() - truth),
                    np.array(list(prior.simulate_free(test, 1.0, prior_only=True, start="true").rms_error(test).values())))
    for name, m in models.items():
        out[name] = (rms(m.predict_accelerations(test).to_numpy() - truth),
                     np.array(list(m.simulate_free(test, 1.0, start="true").rms_error(test).values())))
    # the floor of any model driven by the voltages: the same held-out runs without the random torque
    # disturbance (the loop's voltages differ, the model is the one fitted above)
    calm = make_dataset(15, [], 0, samples=1541, seed=2000 + seed, log_rate=500, disturbance=0.0)
    lag = models["hybrid + lag terms"]
    out["prior, no disturbance"] = (rms(prior.predict_accelerations(calm, prior_only=True).to_numpy()
                                        - true_accelerations(calm, params)),
                                    np.array(list(prior.simulate_free(calm, 1.0, prior_only=True, start="true")
                                                  .rms_error(calm).values())))
    out["hybrid + lag terms, no disturbance"] = (
        rms(lag.predict_accelerations(calm).to_numpy() - true_accelerations(calm, params)),
        np.array(list(lag.simulate_free(calm, 1.0, start="true").rms_error(calm).values())))
    return out


def interval(values):
    from scipy import stats

    v = np.asarray(values)
    mean = v.mean(axis=0)
    half = stats.t.ppf(0.975, len(v) - 1) * v.std(axis=0, ddof=1) / np.sqrt(len(v))
    return mean, half


def table(results, n_seeds: int) -> str:
    lines = ["| model | accel. RMS error, yaw / pitch / roll (rad/s²) | 1 s free run from the true state, RMS (°) |",
             "|---|---|---|"]
    for name in ("prior", "hybrid", "hybrid + lag terms", "prior, no disturbance", "hybrid + lag terms, no disturbance"):
        acc = interval([r[name][0] for r in results])
        free = interval([np.rad2deg(r[name][1]) for r in results])
        fmt = lambda mh, d: " / ".join(f"{m:.{d}f} ± {h:.{d}f}" for m, h in zip(*mh))  # noqa: E731
        lines.append(f"| {name} | {fmt(acc, 4)} | {fmt(free, 3)} |")
    lines += ["", f"Mean over {n_seeds} seeds ± the half-width of its 95 % t-interval; each seed: 15 training and 15 "
              "held-out healthy runs of 3.08 s at 500 Hz (`benchmarks/hybrid_prediction.py`). 'lag terms' "
              "(not in the paper) model the motor lag the prior's thrust-proportional-to-voltage ignores. 'no "
              "disturbance': the same held-out seeds simulated without the 2 % random torque disturbance, which no "
              "model driven by the voltages can predict: the floor of the 1 s free run."]
    return "\n".join(lines)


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
