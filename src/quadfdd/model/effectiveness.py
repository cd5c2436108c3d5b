"""Per-motor effectiveness from body rates and motor commands: the fine level for real vehicles.

Reads the body rates ``r, q, p`` (`schema.BODY_RATES`), what a gyro measures and a flight log carries
(the simulator logs them too); never the Euler-angle rates.

On a multirotor the prior model is the control-allocation map from motor commands to body torques,
and what an actuator fault changes is one motor's *effectiveness* e_i (1 healthy, 0.7 after a 30 %
loss). Flight logs carry body rates and motor commands, not terminal voltages or rotor speeds, so
this is the model the fine level can identify on them.

Model (identified from healthy data, `EffectivenessModel.fit`)::

    alpha_k(t) = g_k * sum_i A[k, i] e_i u_i^f(t) + c_k        k in (yaw, pitch, roll)

- ``alpha``: angular acceleration, the Savitzky–Golay derivative of the body rates (window
  `accel_window_s`, quadratic);
- ``u^f``: the commands through a first-order motor lag of time constant ``tau_`` (chosen from
  `LAG_GRID_S` by the fit where the log rate resolves it, else 0);
- ``A``: the airframe's allocation signs and arms (`Airframe.torque_matrix(1, 1)`: yaw −spin_i, pitch
  and roll the lever arms), so geometry fixes the signs and only the per-axis gains ``g_k`` and offsets
  ``c_k`` are identified, by least squares on healthy samples with no motor saturated.

**Tracking e_i (recursive least squares).** With the healthy model the torque deficit
y(t) = alpha − c − G u^f = G diag(u^f) (e − 1) is linear in e − 1. Three torque equations cannot
identify four effectivenesses (the collective direction is unobservable from attitude alone), so
the estimator is a bank of single-fault hypotheses (the structured-residual / GLR idea): for each
motor i a scalar recursive least squares with exponential forgetting (window `window_s`) estimates
delta_i under "only motor i changed", ê_i = 1 + delta_i, with standard deviation sqrt(1 / S_i) in units
of the healthy residual noise; S_i is the hypothesis' accumulated information. Excitation (manoeuvres,
disturbances, the start transient) makes S_i large; in a calm hover it stays small and ê_i uncertain.

**Trim (steady hover).** A free-flying vehicle in hover balances its weight and torques: with one
motor at effectiveness e_i the loop settles where e_i u_i ≈ u_i,healthy. The trim ratio
ê_trim,i = (ū_i,0 / ū_i) / median_j (ū_j,0 / ū_j) compares the commands' moving mean ū (window
`window_s`) with the healthy reference pattern ū_0 of the same vehicle; the median normalisation
removes a change of load or battery. It needs no excitation but assumes free flight (the Quanser stand
holds the weight, so trim says little there).

Which one speaks: both are computed. The fine level's ``fine="effectiveness"`` monitors the losses
r_eff_i = max(0, 1 − ê_i) (the RLS bank) when the healthy model is `informative` (it explains at
least `MIN_R2` of the angular acceleration with the airframe's signs: fast logs do, 10-20 Hz logs
differentiate the rates too coarsely; `benchmarks/flight_cv.py` sweeps `MIN_R2` over the shared logs),
and, on free-flying vehicles, r_trim_i = max(0, 1 − ê_trim,i). Only losses: under
"motor i changed" a torque deficit is explained as well by one motor losing as by its opposite
partner gaining, and a propeller or a motor does not gain effectiveness.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import LONGEST_WINDOW_S, Instance, Interval, Options, ParamsMixin
from quadfdd.core.ordered import in_order_product
from quadfdd.data.dataset import run_rows, sample_period
from quadfdd.vehicle.airframe import Airframe
from quadfdd.vehicle.motor import first_order_lag, linear_filter
from quadfdd.vehicle.params import airframe_from_dict, airframe_to_dict

AXES = schema.AXES
LAG_GRID_S = (0.0, 0.02, 0.035, 0.05, 0.08, 0.12)
#: a command within this share of the commands' observed range from its extremes counts as saturated
SATURATION_SHARE = 0.01
#: prior information of each hypothesis, as a share of one window's typical information
PRIOR_SHARE = 0.1
#: the RLS estimate speaks only when the healthy model explains this share of the angular
#: acceleration (mean over the axes) with the airframe's signs (every gain positive)
MIN_R2 = 0.2


def _require(frame, columns) -> None:
    """One error naming the columns of `columns` that `frame` lacks (Euler-angle rates do not stand in
    for the body rates)."""
    missing = [c for c in columns if c not in frame]
    if missing:
        note = " (r, q, p: the body rates, rad/s)" if set(missing) & set(schema.BODY_RATES) else ""
        raise QuadfddError(f"the effectiveness model needs the columns {', '.join(missing)}{note}")


def command_columns(frame, n_motors: int) -> list[str]:
    """The motor commands: commanded voltages ``Vc*`` where the data have them, else ``V*``."""
    vc = schema.commanded(n_motors)
    return vc if all(c in frame for c in vc) else schema.voltages(n_motors)


def angular_acceleration(rates: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    """Savitzky–Golay derivative (quadratic) of body rates (n, 3) sampled every `dt` s."""
    from scipy.signal import savgol_filter

    n = len(rates)
    w = max(5, int(round(window_s / dt)) | 1)
    if w > n:
        w = n if n % 2 else n - 1
    if w < 3:
        return np.gradient(rates, dt, axis=0) if n >= 2 else np.zeros_like(rates)
    return savgol_filter(rates, w, min(2, w - 1), deriv=1, delta=dt, axis=0)


def causal_derivative_filter(dt: float, window_s: float) -> np.ndarray:
    """FIR coefficients of the causal Savitzky–Golay derivative (quadratic fit of the last samples,
    its slope at the newest one): the derivative a live monitor can compute at each sample.

    scipy's ``savgol_coeffs(w, 2, deriv=1, delta=dt, pos=w - 1, use="conv")``, the same least-squares
    problem solved by the same LAPACK driver (gelsd), without importing scipy.signal."""
    w = max(5, int(round(window_s / dt)) | 1)
    x = np.arange(-(w - 1), 1, dtype=float)[::-1]  # sample offsets from the newest, in convolution order
    design = x ** np.arange(3, dtype=float).reshape(-1, 1)
    slope = np.zeros(3)
    slope[1] = 1.0 / dt
    return np.linalg.lstsq(design, slope, rcond=None)[0]


def fir_steady_state(b: np.ndarray) -> np.ndarray:
    """The state of FIR filter `b` after a long constant unit input (scipy's ``lfilter_zi(b, [1])``: the
    sums of the coefficients past each delay); times the first sample, it starts a filter as if that
    sample had always held."""
    return np.cumsum(np.asarray(b, dtype=float)[1:][::-1])[::-1]


def moving_mean(u: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    """Exponential moving mean of commands (n, m) over `window_s` seconds, the newest sample included,
    started at u[0]."""
    a = np.exp(-dt / window_s)
    return linear_filter([1 - a], [1.0, -a], u, (a * u[0])[None, :])[0]


def _runs(frame):
    if schema.RUN in frame:
        return [g for _, g in frame.groupby(schema.RUN, sort=False)]
    return [frame]


def _dt(run) -> float:
    return _dt_of(run[schema.TIME].to_numpy(dtype=float))


def _dt_of(t: np.ndarray) -> float:
    dt = sample_period(t)
    if dt is None:
        raise QuadfddError("the effectiveness model needs runs of at least two time-stamped samples")
    return dt


class EffectivenessModel(ParamsMixin):
    """Healthy allocation model of one vehicle and its per-motor effectiveness estimates.

    Parameters
    ----------
    airframe : Airframe
    window_s : float
        Memory (s) of the recursive estimates and of the trim's moving mean.
    accel_window_s : float
        Savitzky–Golay window (s) of the rate derivative.
    lag : float or "auto"
        Motor time constant (s), or chosen from `LAG_GRID_S` by the healthy fit.
    causal : bool, default False
        Causal estimates: the rate derivative from the past samples only (`causal_derivative_filter`)
        and the estimator's prior from the healthy fit, so that the estimate at a sample depends on
        that sample and the ones before it alone and a stream (`stream`) fed one sample at a time gives
        the same numbers as `estimate` on the whole run (flight logs and live streams). False: the
        centred derivative and a per-run prior (the simulated experiment).

    Attributes
    ----------
    gain_, offset_ : ndarray of shape (3,)
        g_k and c_k (yaw, pitch, roll).
    noise_ : ndarray of shape (3,)
        Healthy residual standard deviation of each axis (rad/s²).
    r2_ : ndarray of shape (3,)
        Share of the healthy angular acceleration the model explains, per axis.
    tau_ : float
    trim_ : ndarray of shape (n_motors,)
        Healthy mean command of each motor (the trim reference).
    dt_ : float
    commands_ : list of str
    """

    _parameter_constraints = {"airframe": [Instance(Airframe)], "window_s": [Interval(0, LONGEST_WINDOW_S, closed="right")],
                              "accel_window_s": [Interval(0, LONGEST_WINDOW_S, closed="right")], "lag": [Options("auto"), Interval(0, None)],
                              "causal": [bool]}
    _fitted_attribute = "gain_"
    _fit_hint = "call fit(healthy) first"

    def __init__(self, airframe, window_s: float = 1.0, accel_window_s: float = 0.05, lag="auto", causal=False):
        self.airframe = airframe
        self.window_s = window_s
        self.accel_window_s = accel_window_s
        self.lag = lag
        self.causal = causal

    # ---------------------------------------------------------------------------- fit
    def _acceleration(self, rates, dt):
        if self.causal:
            b = causal_derivative_filter(dt, self.accel_window_s)
            zi = fir_steady_state(b)[:, None] * rates[0][None, :]
            return linear_filter(b, [1.0], rates, zi)[0]
        return angular_acceleration(rates, dt, self.accel_window_s)

    def _unsaturated(self, u):
        lo, hi = self.u_range_
        span = max(hi - lo, 1e-12)
        return np.all((u > lo + SATURATION_SHARE * span) & (u < hi - SATURATION_SHARE * span), axis=1)

    def fit(self, healthy: pd.DataFrame) -> EffectivenessModel:
        """Identify the per-axis gains, offsets, lag and trim reference on healthy runs."""
        self._validate_params()
        m = self.airframe.n_motors
        _require(healthy, [schema.TIME, *schema.BODY_RATES, *schema.voltages(m)])
        self.commands_ = command_columns(healthy, m)
        runs = _runs(healthy)
        self.dt_ = _dt(runs[0])
        u_all = healthy[self.commands_].to_numpy(dtype=float)
        self.u_range_ = (float(np.min(u_all)), float(np.max(u_all)))
        alloc = self.airframe.torque_matrix(1.0, 1.0)
        grid = [float(self.lag)] if self.lag != "auto" else [t for t in LAG_GRID_S if t == 0 or t >= self.dt_]
        best = None
        # each run's acceleration, commands and step once: only the lag changes across the grid
        signals = []
        for run in runs:
            if len(run) >= 5:
                u = run[self.commands_].to_numpy(dtype=float)
                dt = _dt(run)
                alpha = self._acceleration(run[schema.BODY_RATES].to_numpy(dtype=float), dt)
                signals.append((alpha, u, dt, self._unsaturated(u)))
        for tau in grid:
            xs, ys = [], []
            for alpha, u, dt, keep in signals:
                uf = first_order_lag(u, dt, tau)[0]
                xs.append((uf @ alloc.T)[keep])
                ys.append(alpha[keep])
            if not xs or sum(len(x) for x in xs) < 10:
                raise QuadfddError("the effectiveness model needs at least 10 healthy samples with no motor saturated")
            x, y = np.vstack(xs), np.vstack(ys)
            gain, offset, resid = np.zeros(3), np.zeros(3), np.zeros_like(y)
            for k in range(3):
                design = np.column_stack([x[:, k], np.ones(len(x))])
                coef, *_ = np.linalg.lstsq(design, y[:, k], rcond=None)
                gain[k], offset[k] = coef
                resid[:, k] = y[:, k] - design @ coef
            sse = float(np.sum((resid / np.maximum(y.std(axis=0), 1e-12)) ** 2))
            if best is None or sse < best[0]:
                best = (sse, tau, gain, offset, resid, y)
        _, self.tau_, self.gain_, self.offset_, resid, y = best
        self.noise_ = np.maximum(resid.std(axis=0), 1e-9)
        var_y = np.maximum(y.var(axis=0), 1e-18)
        self.r2_ = 1.0 - resid.var(axis=0) / var_y
        self.trim_ = u_all.mean(axis=0)
        # the estimator's prior (causal mode): a tenth of a window of the healthy data's typical information
        g = self.gain_[:, None] * alloc
        incs = [np.einsum("nkm,k->nm", (g[None, :, :] * first_order_lag(u, dt, self.tau_)[0][:, None, :]) ** 2,
                          1.0 / self.noise_**2) for _, u, dt, _ in signals]
        lam = float(np.exp(-self.dt_ / self.window_s))
        self.prior_ = np.maximum(PRIOR_SHARE * np.median(np.vstack(incs), axis=0) / (1.0 - lam), 1e-12)
        return self

    @property
    def informative(self) -> bool:
        """Whether the allocation model explains the healthy angular acceleration well enough
        (`MIN_R2`, positive gains) for its recursive estimates to mean anything: low log rates
        (10-20 Hz) differentiate the rates too coarsely, and then only the trim speaks."""
        self._check_fitted()
        return bool(np.all(self.gain_ > 0) and np.mean(self.r2_) >= MIN_R2)

    # -------------------------------------------------------------------------- estimate
    def estimate(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Per row of `frame`: ê_i (RLS bank), its standard deviation, the trim estimate, saturation.

        Returns a frame with the same index and columns ``e1..en``, ``e_std1..n``, ``e_trim1..n``,
        ``sat1..n`` (bool: command at the healthy extremes).
        """
        self._check_fitted()
        m = self.airframe.n_motors
        _require(frame, [schema.TIME, *schema.BODY_RATES, *self.commands_])
        out = np.full((len(frame), 4 * m), np.nan)
        g = self.gain_[:, None] * self.airframe.torque_matrix(1.0, 1.0)
        w = 1.0 / self.noise_**2
        # the columns once as arrays, each run as the row positions of its samples (in frame order)
        times = frame[schema.TIME].to_numpy(dtype=float)
        rates_all = frame[schema.BODY_RATES].to_numpy(dtype=float)
        u_all = frame[self.commands_].to_numpy(dtype=float)
        for _, rows in run_rows(frame):
            if self.causal:
                out[rows] = self.stream().update(times[rows], rates_all[rows], u_all[rows])
                continue
            if len(rows) < 5:
                out[rows, :m], out[rows, m:2 * m], out[rows, 2 * m:3 * m] = 1.0, np.inf, 1.0
                out[rows, 3 * m:] = 0.0
                continue
            dt = _dt_of(times[rows])
            u = u_all[rows]
            alpha, uf = self._acceleration(rates_all[rows], dt), first_order_lag(u, dt, self.tau_)[0]
            y = alpha - self.offset_ - uf @ g.T                   # torque deficit (n, 3)
            lam = float(np.exp(-dt / self.window_s))
            # column i of G diag(u^f): the deficit a unit loss of motor i would make, (n, 3, m)
            cols = g[None, :, :] * uf[:, None, :]
            info_inc = np.einsum("nkm,k->nm", cols**2, w)           # Φ_iᵀ R⁻¹ Φ_i
            score_inc = np.einsum("nkm,k,nk->nm", cols, w, y)       # Φ_iᵀ R⁻¹ y
            # prior delta = 0 worth a tenth of a window of typical information: the first samples of a run,
            # before the estimate has seen any excitation, stay at "healthy" instead of dividing noise by ~0
            prior = PRIOR_SHARE * np.median(info_inc, axis=0) / (1.0 - lam)
            start = np.zeros((1, m))
            info = linear_filter([1.0], [1.0, -lam], info_inc, start)[0] + np.maximum(prior, 1e-12)
            score = linear_filter([1.0], [1.0, -lam], score_inc, start)[0]
            out[rows, :m] = 1.0 + score / info
            out[rows, m:2 * m] = np.sqrt(1.0 / info)
            ubar = moving_mean(u, dt, self.window_s)
            ratio = self.trim_ / np.maximum(np.abs(ubar), 1e-12)
            out[rows, 2 * m:3 * m] = ratio / np.median(ratio, axis=1, keepdims=True)
            lo, hi = self.u_range_
            span = max(hi - lo, 1e-12)
            out[rows, 3 * m:] = (u >= hi - SATURATION_SHARE * span) | (u <= lo + SATURATION_SHARE * span)
        names = estimate_names(m)
        res = pd.DataFrame(out, index=frame.index, columns=names)
        res[[f"sat{i}" for i in range(1, m + 1)]] = res[[f"sat{i}" for i in range(1, m + 1)]].astype(bool)
        return res

    def stream(self) -> EffectivenessStream:
        """A causal estimator fed a run's samples in order, a chunk at a time (``causal=True`` only)."""
        self._check_fitted()
        if not self.causal:
            raise QuadfddError("only a causal effectiveness model (causal=True) can be streamed")
        return EffectivenessStream(self)

    # ------------------------------------------------------------------- persistence
    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the fitted model (see `quadfdd.core.persist`), its airframe included."""
        self._check_fitted()
        meta = {"airframe": airframe_to_dict(self.airframe), "window_s": self.window_s, "accel_window_s": self.accel_window_s, "lag": self.lag, "tau": self.tau_,
                "dt": self.dt_, "commands": self.commands_, "u_range": list(self.u_range_),
                "causal": bool(self.causal)}
        arrays = {"gain": self.gain_, "offset": self.offset_, "noise": self.noise_, "r2": self.r2_, "trim": self.trim_,
                  "prior": self.prior_}
        return meta, arrays

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> EffectivenessModel:
        """Restore from `to_bundle`; values are checked (finite, positive noise, shapes)."""
        airframe = airframe_from_dict(meta["airframe"])
        self = cls(airframe, window_s=float(meta["window_s"]), accel_window_s=float(meta["accel_window_s"]),
                   lag=meta["lag"], causal=meta["causal"] is True)
        self.tau_, self.dt_ = float(meta["tau"]), float(meta["dt"])
        self.commands_ = [str(c) for c in meta["commands"]]
        self.u_range_ = tuple(float(v) for v in meta["u_range"])
        m = airframe.n_motors
        for name, shape in (("gain", (3,)), ("offset", (3,)), ("noise", (3,)), ("r2", (3,)), ("trim", (m,))):
            a = np.asarray(arrays[name], dtype=float)
            if a.shape != shape or not np.isfinite(a).all():
                raise ValueError(f"effectiveness array {name!r} must be {shape} and finite")
            setattr(self, f"{name}_", a)
        prior = np.asarray(arrays["prior"], dtype=float)
        if prior.shape != (m,) or not np.all(np.isfinite(prior)) or (prior <= 0).any():
            raise ValueError(f"effectiveness array 'prior' must be ({m},), finite and positive")
        self.prior_ = prior
        self._validate_params()  # the declared constraints (windows, lag), then what fit learned
        lo, hi = self.u_range_
        numbers = [self.tau_, self.dt_, lo, hi]
        if (not np.all(np.isfinite(numbers)) or (self.noise_ <= 0).any() or self.dt_ <= 0 or self.tau_ < 0
                or not lo < hi or len(self.commands_) != m):
            raise ValueError("effectiveness model values out of range")
        return self


def estimate_names(m: int) -> list[str]:
    """Columns of `EffectivenessModel.estimate`: e, e_std, e_trim, sat of each motor."""
    return [f"{p}{i}" for p in ("e", "e_std", "e_trim", "sat") for i in range(1, m + 1)]


class EffectivenessStream:
    """The causal effectiveness estimate of one run, fed its samples in order, a chunk at a time.

    Every recursion of `EffectivenessModel.estimate` (the rate derivative, the motor lag, the
    forgetting sums of the single-fault bank, the trim's moving mean) is a linear filter whose state
    is carried from chunk to chunk, so one sample at a time and the whole run at once give the same
    numbers. The filters start at the run's first sample as if it had held before (derivative 0).
    """

    def __init__(self, model: EffectivenessModel):
        self.model = model
        self._state = None

    def _start(self, t0_rates, u0, dt):
        mod = self.model
        self.dt = dt if dt is not None else mod.dt_
        self.b = causal_derivative_filter(self.dt, mod.accel_window_s)
        self.lam = float(np.exp(-self.dt / mod.window_s))
        self.a_bar = float(np.exp(-self.dt / mod.window_s))
        self.g = mod.gain_[:, None] * mod.airframe.torque_matrix(1.0, 1.0)
        self.w = 1.0 / mod.noise_**2
        self._state = {
            "deriv": fir_steady_state(self.b)[:, None] * t0_rates[None, :],
            "lag": np.asarray(u0, dtype=float)[None, :],
            "info": np.zeros((1, len(u0))),
            "score": np.zeros((1, len(u0))),
            "bar": (self.a_bar * u0)[None, :],
        }

    def update(self, t, rates, u) -> np.ndarray:
        """Estimates of the next chunk of consecutive samples: times (n,), rates (n, 3), commands (n, m) ->
        (n, 4 m) with the columns of `estimate_names`."""
        rates, u = np.asarray(rates, dtype=float), np.asarray(u, dtype=float)
        if self._state is None:
            # the sampling period: the model's (the log's rate); the stream's own jitter does not change it
            self._start(rates[0], u[0], None)
        st, mod, m = self._state, self.model, u.shape[1]
        alpha, st["deriv"] = linear_filter(self.b, [1.0], rates, st["deriv"])
        uf, st["lag"] = first_order_lag(u, self.dt, mod.tau_, st["lag"])
        # each sum over its terms in order (the motors, then the axes), not by BLAS or einsum: the arithmetic of
        # the scorer's compiled core (`sample_segment.effectiveness_rows`), bit for bit
        y = alpha - mod.offset_ - in_order_product(uf, self.g.T)
        info_inc, score_inc = np.zeros_like(uf), np.zeros_like(uf)
        for k in range(self.g.shape[0]):
            c = self.g[k] * uf
            info_inc += c * c * self.w[k]
            score_inc += c * self.w[k] * y[:, k:k + 1]
        info, st["info"] = linear_filter([1.0], [1.0, -self.lam], info_inc, st["info"])
        score, st["score"] = linear_filter([1.0], [1.0, -self.lam], score_inc, st["score"])
        info = info + mod.prior_
        ubar, st["bar"] = linear_filter([1 - self.a_bar], [1.0, -self.a_bar], u, st["bar"])
        ratio = mod.trim_ / np.maximum(np.abs(ubar), 1e-12)
        lo, hi = mod.u_range_
        span = max(hi - lo, 1e-12)
        sat = (u >= hi - SATURATION_SHARE * span) | (u <= lo + SATURATION_SHARE * span)
        out = np.empty((len(u), 4 * m))
        out[:, :m] = 1.0 + score / info
        out[:, m:2 * m] = np.sqrt(1.0 / info)
        out[:, 2 * m:3 * m] = ratio / np.median(ratio, axis=1, keepdims=True)
        out[:, 3 * m:] = sat
        return out
