"""The hybrid model (paper Eq. 5-6 and Table 3): the prior model plus one fitted
linearizer per minor-effect term.

For each term of `quadfdd.model.terms.hover_terms`: its nonlinearity degree is measured on the
closed loop (`quadfdd.model.sweep`), its two characteristics — whether it is dynamic with respect to
its regressors, whether its closed form in measured signals is known — are measured on the training
data (`quadfdd.model.characteristics`), the Mamdani selector picks a method from the three, and the
method is fitted on healthy data. When no rule fires (a strongly nonlinear dynamic term, for which
the rule base recommends no linear method) the selection says so and the `fallback` method is
fitted. The fitted terms give

- the angular accelerations ``prior + Σ term / J`` (`predict_accelerations`) and a free-run
  attitude prediction from measured voltages (`simulate_free`);
- the linear-in-form model ``ẋ = A_hybrid x + B_hybrid u + c_hybrid`` at the operating point
  (`A_hybrid_`, `B_hybrid_`, `c_hybrid_`);
- the paper's secondary variables (`secondary_variables`).

**Targets.** With the simulator's ``*_true`` columns (rates, rotor speeds, applied voltages), each
term's target is its true value from the plant's torque functions; without them (a flight log) it
is computed from the measured rates and rotor speeds as `SecondaryVariables` does, and the rotor
terms then need measured rotor speeds. `target_source_` says which. The regressors are always
the measured columns, the ones prediction sees.

**Design: the yaw rotor term in A_hybrid.** Jr·ΣΩ̇ has zero steady-state gain from the voltages
(a derivative), so no static b41..b44 describes it. The SSI model's state is appended to the
hybrid state: ``A_hybrid_`` is (6 + n_z) × (6 + n_z) with the identified continuous-time (Ac, Bc)
in the extra rows and its C / Jzz in row 4; its D / Jzz (the instantaneous voltage-to-torque gain)
is added to b41..b44. The first six rows and columns are the paper's entries.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.errors import NotFittedError, QuadfddError
from quadfdd.estimator import ParamsMixin
from quadfdd.io.dataset import check_columns
from quadfdd.io.persist import load_bundle, prefix_arrays, save_bundle, select_arrays
from quadfdd.jsonutil import jsonable
from quadfdd.model.characteristics import measure_analytic, measure_dynamic
from quadfdd.model.freerun import FreeRun, free_run, window_rows
from quadfdd.model.linearizers import LINEARIZERS, LLSF, SSI, TSE, TSFI, linearizer_from_arrays
from quadfdd.model.motor_fit import sampling_period
from quadfdd.model.secondary import SecondaryVariables
from quadfdd.model.selector import select_method
from quadfdd.model.sweep import Sweep, measure_terms
from quadfdd.model.terms import ACCEL_ROW, RATE_COL, hover_terms, lag_terms
from quadfdd.plant.controller import LQRController
from quadfdd.plant.prior import prior_model, prior_offset
from quadfdd.vehicle.params import HoverParams, params_from_dict, params_to_dict

KIND = "hybrid-model"
ACCELS = ["psi_ddot", "theta_ddot", "phi_ddot"]


class HybridModel(ParamsMixin):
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
    lag_terms : bool
        Not in the paper: also model the aerodynamic torques' lag behind the voltages (one dynamic
        term per channel, `quadfdd.model.terms.lag_terms`), the prior model's largest error.
    fallback : str or None
        Method fitted to a term for which no rule of the selector fires (recorded as such in
        `selection_`). TSFI by default: local linear models are the most flexible of the four
        static-in-form methods (they represent a product of two regressors exactly), and a
        linear dynamic model (SSI) of a product of zero-mean signals explains nothing of it.
        None raises instead.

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
    target_source_ : {"true state", "measurements"}
    fit_error_ : dict of str to float
        Relative RMS error of each term model on the training data.
    dt_ : float
        Sampling period of the training data (s); prediction data must share it (SSI is discrete).
    """

    def __init__(self, params: HoverParams | None = None, methods: dict | None = None, sweep=10,
                 controller: LQRController | None = None, tsfi_sets: int = 3, ssi_block_rows: int = 10,
                 lag_terms: bool = False, fallback: str | None = "TSFI"):
        self.params = params
        self.methods = methods
        self.sweep = sweep
        self.controller = controller
        self.tsfi_sets = tsfi_sets
        self.ssi_block_rows = ssi_block_rows
        self.lag_terms = lag_terms
        self.fallback = fallback

    # -- fitting ----------------------------------------------------------------------------------

    def fit(self, healthy_frame: pd.DataFrame) -> HybridModel:
        """Measure, select and fit every term on healthy data.

        Parameters
        ----------
        healthy_frame : DataFrame
            Healthy runs with the columns of `quadfdd.schema`: ``t``, ``run`` (optional), the
            measured rates and voltages, and either the ``*_true`` columns of the simulator or
            measured rotor speeds.

        Returns
        -------
        self
        """
        params = self.params or HoverParams()
        if not isinstance(params, HoverParams):
            raise QuadfddError(f"params must be a HoverParams, got {type(params).__name__}")
        terms = self._terms(params)
        methods = self._forced_methods(terms)
        frame = _checked(healthy_frame, params.n_motors, "the training data")
        targets, source = self._targets(frame, terms, params)
        dt = sampling_period(frame)
        degrees = self._measure(terms, methods, params)

        volts = frame[schema.voltages(params.n_motors)].to_numpy()
        u0 = np.median(volts, axis=0)
        selection, linearizers, errors = {}, {}, {}
        for term in terms:
            res = degrees.get(term.name)
            degree = float("nan") if res is None else res.sup
            dyn, ana = _characteristics(frame, term, targets[term.name], params, source)
            selected = None
            if term.name in methods:
                method, explanation = methods[term.name], "forced by the caller"
            else:
                selected, method, explanation = self._select(term, degree, dyn.dynamic, ana.analytic)
            selection[term.name] = {"nonlinearity": degree, "argmax": None if res is None else list(res.argmax),
                                    "dynamic": dyn.to_dict(), "analytic": ana.to_dict(), "selected": selected,
                                    "method": method, "paper_method": term.paper_method,
                                    "forced": term.name in methods, "explanation": explanation}
            lin = _make(method, term, params, u0, dt, self.tsfi_sets, self.ssi_block_rows)
            x = frame[list(term.regressors)].to_numpy()
            y = targets[term.name]
            if isinstance(lin, SSI):
                lin.fit(*_split_runs(frame, x, y))
            elif isinstance(lin, TSE):
                src = _true_regressors(frame, term) if source == "true state" else x
                lin.fit(src, y)
            else:
                lin.fit(x, y)
            linearizers[term.name] = lin
            errors[term.name] = _relative_rms(self._term_series(lin, frame, x) - y, y)

        self.params_ = params
        self.terms_ = terms
        self.selection_ = selection
        self.linearizers_ = linearizers
        self.target_source_ = source
        self.fit_error_ = errors
        self.dt_ = float(dt)
        self.operating_point_ = {"rates": [0.0, 0.0, 0.0], "volts": u0.tolist()}
        self._assemble()
        self.secondary_ = SecondaryVariables(params).fit(frame)
        return self

    def _select(self, term, degree, dynamic, analytic) -> tuple:
        """(selected method or None, method to fit, explanation) from the measured characteristics."""
        try:
            sel = select_method(degree, dynamic=dynamic, analytic=analytic)
        except QuadfddError as exc:
            if self.fallback is None or "no rule" not in str(exc):
                raise
            if self.fallback not in LINEARIZERS:
                raise QuadfddError(f"fallback must be one of {list(LINEARIZERS)} or None, got {self.fallback!r}") from None
            return None, self.fallback, f"{exc}; fitted with the fallback {self.fallback}"
        return sel.method, sel.method, sel.explain()

    def _terms(self, params) -> tuple:
        return hover_terms(params.n_motors) + (lag_terms(params.n_motors) if self.lag_terms else ())

    def _forced_methods(self, terms) -> dict:
        methods = dict(self.methods or {})
        names = [t.name for t in terms]
        unknown = set(methods) - set(names)
        if unknown:
            raise QuadfddError(f"methods names unknown term(s) {sorted(unknown)}; the terms are {names}")
        bad = {k: v for k, v in methods.items() if v not in LINEARIZERS}
        if bad:
            raise QuadfddError(f"unknown method(s) {bad}; choose from {list(LINEARIZERS)}")
        return methods

    def _measure(self, terms, methods, params) -> dict:
        todo = [t for t in terms if t.name not in methods]
        if self.sweep is None:
            if todo:
                raise QuadfddError(f"sweep=None skips the nonlinearity measure, so methods must name every term; "
                                   f"missing: {[t.name for t in todo]}")
            return {}
        sweep = Sweep.grid(self.sweep) if not isinstance(self.sweep, Sweep) else self.sweep
        return measure_terms(params, terms, sweep, controller=self.controller)

    def _targets(self, frame, terms, params) -> tuple[dict, str]:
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
        jxx, jyy, _ = params.airframe.inertia
        measured = [frame[c].to_numpy() for c in (schema.EULER_RATES, schema.rotor_speeds(m), schema.voltages(m))]
        out = {}
        for t in terms:
            col = secondary_column(t)
            if col is None:
                out[t.name] = t.value(params, *measured)
            else:
                out[t.name] = sec[col].to_numpy() if col in sec.columns else np.zeros(len(frame))
        return out, "measurements"

    def _assemble(self) -> None:
        """A_hybrid_, B_hybrid_, c_hybrid_ from the prior model and the term models' local linear forms."""
        params, m = self.params_, self.params_.n_motors
        a6, b6, _ = prior_model(params)
        inertia = _channel_inertia(params)
        x0 = {**dict(zip(schema.EULER_RATES, self.operating_point_["rates"])),
              **dict(zip(schema.voltages(m), self.operating_point_["volts"]))}
        blocks, names = [], list(schema.ANGLES + schema.EULER_RATES)
        c6 = prior_offset(params).copy()
        for term in self.terms_:
            lin = self.linearizers_[term.name]
            row, j = ACCEL_ROW[term.channel], inertia[term.channel]
            if isinstance(lin, SSI):
                ac, bc = lin.to_continuous()
                blocks.append((row, j, lin, ac, bc))
                names += [f"{term.name}_z{k + 1}" for k in range(lin.order_)]
                continue
            coef, intercept = lin.local_linear(np.array([x0[r] for r in term.regressors]))
            for (mat, r, c), value in zip(term.entries(m), coef[0]):
                (a6 if mat == "A" else b6)[r, c] += value / j
            c6[row] += intercept[0] / j
        n = len(names)
        a, b, c = np.zeros((n, n)), np.zeros((n, m)), np.zeros(n)
        a[:6, :6], b[:6], c[:6] = a6, b6, c6
        pos = 6
        for row, j, lin, ac, bc in blocks:
            k = lin.order_
            a[pos:pos + k, pos:pos + k], b[pos:pos + k] = ac, bc
            c[pos:pos + k] = -bc @ lin.input_mean_
            a[row, pos:pos + k] += lin.C_[0] / j
            b[row] += lin.D_[0] / j
            c[row] += (lin.target_mean_[0] - lin.D_[0] @ lin.input_mean_) / j
            pos += k
        self.A_hybrid_, self.B_hybrid_, self.c_hybrid_, self.state_names_ = a, b, c, names

    # -- prediction -------------------------------------------------------------------------------

    def term_values(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Each term model's predicted torque (N·m) from the measured regressors, one column per term."""
        self._check_fitted()
        frame = self._checked_for_prediction(frame)
        out = {}
        for term in self.terms_:
            out[term.name] = self._term_series(self.linearizers_[term.name], frame,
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
                      start: str = "measured") -> FreeRun:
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

        Returns
        -------
        FreeRun
            ``.angles``, ``.rows`` and ``.rms_error(frame)`` (against the true angles when present).
        """
        self._check_fitted()
        frame = self._checked_for_prediction(frame)
        if not (np.isscalar(horizon_s) and np.isfinite(horizon_s) and horizon_s > 0):
            raise QuadfddError(f"horizon_s must be a positive number of seconds, got {horizon_s!r}")
        n_steps = int(round(horizon_s / self.dt_))
        rows = window_rows(frame, max(n_steps, 1))
        m = self.params_.n_motors
        static = [t for t in self.terms_ if not isinstance(self.linearizers_[t.name], SSI)]
        series = np.zeros((len(frame), 3))
        if not prior_only:
            dyn = {t.name: self._term_series(self.linearizers_[t.name], frame, frame[list(t.regressors)].to_numpy())
                   for t in self.terms_ if t not in static}
            if dyn:
                series = self._terms_accel(pd.DataFrame(dyn))
        volt_names = schema.voltages(m)

        def accel(angles, rates, volts):
            a = self._prior_accel(angles, volts)
            if prior_only:
                return a
            values = dict(zip(schema.EULER_RATES, rates.T)) | dict(zip(volt_names, volts.T))
            torques = {t.name: self.linearizers_[t.name].predict(np.column_stack([values[r] for r in t.regressors]))
                       for t in static}
            return a + self._terms_accel(pd.DataFrame(torques))

        if start not in ("measured", "true"):
            raise QuadfddError(f"start must be 'measured' or 'true', got {start!r}")
        initial = schema.ANGLES + schema.EULER_RATES
        if start == "true":
            initial = schema.true_of(initial)
            check_columns(frame, initial, "the data (start='true' needs the simulator's true angles and rates)")
        return free_run(frame, rows, self.dt_, accel, series, n_motors=m, initial=initial)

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

    def save(self, path):
        """Write the fitted model to a zip bundle (JSON + npz, no pickle)."""
        meta, arrays = self.to_bundle()
        return save_bundle(path, KIND, meta, arrays)

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of a bundle (see `quadfdd.io.persist`), for models that nest this one."""
        self._check_fitted()
        arrays, lins = {}, {}
        for name, lin in self.linearizers_.items():
            p, arr = lin.to_arrays()
            lins[name] = p
            arrays.update(prefix_arrays(arr, f"term/{name}"))
        arrays.update({"A_hybrid": self.A_hybrid_, "B_hybrid": self.B_hybrid_, "c_hybrid": self.c_hybrid_})
        sec_meta, sec_arrays = self.secondary_.to_bundle()
        arrays.update(sec_arrays)
        meta = {"params": params_to_dict(self.params_), "options": {
            "methods": self.methods, "tsfi_sets": self.tsfi_sets, "ssi_block_rows": self.ssi_block_rows,
            "lag_terms": self.lag_terms, "fallback": self.fallback},
            "linearizers": lins, "selection": self.selection_, "target_source": self.target_source_,
            "fit_error": self.fit_error_, "dt": self.dt_, "operating_point": self.operating_point_,
            "state_names": self.state_names_, **sec_meta}
        return jsonable(meta), arrays

    @classmethod
    def load(cls, path) -> HybridModel:
        """Read a model written by `save`."""
        meta, arrays = load_bundle(path, KIND)
        return cls.from_bundle(meta, arrays, path)

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict, path="the hybrid model") -> HybridModel:
        """The model from the (meta, arrays) of `to_bundle`, checked as `fit` leaves it; `path` names
        the source in errors."""
        try:
            params = params_from_dict(meta["params"])
            self = cls(params=params, sweep=None, **meta["options"])
            self.params_ = params
            self.terms_ = self._terms(params)
            self.linearizers_ = {t.name: linearizer_from_arrays(meta["linearizers"][t.name],
                                                                select_arrays(arrays, f"term/{t.name}"))
                                 for t in self.terms_}
            self.selection_ = {k: {**v, "nonlinearity": _nan(v["nonlinearity"]),
                                   "dynamic": {**v["dynamic"], **{f: _nan(v["dynamic"][f])
                                                                  for f in ("static_r2", "arx_r2", "gap")}}}
                               for k, v in meta["selection"].items()}
            self.target_source_, self.fit_error_ = meta["target_source"], meta["fit_error"]
            self.dt_, self.operating_point_ = float(meta["dt"]), meta["operating_point"]
            self.state_names_ = list(meta["state_names"])
            self.A_hybrid_, self.B_hybrid_, self.c_hybrid_ = arrays["A_hybrid"], arrays["B_hybrid"], arrays["c_hybrid"]
        except KeyError as exc:
            raise QuadfddError(f"{path} is an incomplete hybrid-model bundle (missing {exc}); "
                               "save the model again") from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise QuadfddError(f"{path}: the hybrid model is damaged ({exc}); fit it again") from None
        self._check_loaded(path)
        self.secondary_ = SecondaryVariables(params).restore(meta, arrays)
        return self

    def _check_loaded(self, path) -> None:
        """Refuse loaded parts that `fit` could not have produced together."""
        names = [t.name for t in self.terms_]
        n, m = len(self.state_names_), self.params_.n_motors
        problems = []
        if sorted(self.selection_) != sorted(names) or sorted(self.fit_error_) != sorted(names):
            problems.append(f"its selection and fit errors do not name the terms {names}")
        if not (np.isfinite(self.dt_) and self.dt_ > 0):
            problems.append(f"its sampling period is {self.dt_!r}")
        shapes = {"A_hybrid": (self.A_hybrid_, (n, n)), "B_hybrid": (self.B_hybrid_, (n, m)),
                  "c_hybrid": (self.c_hybrid_, (n,))}
        for key, (a, shape) in shapes.items():
            a = np.asarray(a)
            if a.shape != shape or not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
                problems.append(f"{key} has shape {a.shape} or non-finite values, expected {shape} finite numbers")
        volts = self.operating_point_.get("volts") if isinstance(self.operating_point_, dict) else None
        if volts is None or np.shape(volts) != (m,) or not np.all(np.isfinite(np.asarray(volts, dtype=float))):
            problems.append("its operating point has no finite voltage per motor")
        if self.target_source_ not in ("true state", "measurements"):
            problems.append(f"its target source is {self.target_source_!r}")
        if problems:
            raise QuadfddError(f"{path}: the hybrid model is damaged ({'; '.join(problems)}); fit it again")

    # -- internals --------------------------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "linearizers_"):
            raise NotFittedError("this HybridModel is not fitted yet; call fit(healthy_frame) first")

    def _checked_for_prediction(self, frame):
        frame = _checked(frame, self.params_.n_motors, "the data")
        dt = sampling_period(frame)
        if not np.isclose(dt, self.dt_, rtol=1e-3):
            raise QuadfddError(f"the data are sampled every {dt:g} s but the hybrid model was fitted at "
                               f"{self.dt_:g} s; "
                               "resample the data or refit (its SSI term is discrete-time)")
        return frame

    def _term_series(self, lin, frame, x) -> np.ndarray:
        """A term model's value on every row; an SSI model is run along each run from its voltages."""
        if not isinstance(lin, SSI):
            return np.asarray(lin.predict(x), dtype=float).reshape(len(x))
        runs, _ = _split_runs(frame, x, None)
        out = np.empty(len(x))
        # each run starts with the term's state at the operating point (the rotors at the base speed,
        # where the simulator starts them): "steady at the first voltage" would invent a rotor
        # transient at every run start (0.0064 N·m RMS over its first 0.2 s against 0.00015 after)
        for idx, pred in zip(_run_positions(frame), lin.predict(runs, initial_state="zero")):
            out[idx] = np.asarray(pred).reshape(-1)
        return out

    def _prior_accel(self, angles, volts) -> np.ndarray:
        """The prior model's angular accelerations: B·V, and the stand's restoring terms when it has them."""
        a, b, _ = prior_model(self.params_)
        return volts @ b[3:6].T + angles @ a[3:6, :3].T + prior_offset(self.params_)[3:]

    def _terms_accel(self, torques: pd.DataFrame) -> np.ndarray:
        inertia = _channel_inertia(self.params_)
        out = np.zeros((len(torques), 3))
        for term in self.terms_:
            if term.name in torques.columns:
                out[:, ACCEL_ROW[term.channel] - 3] += torques[term.name].to_numpy() / inertia[term.channel]
        return out


def quick_sweep(params: HoverParams | None = None, controller: LQRController | None = None) -> Sweep:
    """The 3 x 3 grid from 2 rad/s of `table3` and of the pipeline's hybrid secondary variables (the
    degrees are those of the 10 x 10 grid of ``quadfdd model``: products of rates 1.000, the yaw rotor
    term ~0), with a transient of at least 8 time constants of the loop's slowest pole on `params`
    (a stand with a restoring moment settles more slowly: the measured rig's loop at −2.1 /s)."""
    import dataclasses

    sweep = Sweep.grid(3, low_frequency=2.0)
    slowest = -float(np.max((controller or LQRController()).poles(params or HoverParams()).real))
    if slowest > 0 and 8.0 / slowest > sweep.transient_time:
        sweep = dataclasses.replace(sweep, transient_time=8.0 / slowest)
    return sweep


def table3(train_frame: pd.DataFrame, params: HoverParams | None = None, sweep=None) -> dict:
    """Table 3 of the paper as this project finds it, for the reproduce report (a few seconds).

    Parameters
    ----------
    train_frame : DataFrame
        Healthy training runs (at the control rate).
    params : HoverParams, optional
    sweep : int or Sweep, optional
        Default `quick_sweep`.

    Returns
    -------
    dict
        ``terms`` (rows of `HybridModel.to_table`), ``note``, ``A_hybrid`` and ``B_hybrid`` (lists),
        ``state_names``, ``sweep``.
    """
    sweep = quick_sweep(params) if sweep is None else sweep
    return table3_of(HybridModel(params=params, sweep=sweep).fit(train_frame))


def table3_of(model: HybridModel) -> dict:
    """`table3` of a fitted model (the one a pipeline with ``secondary="hybrid"`` fitted, say)."""
    model._check_fitted()
    if model.sweep is None:
        raise QuadfddError("Table 3 needs the nonlinearity measure: this model was loaded or fitted without a sweep")
    rows = model.to_table()
    agree = sum(r["agrees"] for r in rows if r["paper_method"])
    sw = Sweep.grid(model.sweep) if not isinstance(model.sweep, Sweep) else model.sweep
    note = (f"Nonlinearity measured on the closed loop around hover ({len(sw.amplitudes)} x {len(sw.frequencies)} "
            f"sinusoids on the attitude reference, {np.rad2deg(min(sw.amplitudes)):.2g}-"
            f"{np.rad2deg(max(sw.amplitudes)):.2g} deg, {min(sw.frequencies):.2g}-{max(sw.frequencies):.2g} rad/s); "
            f"whether each term is dynamic (held-out static vs ARX fit) and of known closed form (in the "
            f"measured columns, verified on the data) measured on the training runs; methods chosen by the "
            f"Mamdani selector from the three; the selector's choice agrees with the paper's for {agree} of "
            f"{sum(1 for r in rows if r['paper_method'])} terms (no rule fires for a strongly nonlinear dynamic "
            f"term: it is fitted with the fallback {model.fallback}). Term targets from the "
            f"{model.target_source_}; 'fit error' is the relative RMS error of the term model on the training runs "
            "(a TSE of a product of rates at zero rates is identically zero: error 1).")
    return {"terms": rows, "note": note, "A_hybrid": model.A_hybrid_.tolist(),
            "B_hybrid": model.B_hybrid_.tolist(), "state_names": model.state_names_,
            "sweep": {"amplitudes_rad": list(sw.amplitudes), "frequencies_rad_s": list(sw.frequencies)}}


# -- helpers ------------------------------------------------------------------------------------------


def _make(method, term, params, u0, dt, tsfi_sets, ssi_block_rows):
    """An unfitted linearizer of `method` for `term`."""
    rates = [k for k, r in enumerate(term.regressors) if r in RATE_COL]
    if method == "LLSF":
        return LLSF()
    if method == "TSE":
        f = term.function(params)
        if f is None:
            needs = ", ".join(term.derivatives and [f"d{d}/dt" for d in term.derivatives] or term.signals)
            raise QuadfddError(f"TSE needs the closed form of {term.name} ({term.formula}) in its regressors "
                               f"({', '.join(term.regressors)}), but it needs {needs}; choose LLSF, TSFI or SSI for it")
        x0 = np.array([0.0 if r in RATE_COL else u0[int(r[1:]) - 1] for r in term.regressors])
        return TSE(function=f, operating_point=x0)
    if method == "TSFI":
        return TSFI(n_mfs=tsfi_sets, partition=rates or None)
    return SSI(dt=dt, n_block_rows=ssi_block_rows)


def _characteristics(frame, term, target, params, source):
    """The measured `dynamic` and `analytic` characteristics of a term on the training data.

    Memory is measured against the noise-free regressors when the data have them (the question is
    the term's form, not the sensors'; `quadfdd.model.characteristics`). Only measured columns
    (not the simulator's ``*_true`` ones) count as available to a closed form.
    """
    true_cols = schema.true_of(list(term.regressors))
    cols = true_cols if set(true_cols) <= set(frame.columns) else list(term.regressors)
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else None
    dyn = measure_dynamic(target, frame[cols].to_numpy(dtype=float), runs=runs)
    measured = [c for c in frame.columns if not str(c).endswith("_true")]
    ana = measure_analytic(term, measured, frame, target, params, independent=source == "true state")
    return dyn, ana


def _checked(frame, n_motors, where):
    if not isinstance(frame, pd.DataFrame):
        raise QuadfddError(f"{where} must be a pandas DataFrame with the dataset columns, got {type(frame).__name__}")
    check_columns(frame, [schema.TIME] + schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors), where)
    cols = schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors)
    values = frame[cols].to_numpy(dtype=float)
    if not np.all(np.isfinite(values)):
        bad = [c for c, ok in zip(cols, np.isfinite(values).all(axis=0)) if not ok]
        raise QuadfddError(f"{where} holds NaN or infinite values in {', '.join(bad)}; drop or fill them first")
    return frame


def _run_positions(frame) -> list[np.ndarray]:
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame))
    return [np.flatnonzero(runs == r) for r in pd.unique(runs)]


def _split_runs(frame, x, y):
    pos = _run_positions(frame)
    return [x[p] for p in pos], (None if y is None else [y[p] for p in pos])


def _true_regressors(frame, term) -> np.ndarray:
    return frame[schema.true_of(list(term.regressors))].to_numpy()


def secondary_column(term) -> str | None:
    """The `SecondaryVariables` column holding the term's physics value (None for a lag term)."""
    kind = {"body gyroscopic": "b", "rotor gyroscopic": "r"}.get(term.effect)
    return None if kind is None else f"tau_{kind}_{term.channel}"


def _channel_inertia(params) -> dict:
    jxx, jyy, jzz = params.airframe.inertia
    return {"yaw": jzz, "pitch": jyy, "roll": jxx}


def _relative_rms(error, reference) -> float:
    scale = float(np.sqrt(np.mean(reference**2)))
    rms = float(np.sqrt(np.mean(error**2)))
    return rms / scale if scale > 0 else rms


def _round(x, digits=4):
    return None if x is None or not np.isfinite(x) else round(float(x), digits)


def _nan(x):
    return float("nan") if x is None else float(x)
