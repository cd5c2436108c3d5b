"""Secondary variables: torques and per-actuator residuals computed from measurements (paper Section 3, Table 4).

Columns (N·m for torques, N·m·s for momenta, rad/s and V for residuals):

- ``tau_a_{yaw,pitch,roll}``: aerodynamic torques of the prior model, from the terminal voltages;
- ``tau_b_{yaw,pitch,roll}``: body gyroscopic torques from the measured rates (yaw is dropped when
  Jxx = Jyy: it is identically zero);
- ``tau_r_{yaw,pitch,roll}``: rotor gyroscopic and reaction torques from rotor speeds and rates;
- ``h1..hn``: per-rotor angular momentum J_r·Omega_i, the per-rotor term that names one rotor;
- ``r_omega1..n``: rotor-speed residual, measured Omega_i minus the healthy motor model driven by V_i;
- ``r_drive1..n``: drive residual, terminal minus commanded voltage;
- ``r_eff1..n``: effectiveness residual 1 − ê_i of the healthy allocation model
  (`quadfdd.model.effectiveness`), from body rates and motor commands alone;
- ``r_trim1..n``: trim residual 1 − ê_trim,i (free-flying vehicles only: a stand holds the weight).

A variable whose inputs are absent from the data (e.g. no commanded voltages in a flight log) is
absent from the result, and `missing_reasons` says why.

Which rates. The gyroscopic torques take the Euler-angle rates ``psi_dot, theta_dot, phi_dot`` where the
training data have them (the simulator, the stand: the paper writes its model, and the simulator its
dynamics, in them), else the body rates ``r, q, p`` (a flight log, which carries no Euler-angle rates).
With body rates the same expressions are exact: Euler's equations of a rigid body, −ω × Jω and
−ω × H, are written in the body rates, and the paper's Euler-rate form is their small-angle
approximation of the stand. No Euler-angle rate is derived from a gyro's p, q, r: `fit` picks the set
(`rates_`) and every later transform reads that set. The effectiveness residuals read the body rates
alone (`quadfdd.model.effectiveness`).
"""

from __future__ import annotations

import threading

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import OutdatedModelError, QuadfddError
from quadfdd.core.estimator import Instance, ParamsMixin
from quadfdd.core.ordered import in_order_product
from quadfdd.core.persist import nest, unnest
from quadfdd.data.dataset import frame_digest
from quadfdd.model.motor_fit import FittedMotorModel, coefficient_problem
from quadfdd.plant.dynamics import RotorState, body_gyroscopic_torques, rotor_gyroscopic_torques
from quadfdd.plant.prior import aero_input_matrix
from quadfdd.vehicle.params import HoverParams, params_from_dict, params_to_dict

AXES = schema.AXES


def tau_names(kind: str) -> list[str]:
    """``tau_<kind>_yaw``, ``_pitch``, ``_roll``."""
    return [f"tau_{kind}_{ax}" for ax in AXES]


def per_motor(prefix: str, n: int) -> list[str]:
    return [f"{prefix}{i}" for i in range(1, n + 1)]


def torque_rates(columns) -> list[str] | None:
    """The rate columns the gyroscopic torques take from data with `columns`: the Euler-angle rates
    where present, else the body rates, else None (see the module docstring)."""
    have = set(columns)
    for rates in (schema.EULER_RATES, schema.BODY_RATES):
        if set(rates) <= have:
            return list(rates)
    return None


def per_run_gradient(values: np.ndarray, runs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time derivative along each run (central differences inside a run, one-sided at its ends)."""
    out = np.zeros_like(values)
    for r in np.unique(runs):
        idx = np.flatnonzero(runs == r)
        if len(idx) >= 2:
            out[idx] = np.gradient(values[idx], t[idx], axis=0)
    return out


#: the residuals whose healthy models `SecondaryVariables.fit` learns
LEARNED = ("r_omega", "r_eff")

_TRANSFORMS: dict = {}  # (state digest, frame digest) -> secondary variables, oldest first
_TRANSFORMS_KEPT = 16
_TRANSFORMS_LOCK = threading.Lock()


def _frame_digest(frame: pd.DataFrame) -> tuple:
    """What `SecondaryVariables.transform` reads of `frame` (every column but the labels, and the index:
    the result carries it) as a hashable digest."""
    cols = sorted(c for c in frame.columns if isinstance(c, str) and c not in schema.LABEL_COLUMNS)
    return frame_digest(frame, cols, index=True)


class SecondaryVariables(ParamsMixin):
    """Computes the paper's secondary variables (plus the residuals) from measured data.

    Parameters
    ----------
    params : HoverParams, optional
        Vehicle constants (Kf, Kt,c, Jr, the airframe); default Table 5 (`HoverParams()`).
    residuals : tuple of str
        The learned residuals `fit` identifies healthy models for: ``"r_omega"`` (the rotor-speed
        residual's `FittedMotorModel`) and ``"r_eff"`` (the effectiveness and trim residuals'
        `EffectivenessModel`); ``()`` learns nothing, the physics variables alone.
    causal : bool, default False
        Fit the effectiveness model in its causal mode (`EffectivenessModel.causal`): every variable
        at a sample then depends on that sample and the ones before it alone, and `stream` gives the
        same numbers one sample at a time (flight logs and live streams).

    Attributes
    ----------
    params_ : HoverParams
        The vehicle constants in use.
    motor_model_ : FittedMotorModel or None
        None when the data had no rotor speeds and voltages (or ``"r_omega"`` is not learned).
    effectiveness_ : EffectivenessModel or None
        None when the data had no rates and voltages, the fit failed (`fit_notes_` says why) or
        ``"r_eff"`` is not learned.
    rates_ : list of str or None
        The rate columns the gyroscopic torques read (`torque_rates` of the training data): the
        Euler-angle rates ``psi_dot, theta_dot, phi_dot`` or the body rates ``r, q, p``; None when the
        training data had neither.
    fit_notes_ : dict of str to str
        Why a learned model is absent, by variable.
    """

    _parameter_constraints = {"params": [None, Instance(HoverParams)], "residuals": [Instance(tuple), Instance(list)],
                              "causal": [bool]}
    _fitted_attribute = "motor_model_"
    _fit_hint = "call fit(healthy) first (or load one with from_bundle)"

    def __init__(self, params: HoverParams | None = None, residuals: tuple = LEARNED, causal: bool = False):
        self.params = params
        self.residuals = residuals
        self.causal = causal

    def fit(self, healthy: pd.DataFrame, y=None) -> SecondaryVariables:
        """Learn what needs learning from healthy data: the motor model of the rotor-speed residual and
        the effectiveness model. Returns self."""
        self._validate_params()
        unknown = sorted(set(self.residuals) - set(LEARNED))
        if unknown:
            raise QuadfddError(f"unknown learned residual(s) {unknown}; known: {list(LEARNED)}")
        self.params_ = self.params if self.params is not None else HoverParams()
        self.fit_notes_ = {}
        self.rates_ = torque_rates(healthy.columns)
        m = self.params_.n_motors
        self.motor_model_ = None
        if "r_omega" in self.residuals and all(c in healthy.columns for c in schema.rotor_speeds(m) + schema.voltages(m)):
            self.motor_model_ = FittedMotorModel(m).fit(healthy)
        self.effectiveness_ = None
        if "r_eff" in self.residuals and all(c in healthy.columns for c in schema.BODY_RATES + schema.voltages(m)):
            from quadfdd.model.effectiveness import EffectivenessModel

            try:
                self.effectiveness_ = EffectivenessModel(self.params_.airframe, causal=bool(self.causal)).fit(healthy)
            except QuadfddError as exc:
                self.fit_notes_["r_eff"] = str(exc)
        return self

    @property
    def free_flight(self) -> bool:
        """Whether the vehicle carries its weight (not a test stand): the trim residual applies."""
        self._check_fitted()
        return not self.params_.airframe.name.startswith("quanser")

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the settings and what `fit` learned (see `quadfdd.core.persist`)."""
        self._check_fitted()
        mm = self.motor_model_
        meta = {"params": params_to_dict(self.params_), "residuals": list(self.residuals), "causal": bool(self.causal),
                "motor_model_dt": None if mm is None else mm.dt_, "rates": self.rates_}
        arrays = {} if mm is None else {"motor_model/coef": mm.coef_}
        parts = {} if self.effectiveness_ is None else {"effectiveness": self.effectiveness_.to_bundle()}
        return nest(meta, arrays, parts)

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> SecondaryVariables:
        """Rebuild from `to_bundle` output, every value checked as `fit` leaves it."""
        from quadfdd.model.effectiveness import EffectivenessModel

        residuals, causal = tuple(meta["residuals"]), meta["causal"]
        if not (set(residuals) <= set(LEARNED) and isinstance(causal, bool)):
            raise QuadfddError(f"its secondary-variable settings residuals={list(residuals)}, causal={causal!r} "
                               "are not ones fit accepts")
        self = cls(params_from_dict(meta["params"]), residuals=residuals, causal=causal)
        self.params_, self.fit_notes_ = self.params, {}
        self.rates_ = _restored_rates(meta)
        self.effectiveness_ = None
        if "effectiveness" in meta:
            self.effectiveness_ = EffectivenessModel.from_bundle(*unnest("effectiveness", meta, arrays))
            if self.effectiveness_.airframe != self.params_.airframe or self.effectiveness_.causal != causal:
                raise QuadfddError("its effectiveness model was fitted for another airframe or mode than its "
                                   "secondary variables")
        if ("motor_model/coef" in arrays) != (meta["motor_model_dt"] is not None):
            raise QuadfddError("the healthy motor model is half there (its coefficients or its sampling period "
                               "is missing)")
        self.motor_model_ = None
        if "motor_model/coef" not in arrays:
            return self
        coef, dt = np.asarray(arrays["motor_model/coef"], dtype=float), meta["motor_model_dt"]
        # what `fit` guarantees: one stable first-order model per motor and a positive sampling period
        if coef.shape != (self.params_.n_motors, 3) or not np.all(np.isfinite(coef)):
            raise QuadfddError(f"the healthy motor model has shape {coef.shape} or non-finite values, "
                               f"expected ({self.params_.n_motors}, 3) finite numbers")
        problems = [f"motor {i + 1}'s {p}" for i, p in enumerate(map(coefficient_problem, coef)) if p]
        if problems:
            raise QuadfddError(f"the healthy motor model is no fit's: {problems[0]}")
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (np.isfinite(dt) and dt > 0):
            raise QuadfddError(f"the healthy motor model's sampling period is {dt!r}, not a positive number")
        self.motor_model_ = FittedMotorModel.from_fitted(coef, float(dt))
        return self

    @property
    def drop_yaw_body(self) -> bool:
        """Whether the yaw body torque is left out: identically zero when Jxx = Jyy."""
        self._check_fitted()
        jxx, jyy, _ = self.params_.airframe.inertia
        return abs(jxx - jyy) <= 1e-12 * max(jxx, jyy)

    def transform(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Secondary variables of every row of `frame`, same index (the object is not changed).

        The result is a pure function of the fitted state and the columns it reads, so it is kept for the
        last few inputs (`_TRANSFORMS_KEPT`): the Monte-Carlo harness diagnoses each dataset with several
        methods whose secondary variables are fitted alike on the same training data.
        """
        key = (self._state_digest(), _frame_digest(frame))
        with _TRANSFORMS_LOCK:
            hit = _TRANSFORMS.get(key)
        if hit is not None:
            return hit.copy()
        out = self._secondary(frame, compute=True)[0]
        with _TRANSFORMS_LOCK:
            _TRANSFORMS[key] = out.copy()
            while len(_TRANSFORMS) > _TRANSFORMS_KEPT:
                _TRANSFORMS.pop(next(iter(_TRANSFORMS)))
        return out

    def _state_digest(self) -> str:
        """sha256 of everything fitted or set that `transform` reads (constants, learned models)."""
        import dataclasses
        import hashlib
        import json

        self._check_fitted()
        meta, arrays = self.to_bundle()
        h = hashlib.sha256(json.dumps([dataclasses.asdict(self.params_), meta, list(self.residuals)],
                                      sort_keys=True, default=repr).encode())
        for name in sorted(arrays):
            h.update(name.encode())
            h.update(np.ascontiguousarray(arrays[name], dtype=float).tobytes())
        return h.hexdigest()

    def missing_reasons(self, frame: pd.DataFrame) -> dict:
        """Why each variable `transform` leaves out of `frame` is absent, by variable (or group) name."""
        return self._secondary(frame, compute=False)[1]

    def _secondary(self, frame: pd.DataFrame, compute: bool) -> tuple[pd.DataFrame | None, dict]:
        """(the variables if `compute`, the reasons for those absent): one pass decides both."""
        self._check_fitted()
        p, m = self.params_, self.params_.n_motors
        v_cols, w_cols = schema.voltages(m), schema.rotor_speeds(m)
        out: dict = {}
        missing: dict = {}
        have = set(frame.columns)
        if set(v_cols) <= have:
            if compute:
                tau_a = in_order_product(frame[v_cols].to_numpy(), aero_input_matrix(p).T)  # (as the scorer's core sums)
                out.update(zip(tau_names("a"), tau_a.T))
        else:
            missing["tau_a"] = f"needs the voltages {', '.join(v_cols)}"
        rates = self.rates_
        has_rates = rates is not None and set(rates) <= have
        if has_rates:
            tau_b = body_gyroscopic_torques(p, frame[rates].to_numpy()) if compute else None
            names = tau_names("b")
            for k, name in enumerate(names):
                if k == 0 and self.drop_yaw_body:
                    missing[name] = "identically zero when Jxx = Jyy"
                    continue
                if compute:
                    out[name] = tau_b[:, k]
        else:
            missing["tau_b"] = f"needs the rates {_rates_named(rates)}"
        if set(w_cols) <= have and has_rates:
            if compute:
                w = frame[w_cols].to_numpy()
                runs = frame[schema.RUN].to_numpy() if schema.RUN in have else np.zeros(len(frame))
                w_dot = per_run_gradient(w, runs, frame[schema.TIME].to_numpy())
                # the plant's own rotor torque (one implementation of the sign-sensitive erratum term)
                tau_r = rotor_gyroscopic_torques(p, frame[rates].to_numpy(), w, w_dot, RotorState.healthy(p, len(w)))
                out.update(zip(tau_names("r"), tau_r.T))
                out.update(zip(per_motor("h", m), (p.jr * w).T))
        else:
            missing["tau_r"] = f"needs the rotor speeds {', '.join(w_cols)} and the rates {_rates_named(rates)}"
        if self.motor_model_ is not None and set(w_cols + v_cols) <= have:
            if compute:
                resid = frame[w_cols].to_numpy() - self.motor_model_.predict(frame)
                out.update(zip(per_motor("r_omega", m), resid.T))
        else:
            missing["r_omega"] = "needs measured rotor speeds and voltages (and a fitted motor model)"
        c_cols = schema.commanded(m)
        if set(c_cols + v_cols) <= have:
            if compute:
                out.update(zip(per_motor("r_drive", m), (frame[v_cols].to_numpy() - frame[c_cols].to_numpy()).T))
        else:
            missing["r_drive"] = f"needs the commanded voltages {', '.join(c_cols)}"
        eff = self.effectiveness_
        if eff is not None and set(schema.BODY_RATES + eff.commands_) <= have:
            est = eff.estimate(frame) if compute else None
            # loss only: under "motor i changed" a torque deficit is explained as well by one motor losing as
            # by its opposite partner gaining, and a propeller or a motor does not gain effectiveness
            if eff.informative:
                if compute:
                    out.update(zip(per_motor("r_eff", m), np.maximum(0.0, 1.0 - est[per_motor("e", m)].to_numpy()).T))
            else:
                missing["r_eff"] = (
                    f"the allocation model explains only {np.mean(eff.r2_):.2f} of the healthy angular acceleration "
                    "at this rate (needs 0.2 with the airframe's signs): the trim residual speaks alone")
            if self.free_flight and compute:
                out.update(zip(per_motor("r_trim", m),
                               np.maximum(0.0, 1.0 - est[per_motor("e_trim", m)].to_numpy()).T))
        else:
            missing.setdefault("r_eff", "needs the body rates r, q, p and motor commands (and a fitted "
                                        "effectiveness model)")
        return (pd.DataFrame(out, index=frame.index) if compute else None), missing

    def stream(self) -> SecondaryStream:
        """The variables of one run fed in order, a chunk at a time (see `SecondaryStream`)."""
        self._check_fitted()
        return SecondaryStream(self)


def _rates_named(rates) -> str:
    if rates is None:
        return ("psi_dot, theta_dot, phi_dot or r, q, p, which the training data did not have "
                "(refit on data with rates)")
    return ", ".join(rates)


def _restored_rates(meta: dict) -> list[str] | None:
    """The `rates_` a bundle names; one clear error for a model saved before the columns were told apart."""
    if "rates" not in meta:
        raise OutdatedModelError("the model was saved by an older quadfdd, whose columns psi_dot, theta_dot, phi_dot "
                                 "held the body rates on flight logs (now r, q, p) and the Euler-angle rates in "
                                 "simulation; refit it on its training data")
    rates = meta["rates"]
    if rates is not None and list(rates) not in (schema.EULER_RATES, schema.BODY_RATES):
        raise QuadfddError(f"the model's rate columns {rates!r} are neither {schema.EULER_RATES} nor "
                           f"{schema.BODY_RATES}")
    return None if rates is None else list(rates)


class SecondaryStream:
    """The secondary variables of one run computed chunk by chunk, in order, for a causal scorer.

    `update` takes a mapping of column name -> 1-D array (the next chunk of consecutive samples) and
    returns the variables `SecondaryVariables.transform` gives for those rows: the aerodynamic and
    body gyroscopic torques and the drive residual (functions of the sample), and the effectiveness
    and trim residuals from the causal `EffectivenessStream` (its state carried across chunks). The
    rotor-level variables need the rotor speeds' history (derivatives, the motor model) and are not
    streamed: `streamable` lists what is.
    """

    def __init__(self, secondary: SecondaryVariables):
        self.secondary = secondary
        eff = secondary.effectiveness_
        if eff is not None and not eff.causal:
            raise QuadfddError("the effectiveness model is not causal: fit with SecondaryVariables(causal=True) "
                               "to score a stream")
        p = secondary.params_
        self._aero = aero_input_matrix(p).T
        self._eff = eff.stream() if eff is not None else None
        m = p.n_motors
        body = tau_names("b")[(1 if secondary.drop_yaw_body else 0):] if secondary.rates_ is not None else []
        names = tau_names("a") + body + per_motor("r_drive", m)
        if eff is not None:
            names += (per_motor("r_eff", m) if eff.informative else []) + (
                per_motor("r_trim", m) if secondary.free_flight else [])
        self.streamable = names

    def update(self, cols) -> dict:
        """Variables of the next chunk: `cols` maps column names to arrays of the chunk's samples."""
        sec, p = self.secondary, self.secondary.params_
        m = p.n_motors
        v = np.column_stack([cols[c] for c in schema.voltages(m)])
        out = dict(zip(tau_names("a"), in_order_product(v, self._aero).T))
        if sec.rates_ is not None:
            tau_b = body_gyroscopic_torques(p, np.column_stack([cols[c] for c in sec.rates_]))
            for k, name in enumerate(tau_names("b")):
                if not (k == 0 and sec.drop_yaw_body):
                    out[name] = tau_b[:, k]
        c_cols = schema.commanded(m)
        if all(c in cols for c in c_cols):
            vc = np.column_stack([cols[c] for c in c_cols])
            out.update(zip(per_motor("r_drive", m), (v - vc).T))
        eff = sec.effectiveness_
        if self._eff is not None and all(c in cols for c in eff.commands_):
            u = np.column_stack([cols[c] for c in eff.commands_])
            body = np.column_stack([cols[c] for c in schema.BODY_RATES])
            est = self._eff.update(cols[schema.TIME], body, u)
            if eff.informative:
                out.update(zip(per_motor("r_eff", m), np.maximum(0.0, 1.0 - est[:, :m]).T))
            if sec.free_flight:
                out.update(zip(per_motor("r_trim", m), np.maximum(0.0, 1.0 - est[:, 2 * m:3 * m]).T))
        return out
