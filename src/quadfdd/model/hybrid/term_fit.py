"""Fitting one minor-effect term of the hybrid model: the training data it needs, its target values, its
measured characteristics, its linearizer and that linearizer's value along each run.

`quadfdd.model.hybrid.hybrid_model.HybridModel` composes these for every term of `quadfdd.model.hybrid.terms.hover_terms`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.data.dataset import check_columns
from quadfdd.model.hybrid.characteristics import measure_analytic, measure_dynamic
from quadfdd.model.hybrid.linearizers import LINEARIZERS, LLSF, SSI, TSE, TSFI
from quadfdd.model.hybrid.sweep import Sweep, measure_terms
from quadfdd.model.hybrid.terms import RATE_COL
from quadfdd.model.secondary import SecondaryVariables


def checked_frame(frame, n_motors: int, where: str) -> pd.DataFrame:
    """`frame` when it is a DataFrame holding finite angles, rates and voltages; else one clear error."""
    if not isinstance(frame, pd.DataFrame):
        raise QuadfddError(f"{where} must be a pandas DataFrame with the dataset columns, got {type(frame).__name__}")
    check_columns(frame, [schema.TIME] + schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors), where)
    cols = schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors)
    values = frame[cols].to_numpy(dtype=float)
    if not np.all(np.isfinite(values)):
        bad = [c for c, ok in zip(cols, np.isfinite(values).all(axis=0)) if not ok]
        raise QuadfddError(f"{where} holds NaN or infinite values in {', '.join(bad)}; drop or fill them first")
    return frame


def secondary_column(term) -> str | None:
    """The `SecondaryVariables` column holding the term's physics value (None for a lag term)."""
    kind = {"body gyroscopic": "b", "rotor gyroscopic": "r"}.get(term.effect)
    return None if kind is None else f"tau_{kind}_{term.channel}"


def term_targets(frame: pd.DataFrame, terms, params) -> tuple[dict, str]:
    """Each term's target value on every row, and where the targets come from.

    With the simulator's ``*_true`` columns: the plant's torque functions on the true state (``"true
    state"``); without them (a flight log): the physics secondary variables of the measured rates and
    rotor speeds (``"measurements"``).
    """
    m = params.n_motors
    true_cols = schema.true_of(schema.EULER_RATES + schema.rotor_speeds(m) + schema.voltages(m))
    if set(true_cols) <= set(frame.columns):
        rates = frame[schema.true_of(schema.EULER_RATES)].to_numpy()
        omega = frame[schema.true_of(schema.rotor_speeds(m))].to_numpy()
        volts = frame[schema.true_of(schema.voltages(m))].to_numpy()
        return {t.name: t.value(params, rates, omega, volts) for t in terms}, "true state"
    check_columns(frame, schema.rotor_speeds(m), "the training data (without *_true columns the rotor "
                  "terms are computed from measured rotor speeds)")
    sec = SecondaryVariables(params, residuals=()).fit(frame).transform(frame)  # the physics columns
    measured = [frame[c].to_numpy() for c in (schema.EULER_RATES, schema.rotor_speeds(m), schema.voltages(m))]
    out = {}
    for t in terms:
        col = secondary_column(t)
        if col is None:
            out[t.name] = t.value(params, *measured)
        else:
            out[t.name] = sec[col].to_numpy() if col in sec.columns else np.zeros(len(frame))
    return out, "measurements"


def characteristics(frame, term, target, params, source):
    """The measured `dynamic` and `analytic` characteristics of a term on the training data.

    Memory is measured against the noise-free regressors when the data have them (the question is
    the term's form, not the sensors'; `quadfdd.model.hybrid.characteristics`). Only measured columns
    (not the simulator's ``*_true`` ones) count as available to a closed form.
    """
    true_cols = schema.true_of(list(term.regressors))
    cols = true_cols if set(true_cols) <= set(frame.columns) else list(term.regressors)
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else None
    dyn = measure_dynamic(target, frame[cols].to_numpy(dtype=float), runs=runs)
    measured = [c for c in frame.columns if not str(c).endswith("_true")]
    ana = measure_analytic(term, measured, frame, target, params, independent=source == "true state")
    return dyn, ana


def make_linearizer(method, term, params, u0, dt, tsfi_sets, ssi_block_rows, rates0=None):
    """An unfitted linearizer of `method` for `term` (TSE at the rates `rates0`, by name, zero where not
    given, and the voltages `u0`).

    The hybrid model expands at the training data's mean rates: a product of two rates expanded at zero
    rates has a zero value and a zero Jacobian (the term would vanish identically), at the operating
    point's rates its first-order part (θ'0·ψ' + ψ'0·θ' - ψ'0·θ'0, times the inertia difference) is
    what the linear-in-form hybrid model can hold of it."""
    rates = [k for k, r in enumerate(term.regressors) if r in RATE_COL]
    if method == "LLSF":
        return LLSF()
    if method == "TSE":
        f = term.function(params)
        if f is None:
            needs = ", ".join(term.derivatives and [f"d{d}/dt" for d in term.derivatives] or term.signals)
            raise QuadfddError(f"TSE needs the closed form of {term.name} ({term.formula}) in its regressors "
                               f"({', '.join(term.regressors)}), but it needs {needs}; choose LLSF, TSFI or SSI for it")
        rates0 = rates0 or {}
        x0 = np.array([rates0.get(r, 0.0) if r in RATE_COL else u0[int(r[1:]) - 1] for r in term.regressors])
        return TSE(function=f, operating_point=x0)
    if method == "TSFI":
        return TSFI(n_mfs=tsfi_sets, partition=rates or None)
    return SSI(dt=dt, n_block_rows=ssi_block_rows)


def fit_linearizer(lin, frame, term, target, source):
    """Fit `lin` to the term's `target` on `frame`: an SSI along each run, a TSE on the true regressors
    when the targets are the true state's, the others on the measured regressors. Returns `lin`."""
    x = frame[list(term.regressors)].to_numpy()
    if isinstance(lin, SSI):
        return lin.fit(*split_runs(frame, x, target))
    if isinstance(lin, TSE) and source == "true state":
        return lin.fit(frame[schema.true_of(list(term.regressors))].to_numpy(), target)
    return lin.fit(x, target)


def term_series(lin, frame, x) -> np.ndarray:
    """A term model's value on every row; an SSI model is run along each run from its voltages."""
    if not isinstance(lin, SSI):
        return np.asarray(lin.predict(x), dtype=float).reshape(len(x))
    runs, _ = split_runs(frame, x, None)
    out = np.empty(len(x))
    # each run starts with the term's state at the operating point (the rotors at the base speed,
    # where the simulator starts them): "steady at the first voltage" would invent a rotor
    # transient at every run start (0.0064 N·m RMS over its first 0.2 s against 0.00015 after)
    for idx, pred in zip(run_positions(frame), lin.predict(runs, initial_state="zero")):
        out[idx] = np.asarray(pred).reshape(-1)
    return out


def run_positions(frame) -> list[np.ndarray]:
    """Row positions of each run of `frame`, in order of first appearance."""
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame))
    return [np.flatnonzero(runs == r) for r in pd.unique(runs)]


def split_runs(frame, x, y):
    """`x` and `y` (or None) split into one array per run of `frame`."""
    pos = run_positions(frame)
    return [x[p] for p in pos], (None if y is None else [y[p] for p in pos])


def channel_inertia(params) -> dict:
    """The moment of inertia about each channel's axis (kg·m²)."""
    jxx, jyy, jzz = params.airframe.inertia
    return {"yaw": jzz, "pitch": jyy, "roll": jxx}


def relative_rms(error, reference) -> float:
    """RMS of `error` over the RMS of `reference` (the plain RMS when the reference is zero)."""
    scale = float(np.sqrt(np.mean(reference**2)))
    rms = float(np.sqrt(np.mean(error**2)))
    return rms / scale if scale > 0 else rms


def forced_methods(methods, terms) -> dict:
    """The caller's ``{term name: method}``, checked against the terms and the linearizers."""
    methods = dict(methods or {})
    names = [t.name for t in terms]
    unknown = set(methods) - set(names)
    if unknown:
        raise QuadfddError(f"methods names unknown term(s) {sorted(unknown)}; the terms are {names}")
    bad = {k: v for k, v in methods.items() if v not in LINEARIZERS}
    if bad:
        raise QuadfddError(f"unknown method(s) {bad}; choose from {list(LINEARIZERS)}")
    return methods


def measure_degrees(sweep, terms, methods, params, controller) -> dict:
    """Each term's closed-loop nonlinearity over `sweep` (an int n: ``Sweep.grid(n)``); None skips the
    measure, allowed only when `methods` names every term."""
    todo = [t for t in terms if t.name not in methods]
    if sweep is None:
        if todo:
            raise QuadfddError(f"sweep=None skips the nonlinearity measure, so methods must name every term; "
                               f"missing: {[t.name for t in todo]}")
        return {}
    sweep = Sweep.grid(sweep) if not isinstance(sweep, Sweep) else sweep
    return measure_terms(params, terms, sweep, controller=controller)
