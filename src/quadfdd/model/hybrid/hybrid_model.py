"""The hybrid model (paper Eq. 5-6 and Table 3): the prior model plus one fitted linearizer per term.

For each term of `quadfdd.model.hybrid.terms.hover_terms` (and the motor-lag terms where their held-out
test keeps them, `quadfdd.model.hybrid.lag_test`): its nonlinearity degree is measured on the closed loop
(`quadfdd.model.hybrid.sweep`), whether it is dynamic in its regressors and whether its closed form in
measured signals is known are measured on the training data (`quadfdd.model.hybrid.characteristics`), the
Mamdani selector picks a method, and the method is fitted (`quadfdd.model.hybrid.term_fit`). When no rule
fires the selection says so and the `fallback` method is fitted. The fitted terms give the angular
accelerations ``prior + Σ term / J`` (`predict_accelerations`), free runs from measured voltages
(`simulate_free`, with the residual term of `quadfdd.model.hybrid.disturbance`), the linear-in-form model
``ẋ = A_hybrid x + B_hybrid u + c_hybrid`` at the operating point (`quadfdd.model.hybrid.linear`) and the
paper's secondary variables (`secondary_variables`).

**Targets.** With the simulator's ``*_true`` columns each term's target is its true value from the
plant's torque functions; without them (a flight log) it is computed from the measured rates and rotor
speeds as `SecondaryVariables` does. `target_source_` says which. The regressors are always the measured
columns, the ones prediction sees.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Instance, Interval, Options, ParamsMixin
from quadfdd.core.jsonutil import jsonable
from quadfdd.core.persist import Saved, nest, unnest
from quadfdd.model.hybrid.disturbance import (
    FREE_RUN_S,
    ResidualAR,
    fit_residual_term,
    one_step_residuals,
    residual_before,
)
from quadfdd.model.hybrid.freerun import FreeRun, free_run, start_columns, window_rows
from quadfdd.model.hybrid.lag_test import lag_decision, untestable_lag
from quadfdd.model.hybrid.linear import assemble, check_loaded
from quadfdd.model.hybrid.linearizers import LINEARIZERS, SSI, linearizer_from_bundle
from quadfdd.model.hybrid.selector import select_method
from quadfdd.model.hybrid.sweep import Sweep
from quadfdd.model.hybrid.term_fit import (
    channel_inertia,
    characteristics,
    checked_frame,
    fit_linearizer,
    forced_methods,
    make_linearizer,
    measure_degrees,
    relative_rms,
    secondary_column,
    term_series,
    term_targets,
)
from quadfdd.model.hybrid.terms import ACCEL_ROW, RATE_COL, hover_terms, lag_terms
from quadfdd.model.motor_fit import sampling_period
from quadfdd.model.secondary import SecondaryVariables
from quadfdd.plant.controller import LQRController
from quadfdd.plant.prior import prior_model, prior_offset
from quadfdd.vehicle.params import HoverParams, params_from_dict, params_to_dict

ACCELS = ["psi_ddot", "theta_ddot", "phi_ddot"]


class HybridModel(ParamsMixin, Saved):
    """The prior model plus one fitted linearizer per minor-effect term.

    Parameters
    ----------
    params : HoverParams, optional
        Vehicle constants; the paper's Table 5 by default.
    methods : dict of str to str, optional
        Force a method per term name (``{"rotor_yaw": "LLSF"}``); the others are selected by the
        measure and the fuzzy selector. When it names every term, no sweep is needed (sweep=None).
    sweep : int or Sweep or None
        The closed-loop amplitude-frequency grid (an int n is ``Sweep.grid(n)``); None skips the
        measure, which is allowed only when `methods` names every term.
    controller : LQRController, optional
        The loop the terms are measured in (the simulator's default).
    tsfi_sets : int
        Fuzzy sets on each rate a TSFI partitions (its consequents use all regressors).
    ssi_block_rows : int
        Block rows of the SSI Hankel matrices.
    lag_terms : bool or "auto"
        Not in the paper: also model the aerodynamic torques' lag behind the voltages (one dynamic
        term per channel, `quadfdd.model.hybrid.terms.lag_terms`), the prior model's largest error.
        ``"auto"`` (default) keeps each channel's lag term when a held-out test on the training runs
        shows the lag (`quadfdd.model.hybrid.lag_test`); with ``sweep=None`` and no method named for
        the lag terms, they are not tested and left out.
    fallback : str or None
        Method fitted to a term for which no rule of the selector fires (recorded as such in
        `selection_`). TSFI by default: local linear models are the most flexible of the four
        static-in-form methods (they represent a product of two regressors exactly), and a
        linear dynamic model (SSI) of a product of zero-mean signals explains nothing of it.
        None raises instead.
    residual_term : bool
        Not in the paper: fit the residual term of the free runs (`quadfdd.model.hybrid.disturbance`,
        `disturbance_`); False leaves it out (a user of the terms alone need not pay for it).

    Attributes
    ----------
    terms_ : tuple of Term
    selection_ : dict of str to dict
        Per term: ``nonlinearity`` (degree), ``argmax`` (A rad, ω rad/s), ``dynamic`` (the
        measurement, `DynamicMeasurement.to_dict`), ``analytic`` (`AnalyticMeasurement.to_dict`),
        ``selected`` (the selector's method, None when no rule fires or the method was forced),
        ``method`` (the method fitted), ``paper_method``, ``forced``, ``explanation`` (the fired
        rules, or why none did).
    linearizers_ : dict of str to Linearizer
    A_hybrid_ : ndarray of shape (6 + n_z, 6 + n_z)
    B_hybrid_ : ndarray of shape (6 + n_z, n_motors)
    c_hybrid_ : ndarray of shape (6 + n_z,)
        Constant of the affine form (intercepts of the term models at the operating point).
    state_names_ : list of str
        Names of the hybrid state: the six body states, then ``"<term>_z<k>"``.
    operating_point_ : dict
        ``rates`` (zero) and ``volts`` (median training voltages, V) the terms are linearized at.
    lag_test_ : dict of str to dict
        Per candidate lag term: ``gains`` (held-out reduction of its channel's one-step error, per
        fold), ``kept`` and ``reason``; empty with ``lag_terms=False``.
    disturbance_ : dict of str to ResidualAR
        The residual term per free-run start ("measured", and "true" when the training data have the
        simulator's true columns); empty with ``residual_term=False``.
    target_source_ : {"true state", "measurements"}
    fit_error_ : dict of str to float
        Relative RMS error of each term model on the training data.
    dt_ : float
        Sampling period of the training data (s); prediction data must share it (SSI is discrete).
    """

    _parameter_constraints = {"params": [None, Instance(HoverParams)], "methods": [None, Instance(dict)],
                              "sweep": [None, Interval(1, None, whole=True), Instance(Sweep)],
                              "controller": [None, Instance(LQRController)],
                              "tsfi_sets": [Interval(2, None, whole=True)], "ssi_block_rows": [Interval(2, None, whole=True)],
                              "lag_terms": [bool, Options("auto")], "fallback": [None, Options(*LINEARIZERS)],
                              "residual_term": [bool]}
    _fitted_attribute = "linearizers_"
    _fit_hint = "call fit(healthy_frame) first"

    def __init__(self, params: HoverParams | None = None, methods: dict | None = None, sweep=10,
                 controller: LQRController | None = None, tsfi_sets: int = 3, ssi_block_rows: int = 10,
                 lag_terms: bool | str = "auto", fallback: str | None = "TSFI", residual_term: bool = True):
        self.params = params
        self.methods = methods
        self.sweep = sweep
        self.controller = controller
        self.tsfi_sets = tsfi_sets
        self.ssi_block_rows = ssi_block_rows
        self.lag_terms = lag_terms
        self.fallback = fallback
        self.residual_term = residual_term

    # -- fitting ----------------------------------------------------------------------------------

    def fit(self, healthy_frame: pd.DataFrame) -> HybridModel:
        """Measure, select and fit every term on healthy data.

        Parameters
        ----------
        healthy_frame : DataFrame
            Healthy runs with the columns of `quadfdd.core.schema`: ``t``, ``run`` (optional), the
            measured rates and voltages, and either the ``*_true`` columns of the simulator or
            measured rotor speeds.

        Returns
        -------
        self
        """
        self._validate_params()
        params = self.params or HoverParams()
        terms = hover_terms(params.n_motors) + (lag_terms(params.n_motors) if self.lag_terms else ())
        methods = forced_methods(self.methods, terms)
        terms, lag_report = untestable_lag(self.lag_terms, self.sweep, terms, methods)
        frame = checked_frame(healthy_frame, params.n_motors, "the training data")
        targets, source = term_targets(frame, terms, params)
        dt = sampling_period(frame)
        degrees = measure_degrees(self.sweep, terms, methods, params, self.controller)

        volts = frame[schema.voltages(params.n_motors)].to_numpy()
        u0 = np.median(volts, axis=0)
        rates0 = {r: float(frame[r].mean()) for r in RATE_COL if r in frame.columns}  # the TSE's operating point
        selection = {}
        for term in terms:
            res = degrees.get(term.name)
            degree = float("nan") if res is None else res.sup
            dyn, ana = characteristics(frame, term, targets[term.name], params, source)
            selected = None
            if term.name in methods:
                method, explanation = methods[term.name], "forced by the caller"
            else:
                selected, method, explanation = self._select(term, degree, dyn.dynamic, ana.analytic)
            selection[term.name] = {"nonlinearity": degree, "argmax": None if res is None else list(res.argmax),
                                    "dynamic": dyn.to_dict(), "analytic": ana.to_dict(), "selected": selected,
                                    "method": method, "paper_method": term.paper_method,
                                    "forced": term.name in methods, "explanation": explanation}

        def make(term):
            return make_linearizer(selection[term.name]["method"], term, params, u0, dt, self.tsfi_sets,
                                   self.ssi_block_rows, rates0)

        terms, lag_report = lag_decision(self.lag_terms, frame, terms, targets, make, source, lag_report)
        linearizers, errors = {}, {}
        for term in terms:
            y = targets[term.name]
            linearizers[term.name] = lin = fit_linearizer(make(term), frame, term, y, source)
            errors[term.name] = relative_rms(term_series(lin, frame, frame[list(term.regressors)].to_numpy()) - y, y)
        selection = {t.name: selection[t.name] for t in terms}

        self.params_ = params
        self.terms_ = terms
        self.selection_ = selection
        self.linearizers_ = linearizers
        self.target_source_ = source
        self.lag_test_ = lag_report
        self.fit_error_ = errors
        self.dt_ = float(dt)
        self.operating_point_ = {"rates": [0.0, 0.0, 0.0], "volts": u0.tolist()}
        self.A_hybrid_, self.B_hybrid_, self.c_hybrid_, self.state_names_ = assemble(
            params, terms, linearizers, self.operating_point_)
        self.secondary_ = SecondaryVariables(params).fit(frame)
        self.disturbance_ = self._fit_disturbance(frame) if self.residual_term else {}
        return self

    def _select(self, term, degree, dynamic, analytic) -> tuple:
        """(selected method or None, method to fit, explanation) from the measured characteristics."""
        try:
            sel = select_method(degree, dynamic=dynamic, analytic=analytic)
        except QuadfddError as exc:
            if self.fallback is None or "no rule" not in str(exc):
                raise
            return None, self.fallback, f"{exc}; fitted with the fallback {self.fallback}"
        return sel.method, sel.method, sel.explain()

    # -- prediction -------------------------------------------------------------------------------

    def term_values(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Each term model's predicted torque (N·m) from the measured regressors, one column per term."""
        self._check_fitted()
        frame = self._checked_for_prediction(frame)
        out = {}
        for term in self.terms_:
            out[term.name] = term_series(self.linearizers_[term.name], frame,
                                               frame[list(term.regressors)].to_numpy())
        return pd.DataFrame(out, index=frame.index)

    def predict_accelerations(self, frame: pd.DataFrame, prior_only: bool = False) -> pd.DataFrame:
        """Angular accelerations (rad/s²) from the measured voltages (and rates), same index as `frame`.

        Parameters
        ----------
        frame : DataFrame
            Measured rates and voltages (and ``t``, ``run``).
        prior_only : bool
            The prior model alone (aerodynamic torques), for comparison.

        Returns
        -------
        DataFrame with columns psi_ddot, theta_ddot, phi_ddot
        """
        self._check_fitted()
        frame = self._checked_for_prediction(frame)
        accel = self._prior_accel(frame[schema.ANGLES].to_numpy(), frame[schema.voltages(self.params_.n_motors)].to_numpy())
        if not prior_only:
            accel = accel + self._terms_accel(self.term_values(frame))
        return pd.DataFrame(accel, index=frame.index, columns=ACCELS)

    def simulate_free(self, frame: pd.DataFrame, horizon_s: float = 1.0, prior_only: bool = False,
                      start: str = "measured", disturbance: bool | None = None) -> FreeRun:
        """Free-run attitude prediction over consecutive windows of `horizon_s` in every run.

        Each window starts from the angles and rates at its first sample and is driven by the
        measured voltages only. Static terms are evaluated on the predicted rates; dynamic (SSI)
        terms on the voltage history of the run.

        Parameters
        ----------
        start : {"measured", "true"}
            Initial angles and rates: the measured ones, or the simulator's ``*_true`` ones. The
            derivative filter's rate estimate lags (~10 ms); its error at the window start is part
            of a measured-start free run whatever the model, so comparing models on the model
            alone needs ``"true"``.
        disturbance : bool or None
            Add the residual term (`quadfdd.model.hybrid.disturbance`, fitted on the training runs for
            this `start`): the forecast of the residual from the sample before the window's start.
            None (default): when the model has one for this `start` and `prior_only` is False.

        Returns
        -------
        FreeRun
            ``.angles``, ``.rows`` and ``.rms_error(frame)`` (against the true angles when present).
        """
        self._check_fitted()
        frame = self._checked_for_prediction(frame)
        if not (np.isscalar(horizon_s) and np.isfinite(horizon_s) and horizon_s > 0):
            raise QuadfddError(f"horizon_s must be a positive number of seconds, got {horizon_s!r}")
        if disturbance is None:
            disturbance = not prior_only and start in self.disturbance_
        if disturbance and prior_only:
            raise QuadfddError("the residual term belongs to the hybrid model: disturbance=True needs prior_only=False")
        if disturbance and start not in self.disturbance_:
            raise QuadfddError(f"the model has no residual term for start={start!r} (its training data lacked those "
                               "columns, or it was saved before it had one); refit it")
        return self._free(frame, horizon_s, prior_only, start, self.disturbance_[start] if disturbance else None)

    def _free(self, frame, horizon_s, prior_only, start, residual_model) -> FreeRun:
        """`simulate_free` on checked arguments, with the residual term `residual_model` (or None)."""
        rows = window_rows(frame, max(int(round(horizon_s / self.dt_)), 1))
        initial = start_columns(frame, start)
        accel, series = self._free_accel(frame, prior_only)
        extra = None
        if residual_model is not None:
            residual = self._residuals(frame, initial, accel, series)
            extra = residual_model.forecast(residual_before(frame, rows[:, 0], residual), rows.shape[1] - 1)
        return free_run(frame, rows, self.dt_, accel, series, n_motors=self.params_.n_motors, initial=initial,
                        extra=extra)

    def _free_accel(self, frame, prior_only: bool) -> tuple:
        """(accel(angles, rates, volts) of the static part, accelerations of the dynamic terms along each run)."""
        static = [t for t in self.terms_ if not isinstance(self.linearizers_[t.name], SSI)]
        series = np.zeros((len(frame), 3))
        if not prior_only:
            dyn = {t.name: term_series(self.linearizers_[t.name], frame, frame[list(t.regressors)].to_numpy())
                   for t in self.terms_ if t not in static}
            if dyn:
                series = self._terms_accel(pd.DataFrame(dyn))
        volt_names = schema.voltages(self.params_.n_motors)

        def accel(angles, rates, volts):
            a = self._prior_accel(angles, volts)
            if prior_only:
                return a
            values = dict(zip(schema.EULER_RATES, rates.T)) | dict(zip(volt_names, volts.T))
            torques = {t.name: self.linearizers_[t.name].predict(np.column_stack([values[r] for r in t.regressors]))
                       for t in static}
            return a + self._terms_accel(pd.DataFrame(torques))

        return accel, series

    def _residuals(self, frame, initial, accel, series) -> np.ndarray:
        """The model's one-step residual accelerations on every row, from the columns `initial`."""
        state = frame[initial].to_numpy()
        volts = frame[schema.voltages(self.params_.n_motors)].to_numpy()
        return one_step_residuals(frame, state[:, 3:], accel(state[:, :3], state[:, 3:], volts) + series, self.dt_)

    def _fit_disturbance(self, frame) -> dict:
        """The residual term per start kind the training data hold columns for, each axis kept by the
        held-out test of `fit_residual_term`."""
        accel, series = self._free_accel(frame, prior_only=False)
        out = {}
        for kind in ("measured", "true"):
            if kind == "true" and not set(schema.true_of(schema.ANGLES + schema.EULER_RATES)) <= set(frame.columns):
                continue
            residuals = self._residuals(frame, start_columns(frame, kind), accel, series)
            out[kind] = fit_residual_term(frame, residuals, int(round(FREE_RUN_S / self.dt_)), self.dt_)
        return out

    def secondary_variables(self, frame: pd.DataFrame, source: str = "physics") -> pd.DataFrame:
        """The paper's secondary variables (and the per-rotor terms and residuals).

        Parameters
        ----------
        source : {"physics", "model"}
            ``"physics"``: `SecondaryVariables` (the physics formulas on measurements, what the
            diagnosis pipeline uses). ``"model"``: the same, with the body and rotor gyroscopic
            torques replaced by the fitted term models (from rates and voltages, no rotor speeds
            needed).
        """
        self._check_fitted()
        if source not in ("physics", "model"):
            raise QuadfddError(f"source must be 'physics' or 'model', got {source!r}")
        out = self.secondary_.transform(frame)
        if source == "model":
            values = self.term_values(frame)
            for term in self.terms_:
                col = secondary_column(term)
                if col is not None and (col in out.columns or term.effect == "rotor gyroscopic"):
                    out[col] = values[term.name].to_numpy()
        return out

    # -- reporting and persistence ----------------------------------------------------------------

    def to_table(self) -> list[dict]:
        """Rows of the paper's Table 3 as found here: term, degree, the measured characteristics, the
        selector's method, the method fitted and the paper's (``agrees``: selected == paper's)."""
        self._check_fitted()
        rows = []
        for term in self.terms_:
            sel = self.selection_[term.name]
            dyn, ana = sel["dynamic"], sel["analytic"]
            rows.append({"term": term.formula, "channel": term.channel, "effect": term.effect,
                         "nonlinearity": _round(sel["nonlinearity"]), "static R2": _round(dyn["static_r2"]),
                         "ARX R2": _round(dyn["arx_r2"]), "memory gap": _round(dyn["gap"]),
                         "dynamic": dyn["dynamic"], "analytic": ana["analytic"], "analytic because": ana["reason"],
                         "selected": sel["selected"], "method": sel["method"], "paper_method": term.paper_method,
                         "agrees": sel["selected"] is not None and sel["selected"] == term.paper_method,
                         "entries changed": term.entry_names(self.params_.n_motors),
                         "paper entries": term.paper_entries, "fit error": _round(self.fit_error_[term.name])})
        return rows

    BUNDLE_KIND = "hybrid-model"

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the fitted model (see `quadfdd.core.persist`); `save` writes them to a file."""
        self._check_fitted()
        meta = {"params": params_to_dict(self.params_), "options": {
            "methods": self.methods, "tsfi_sets": self.tsfi_sets, "ssi_block_rows": self.ssi_block_rows,
            "lag_terms": self.lag_terms, "fallback": self.fallback, "residual_term": self.residual_term},
            "selection": self.selection_, "target_source": self.target_source_, "lag_test": self.lag_test_,
            "terms": [t.name for t in self.terms_],
            "disturbance": {k: ar.to_dict() for k, ar in self.disturbance_.items()},
            "fit_error": self.fit_error_, "dt": self.dt_, "operating_point": self.operating_point_,
            "state_names": self.state_names_}
        arrays = {"A_hybrid": self.A_hybrid_, "B_hybrid": self.B_hybrid_, "c_hybrid": self.c_hybrid_}
        parts = {f"linearizers/{name}": lin.to_bundle() for name, lin in self.linearizers_.items()}
        parts["secondary"] = self.secondary_.to_bundle()
        meta, arrays = nest(meta, arrays, parts)
        return jsonable(meta), arrays

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> HybridModel:
        """The model from the (meta, arrays) of `to_bundle`, checked as `fit` leaves it."""
        try:
            params = params_from_dict(meta["params"])
            self = cls(params=params, sweep=None, **meta["options"])
            self.params_ = params
            # bundles from before the held-out lag test name no terms: their lag_terms option was a bool
            names = meta.get("terms") or [t.name for t in hover_terms(params.n_motors)
                                          + (lag_terms(params.n_motors) if meta["options"]["lag_terms"] else ())]
            self.terms_ = tuple(t for t in hover_terms(params.n_motors) + lag_terms(params.n_motors) if t.name in names)
            self.lag_test_ = meta.get("lag_test", {})
            self.disturbance_ = {k: ResidualAR.from_dict(v) for k, v in meta.get("disturbance", {}).items()}
            self.linearizers_ = {t.name: linearizer_from_bundle(*unnest(f"linearizers/{t.name}", meta, arrays))
                                 for t in self.terms_}
            self.selection_ = {k: {**v, "nonlinearity": _nan(v["nonlinearity"]),
                                   "dynamic": {**v["dynamic"], **{f: _nan(v["dynamic"][f])
                                                                  for f in ("static_r2", "arx_r2", "gap")}}}
                               for k, v in meta["selection"].items()}
            self.target_source_, self.fit_error_ = meta["target_source"], meta["fit_error"]
            self.dt_, self.operating_point_ = float(meta["dt"]), meta["operating_point"]
            self.state_names_ = list(meta["state_names"])
            self.A_hybrid_, self.B_hybrid_, self.c_hybrid_ = arrays["A_hybrid"], arrays["B_hybrid"], arrays["c_hybrid"]
            check_loaded(self)
            self.secondary_ = SecondaryVariables.from_bundle(*unnest("secondary", meta, arrays))
        except KeyError as exc:
            raise QuadfddError(f"it is an incomplete hybrid-model bundle (missing {exc}); "
                               "save the model again") from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise QuadfddError(f"the hybrid model is damaged ({exc}); fit it again") from None
        if self.secondary_.params_ != params:
            raise QuadfddError("the hybrid model is damaged (its secondary variables hold other vehicle "
                               "parameters); fit it again")
        return self

    # -- internals --------------------------------------------------------------------------------

    def _checked_for_prediction(self, frame):
        frame = checked_frame(frame, self.params_.n_motors, "the data")
        dt = sampling_period(frame)
        if not np.isclose(dt, self.dt_, rtol=1e-3):
            raise QuadfddError(f"the data are sampled every {dt:g} s but the hybrid model was fitted at "
                               f"{self.dt_:g} s; "
                               "resample the data or refit (its SSI term is discrete-time)")
        return frame

    def _prior_accel(self, angles, volts) -> np.ndarray:
        """The prior model's angular accelerations: B·V, and the stand's restoring terms when it has them."""
        a, b, _ = prior_model(self.params_)
        return volts @ b[3:6].T + angles @ a[3:6, :3].T + prior_offset(self.params_)[3:]

    def _terms_accel(self, torques: pd.DataFrame) -> np.ndarray:
        inertia = channel_inertia(self.params_)
        out = np.zeros((len(torques), 3))
        for term in self.terms_:
            if term.name in torques.columns:
                out[:, ACCEL_ROW[term.channel] - 3] += torques[term.name].to_numpy() / inertia[term.channel]
        return out


def _round(x, digits=4):
    return None if x is None or not np.isfinite(x) else round(float(x), digits)


def _nan(x):
    return float("nan") if x is None else float(x)
