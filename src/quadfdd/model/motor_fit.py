"""The fitted healthy motor model behind the rotor-speed residual: Omega[k+1] = a Omega[k] + b V[k] + c per motor.

Identified on healthy data (equation error, then output error) at the data's own rate; it is what
the healthy motors did, not the physics (`quadfdd.vehicle.motor.MotorLag` is the physical lag).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Interval, ParamsMixin
from quadfdd.data.dataset import frame_digest, run_rows, runs_of, sample_period


class FittedMotorModel(ParamsMixin):
    """Healthy discrete first-order model of each motor, Omega[k+1] = a Omega[k] + b V[k] + c, fitted on
    healthy data at the data's own rate and run in output-error form (driven by V alone).

    Parameters
    ----------
    n_motors : int
        Motors of the vehicle (columns V1..Vn, Omega1..Omegan).

    Attributes
    ----------
    coef_ : ndarray of shape (n_motors, 3)
        (a, b, c) per motor.
    dt_ : float
        Sampling period the model was fitted at (s).
    """

    _parameter_constraints = {"n_motors": [Interval(1, None, whole=True)]}
    _fitted_attribute = "coef_"
    _fit_hint = "call fit() on healthy data first"

    def __init__(self, n_motors: int = 4):
        self.n_motors = n_motors

    @classmethod
    def from_fitted(cls, coef: np.ndarray, dt: float) -> FittedMotorModel:
        """A model with learned state `coef` (n_motors, 3) and `dt` (s), e.g. read back from a bundle."""
        self = cls(n_motors=len(coef))
        self.coef_, self.dt_ = np.asarray(coef, dtype=float), float(dt)
        return self

    def fit(self, frame: pd.DataFrame, y=None) -> FittedMotorModel:
        """Fit (a, b, c) per motor on healthy `frame`; the same data fitted again reuse the first fit.

        The pipeline's variants (and the seeds' methods in `evaluate`) fit the same training runs
        many times: the fit is a pure function of the time, run, voltage and rotor-speed columns,
        so it is kept for the last few distinct training sets (`_FITS`, keyed by their digest).
        """
        self._validate_params()
        n_motors = self.n_motors
        key = _digest(frame, n_motors)
        if key in _FITS:
            coef, dt = _FITS[key]
            self.coef_, self.dt_ = coef.copy(), dt
            return self
        self._fit(frame)
        _FITS[key] = (self.coef_.copy(), self.dt_)
        while len(_FITS) > _FITS_KEPT:
            _FITS.pop(next(iter(_FITS)))
        return self

    def _fit(self, frame: pd.DataFrame) -> None:
        n_motors = int(self.n_motors)
        v_cols, w_cols = schema.voltages(n_motors), schema.rotor_speeds(n_motors)
        dt = sampling_period(frame)
        coefs = []
        for i in range(n_motors):
            rows_x, rows_y = [], []
            for _, run in runs_of(frame):
                w, v = run[w_cols[i]].to_numpy(), run[v_cols[i]].to_numpy()
                rows_x.append(np.column_stack([w[:-1], v[:-1], np.ones(len(w) - 1)]))
                rows_y.append(w[1:])
            x, y = np.vstack(rows_x), np.concatenate(rows_y)
            coef, *_ = np.linalg.lstsq(x, y, rcond=None)
            coef = _output_error_fit(frame, v_cols[i], w_cols[i], coef)
            problem = coefficient_problem(coef)
            if problem:
                raise QuadfddError(f"the healthy motor model of motor {i + 1} {problem}; the training data may not be "
                                   "healthy or the rotor speeds are not measured")
            coefs.append(coef)
        self.coef_, self.dt_ = np.array(coefs), dt

    def predict(self, frame: pd.DataFrame) -> np.ndarray:
        """Predicted rotor speeds (n_rows, n_motors), each run started at its first measured speed."""
        self._check_fitted()
        n = len(self.coef_)
        dt = sampling_period(frame)
        if not np.isclose(dt, self.dt_, rtol=1e-3):
            raise QuadfddError(f"the data are sampled every {dt:g} s but the motor model was fitted at "
                               f"{self.dt_:g} s; resample the data or refit")
        v_cols, w_cols = schema.voltages(n), schema.rotor_speeds(n)
        out = np.empty((len(frame), n))
        v_all, w_all = frame[v_cols].to_numpy(), frame[w_cols].to_numpy()
        for _, rows in run_rows(frame):  # where each run's rows stand, sorted or not
            v, w0 = v_all[rows], w_all[rows[0]]
            for i in range(n):
                out[rows, i] = _simulate_motor(self.coef_[i], v[:, i], w0[i])
        return out


_FITS: dict = {}  # digest of a training set -> (coef, dt), oldest first
_FITS_KEPT = 8


def _digest(frame: pd.DataFrame, n_motors: int) -> tuple:
    """What `FittedMotorModel.fit` reads of `frame`, as a hashable digest (`io.dataset.frame_digest`)."""
    cols = [c for c in (schema.TIME, schema.RUN, *schema.voltages(n_motors), *schema.rotor_speeds(n_motors))
            if c in frame.columns]
    return (n_motors, *frame_digest(frame, cols))


def _simulate_motor(coef, v, w0):
    """Ω[k+1] = a Ω[k] + b V[k] + c from Ω[0] = w0, driven by V alone."""
    from scipy.signal import lfilter

    a, b, c = coef
    u = b * v[:-1] + c
    zi = np.array([a * w0])
    return np.concatenate([[w0], lfilter([1.0], [1.0, -a], u, zi=zi)[0]])


def _output_error_fit(frame, v_col, w_col, start):
    """Refine (a, b, c) so that the simulated speed, driven by V alone, fits the measured one.

    The equation-error start is biased by the noise on the measured Ω it regresses on; the
    output-error fit is what the residual uses, so it is what should be fitted."""
    from scipy.optimize import least_squares

    runs = [(run[v_col].to_numpy(), run[w_col].to_numpy()) for _, run in runs_of(frame)]

    def resid(coef):
        if not 0 <= coef[0] < 1:
            return np.full(sum(len(w) for _, w in runs), 1e6)
        return np.concatenate([_simulate_motor(coef, v, w[0]) - w for v, w in runs])

    start = np.clip(start, [0.0, -np.inf, -np.inf], [0.999999, np.inf, np.inf])
    return least_squares(resid, start, x_scale=np.abs(start) + 1e-6).x


def coefficient_problem(coef) -> str:
    """What makes one motor's (a, b, c) of w[k+1] = a w[k] + b v[k] + c no healthy motor ("" for none): a
    pole outside [0, 1) (not stable), or a rotor that does not speed up with its voltage (b <= 0)."""
    a, b, _ = (float(x) for x in coef)
    if not 0 <= a < 1:
        return f"is not stable (a = {a:.3f}, outside [0, 1))"
    if not b > 0:
        return f"does not speed the rotor up with its voltage (b = {b:.3g})"
    return ""


def sampling_period(frame: pd.DataFrame) -> float:
    if schema.TIME not in frame.columns:
        raise QuadfddError("the data have no time column 't'; it is needed for rotor dynamics")
    dts = [np.diff(run[schema.TIME].to_numpy()) for _, run in runs_of(frame)]
    dts = np.concatenate([d for d in dts if len(d)] or [np.empty(0)])
    if len(dts) == 0 or np.any(dts <= 0):
        raise QuadfddError("time must increase within every run (and each run needs two samples or more)")
    dt = sample_period(frame)
    if np.max(np.abs(dts - dt)) > 1e-3 * dt + 1e-9:
        raise QuadfddError("samples are not evenly spaced in time; resample the data onto one time base first")
    return dt
