"""The models against the measured Quanser rig: identification, free-run validation, closed loop.

Models, each with Table 5's parameters and with the identified ones (`measured_params`):

- ``prior``: the paper's prior model (double integrators driven by B·V, no motor);
- ``hybrid``: `HybridModel` with the paper's methods (TSE, TSFI, SSI), fitted on simulated
  square-wave runs of the simulator with the same parameters;
- ``full``: the simulator's full nonlinear model (Eq. 3 + first-order motors, and the stand's restoring
  moment with the measured parameters) replayed open loop;
- ``OE``: the identified output-error model itself (prior + motor lag, and with the stand's
  restoring stiffness and offset: ``OE+restoring``), which only the identified column has.

Free runs start at every window from the measured angles and filter rates (what an on-line
predictor has) and run on the measured voltages; errors are RMS over the windows, degrees.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.model.identify import (
    SKIP_S,
    Identification,
    identify,
    make_windows,
    predict_windows,
    prior_gains,
    sign_pattern,
)
from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import RotorState, full_dynamics
from quadfdd.plant.prior import prior_model, prior_offset
from quadfdd.plant.simulate import rk4_step, simulate
from quadfdd.rig.healthy import NOTE, RUN_S, TRAIN_SHARE, healthy_scores
from quadfdd.vehicle.motor import first_order_lag
from quadfdd.vehicle.params import HoverParams, paper_params

HORIZONS = (0.1, 0.5, 2.0)
PAPER_METHODS = {"body_roll": "TSE", "body_pitch": "TSE", "body_yaw": "TSE", "rotor_roll": "TSFI",
                 "rotor_pitch": "TSFI", "rotor_yaw": "SSI"}


def square_reference(frame: pd.DataFrame):
    """The measured reference as ``reference(t)`` for `simulate` (held between samples)."""
    t = frame[schema.TIME].to_numpy()
    ref = frame[schema.REFS].to_numpy()

    def reference(time):
        return ref[min(int(np.searchsorted(t, time + 1e-9, side="right")) - 1, len(t) - 1)]

    return reference


def measured_params(ide: Identification, frame: pd.DataFrame, base: HoverParams | None = None) -> HoverParams:
    """Table 5 with the identified gains and τ_m, the restoring stiffness and offset when `ide` has
    them (the rig-matched plant), and the record's mean voltage as the base voltage."""
    volts = frame[schema.voltages()].to_numpy()
    return ide.to_params(base or paper_params()).with_(v_base=float(np.mean(volts)))


# -- free runs over common windows ----------------------------------------------------------------


def prior_free_run(frame, horizon_s, params: HoverParams):
    """The prior model of `params` (with the stand's restoring terms when it has them): no motor lag."""
    w, runs = make_windows(frame, horizon_s)
    a, _, _ = prior_model(params)
    return w, predict_windows(w, runs, prior_gains(params), 0.0, sign_pattern(params), np.diag(a[3:, :3]),
                              prior_offset(params)[3:])


def oe_free_run(frame, horizon_s, ide: Identification):
    """The identified output-error model (with its restoring terms when it has them)."""
    w, runs = make_windows(frame, horizon_s)
    k = [ide[n] for n in ("k_psi", "k_theta", "k_phi")] if ide.restoring else None
    c = [ide[n] for n in ("c_psi", "c_theta", "c_phi")] if ide.restoring else None
    return w, predict_windows(w, runs, ide.gains, ide["tau_m"], ide.signs, k, c)


def full_free_run(frame, horizon_s, params: HoverParams):
    """The simulator's full model open loop from each window start; rotors at the motor-lag state."""
    w, runs = make_windows(frame, horizon_s)
    n_w, n_s1, _ = w.angles.shape
    omega0 = np.empty((n_w, params.n_motors))
    for v, starts, first in runs:
        vl = first_order_lag(v, w.dt, params.tau_m)[0]
        omega0[first:first + len(starts)] = params.k_omega * vl[starts]
    x = np.concatenate([w.angles[:, 0], w.rates0, omega0], axis=1)
    rotors = RotorState.healthy(params, n_w)
    out = np.empty_like(w.angles)
    out[:, 0] = w.angles[:, 0]
    for j in range(n_s1 - 1):
        v = np.clip(w.volts[:, j], params.v_min, params.v_max)
        x = rk4_step(lambda z, v=v: full_dynamics(params, z, v, rotors), x, w.dt)
        out[:, j + 1] = x[:, :3]
    return w, out


def fit_hybrid(params: HoverParams, frame: pd.DataFrame, seed: int = 0):
    """A `HybridModel` with the paper's methods, trained on simulated runs of the measured references."""
    from quadfdd.model.hybrid.hybrid_model import HybridModel

    sim = simulate(1, samples=min(len(frame), 5001), params=params, log_rate=1 / 0.002,
                   reference=square_reference(frame), seed=seed)
    return HybridModel(params=params, methods=PAPER_METHODS, sweep=None, lag_terms=False,
                       residual_term=False).fit(sim.to_frame())


def hybrid_free_run(frame, horizon_s, model):
    """`HybridModel.simulate_free` on the windows `make_windows` keeps."""
    fr = model.simulate_free(frame, horizon_s)
    w, _ = make_windows(frame, horizon_s)
    keep = fr.rows[:, 0] * w.dt >= SKIP_S - 1e-9
    return w, fr.angles[keep]


def rms_deg(w, pred) -> dict:
    """RMS (deg) of predicted minus measured angles over all windows and steps after the start."""
    err = (pred - w.angles)[:, 1:]
    return {a: float(np.rad2deg(np.sqrt(np.mean(err[..., k] ** 2)))) for k, a in enumerate(schema.ANGLES)}


# -- the study ------------------------------------------------------------------------------------


def run_study(frame: pd.DataFrame, horizons=HORIZONS, id_horizon_s: float = 0.5, seed: int = 0,
              progress=None) -> dict:
    """Identify, validate and simulate the closed loop on one measured record.

    Returns
    -------
    dict
        ``identification`` (prior structure), ``identification_restoring``, ``params`` (Table 5 and
        measured, as dicts), ``free_run`` (rows: model, params, horizon_s, psi, theta, phi in deg),
        ``closed_loop`` (rows), and the arrays the charts need under ``series``.
    """
    say = progress or (lambda msg: None)
    say("identifying (prior structure + motor lag)")
    ide = identify(frame, horizon_s=id_horizon_s)
    say("identifying (with restoring stiffness and offset)")
    ide_r = identify(frame, horizon_s=id_horizon_s, restoring=True)
    sets = {"table5": paper_params(), "measured": measured_params(ide_r, frame)}
    say("fitting the hybrid models on simulated runs")
    hybrids = {k: fit_hybrid(p, frame, seed) for k, p in sets.items()}
    rows, series = [], {}
    for h in horizons:
        say(f"free runs over {h} s")
        runs = {}
        for key, p in sets.items():
            runs[("prior", key)] = prior_free_run(frame, h, p)
            runs[("hybrid", key)] = hybrid_free_run(frame, h, hybrids[key])
            runs[("full", key)] = full_free_run(frame, h, p)
        runs[("OE", "measured")] = oe_free_run(frame, h, ide)
        runs[("OE+restoring", "measured")] = oe_free_run(frame, h, ide_r)
        for (model, key), (w, pred) in runs.items():
            rows.append({"model": model, "params": key, "horizon_s": h, **rms_deg(w, pred)})
        series[h] = {f"{m} ({k})": pred for (m, k), (_, pred) in runs.items()}
        series[h]["_windows"] = runs[("prior", "table5")][0]
        _, run_windows = make_windows(frame, h)
        series[h]["_t0"] = np.concatenate([np.asarray(st) * series[h]["_windows"].dt for _, st, _ in run_windows])
    say("closed loop against the measurement")
    closed, loops = [], {}
    ref = square_reference(frame)
    meas = frame[schema.ANGLES].to_numpy()
    for key, p in sets.items():
        sim = simulate(1, samples=len(frame), params=p, log_rate=1 / 0.002, reference=ref, seed=seed)
        ang = sim.angles[0]
        loops[key] = ang
        err = np.rad2deg(ang - meas)
        closed.append({"params": key, **{a: float(np.sqrt(np.mean(err[:, k] ** 2))) for k, a in enumerate(schema.ANGLES)},
                       "max_real_pole": loop_pole(p)})
    say("the monitors on the healthy record (fitted on its first part)")
    healthy = healthy_scores(frame, sets["measured"])
    return {"identification": ide, "identification_restoring": ide_r, "params": sets, "free_run": rows,
            "closed_loop": closed, "healthy": healthy, "series": {"free_run": series, "closed_loop": loops}}


def loop_pole(params: HoverParams) -> float:
    """The largest real part (1/s) of the poles of the project's LQR loop designed and closed on the prior
    model of `params` (its restoring stiffness included): negative when the loop is stable."""
    return float(np.max(LQRController().poles(params).real))


def rig_match(study: dict, horizon_s: float = 2.0, goal_deg: float = 2.0) -> dict:
    """How far the full model with the measured parameters is from the rig over a `horizon_s` free run."""
    row = next((r for r in study["free_run"] if (r["model"], r["params"], r["horizon_s"]) == ("full", "measured",
                                                                                             horizon_s)), None)
    if row is None:
        return {}
    errors = {a: row[a] for a in schema.ANGLES}
    return {"model": "full", "params": "measured", "horizon_s": horizon_s, "rms_deg": errors, "goal_deg": goal_deg,
            "within_goal": bool(max(errors.values()) <= goal_deg)}


def verdicts(study: dict) -> list[dict]:
    """Per horizon and angle: is the identified model's free-run error below Table 5's (same model kind)?"""
    rows = study["free_run"]
    pick = {(r["model"], r["params"], r["horizon_s"]): r for r in rows}
    out = []
    for model in ("prior", "hybrid", "full"):
        for h in sorted({r["horizon_s"] for r in rows}):
            a, b = pick[(model, "table5", h)], pick[(model, "measured", h)]
            out.append({"model": model, "horizon_s": h,
                        **{ang: bool(b[ang] < a[ang]) for ang in schema.ANGLES}})
    return out


def notes(study: dict) -> list[str]:
    """Plain statements of where the identified parameters do not beat Table 5, and why that can be."""
    out = []
    for v in verdicts(study):
        worse = [a for a in schema.ANGLES if not v[a]]
        if worse:
            pick = {(r["model"], r["params"], r["horizon_s"]): r for r in study["free_run"]}
            a5, am = pick[(v["model"], "table5", v["horizon_s"])], pick[(v["model"], "measured", v["horizon_s"])]
            out.append(f"{v['model']} model, {v['horizon_s']} s: the identified parameters are not better on "
                       + ", ".join(f"{a} ({am[a]:.3f} vs Table 5 {a5[a]:.3f} deg)" for a in worse)
                       + ". Over short horizons the error is dominated by the derivative filter's lagging "
                         "initial rate, which no parameter changes.")
    out.append("Table 5 has no restoring moment; the rig has one (the stand's pendulum stiffness and offset, "
               "k and c per axis), which the measured parameters carry into the prior, hybrid and full models "
               "(`HoverParams.restoring_stiffness`, `restoring_offset`): without it every model drifts over 2 s.")
    out.append("The closed loop uses this project's LQR, not the rig's controller (unknown), so its error "
               "mixes the plant mismatch with the controller mismatch.")
    return out


def summarize(study: dict, extra: dict | None = None) -> dict:
    """The study as JSON-able tables (rows of dicts) and the measured preset's numbers."""
    from quadfdd.vehicle.params import params_to_dict

    def clean(rows):
        return [{k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in r.items()} for r in rows]

    table5 = paper_params()
    return {
        "identification": clean(study["identification"].rows(table5)),
        "identification_restoring": clean(study["identification_restoring"].rows(table5)),
        "identification_detail": {"prior": study["identification"].to_dict(),
                                  "restoring": study["identification_restoring"].to_dict()},
        "free_run": clean(study["free_run"]), "closed_loop": clean(study["closed_loop"]),
        "verdicts": verdicts(study), "notes": notes(study), "rig_match": rig_match(study),
        "healthy_rig": {"rows": clean(study.get("healthy", [])), "note": NOTE.format(share=TRAIN_SHARE, run_s=RUN_S)},
        "measured_params": params_to_dict(study["params"]["measured"]), **(extra or {}),
    }


def markdown(summary: dict) -> str:
    """Markdown tables of the identification and the free-run errors, for the README."""
    lines = ["| parameter | Table 5 | identified | 95 % interval | ratio |", "|---|---|---|---|---|"]
    for r in summary["identification_restoring"]:
        t5 = f"{r['table5']:.4g}" if "table5" in r else "(none)"
        ratio = f"{r['ratio']:.3g}" if "ratio" in r else ""
        lines.append(f"| {r['parameter']} | {t5} | {r['identified']:.4g} | [{r['ci95_low']:.4g}, {r['ci95_high']:.4g}] "
                     f"| {ratio} |")
    lines += ["", "| model | params | horizon (s) | ψ (deg) | θ (deg) | φ (deg) |", "|---|---|---|---|---|---|"]
    for r in summary["free_run"]:
        lines.append(f"| {r['model']} | {r['params']} | {r['horizon_s']:g} | {r['psi']:.3f} | {r['theta']:.3f} "
                     f"| {r['phi']:.3f} |")
    lines += ["", "| closed loop | ψ (deg) | θ (deg) | φ (deg) | largest real pole of the LQR loop (1/s) |",
              "|---|---|---|---|---|"]
    for r in summary["closed_loop"]:
        lines.append(f"| {r['params']} | {r['psi']:.3f} | {r['theta']:.3f} | {r['phi']:.3f} | {r['max_real_pole']:.3g} |")
    healthy = summary.get("healthy_rig", {})
    if healthy.get("rows"):
        cols = list(dict.fromkeys(k for r in healthy["rows"] for k in r))
        lines += ["", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        lines += ["| " + " | ".join("" if r.get(c) is None else str(r[c]) for c in cols) + " |" for r in healthy["rows"]]
        lines += ["", healthy["note"]]
    return "\n".join(lines)
