"""Output-error identification of the prior model's input matrix and the motor time constant.

The model is the prior model (paper Eq. 1-2) with the first-order motor the plant has: each
channel's angular acceleration is its gain times the channel's voltage combination, lagged by
the motor time constant τ_m,

    ψ̈ = g_ψ·s_ψ·v̄,  θ̈ = g_θ·s_θ·v̄,  φ̈ = g_φ·s_φ·v̄,  τ_m dv̄/dt = v − v̄,

with s the sign pattern of `prior_model` (rows of B divided by their magnitude), so that
g_ψ = |Kt,c|/Jzz, g_θ = Kf·l/Jyy and g_φ = Kf·l/Jxx. Optionally (``restoring=True``) each
channel gets a stiffness k (rad/s² per rad) and a constant c (rad/s²): a real stand's pendulum
moment and imbalance, which the paper's models do not have.

**Output error over windows (multiple shooting).** The closed-loop record is cut into consecutive
windows; each starts from the measured angles and rates at its first sample and is integrated
with the measured voltages alone; the residuals are predicted minus measured angles at every
sample. A free run of a double integrator drifts, so the windows stay short (0.5 s by default).

**Intervals.** Residuals within a window are strongly correlated (500 Hz samples of one smooth
error), so the textbook s²(JᵀJ)⁻¹ would be far too narrow. The covariance is the cluster-robust
sandwich (JᵀJ)⁻¹ (Σ_w J_wᵀ r_w r_wᵀ J_w) (JᵀJ)⁻¹ over windows, with Student-t quantiles on
n_windows − 1 degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize, stats

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.data.dataset import check_columns, runs_of, sample_period
from quadfdd.plant.prior import prior_model
from quadfdd.vehicle.motor import first_order_lag
from quadfdd.vehicle.params import HoverParams

GAINS = ("g_psi", "g_theta", "g_phi")
#: the paper's names of the gains (signed as in Table 5 / the B matrix)
PAPER_NAMES = {"g_psi": "Kt,c/Jzz", "g_theta": "Kf*l/Jyy", "g_phi": "Kf*l/Jxx"}
EXTRAS = ("k_psi", "k_theta", "k_phi", "c_psi", "c_theta", "c_phi")


def sign_pattern(params: HoverParams | None = None) -> np.ndarray:
    """Signs of the prior model's input matrix, rows (psi, theta, phi), shape (3, n_motors)."""
    _, b, _ = prior_model(params)
    rows = b[3:6]
    return rows / np.abs(rows).max(axis=1, keepdims=True)


def prior_gains(params: HoverParams | None = None) -> np.ndarray:
    """The gains (g_psi, g_theta, g_phi) of `params` (rad/s² per V): magnitudes of the rows of B."""
    _, b, _ = prior_model(params)
    return np.abs(b[3:6]).max(axis=1)


def step_mean(lag: np.ndarray, volts: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """Mean of the lagged voltage over each sample period, from its value at the period's start.

    Holding the start value over the step would make the motor half a step (1 ms at 500 Hz)
    faster than it is, and the fitted τ_m that much shorter.
    """
    if tau <= 0:
        return volts
    share = tau / dt * (1 - np.exp(-dt / tau))
    return volts + (lag - volts) * share


@dataclass
class Windows:
    """Free-run windows of one or more runs, arrays of shape (n_windows, n_steps + 1, ...)."""

    angles: np.ndarray  # measured angles (n_w, n_s + 1, 3)
    rates0: np.ndarray  # measured rates at each window start (n_w, 3)
    volts: np.ndarray  # measured voltages (n_w, n_s + 1, m)
    volts_lag_rows: list = field(default_factory=list)  # (run volts, row positions) per window
    dt: float = 0.002

    @property
    def n_windows(self) -> int:
        return self.angles.shape[0]


#: windows starting earlier in a run are left out: the motors' state at the run start is unknown
#: (the lag starts at the first voltage, the rig's rotors at whatever they were), ~5 motor time constants
SKIP_S = 0.25


def make_windows(frame: pd.DataFrame, horizon_s: float, n_motors: int = schema.N_MOTORS_QUAD,
                 dt: float | None = None, skip_s: float = SKIP_S) -> tuple[Windows, list]:
    """Consecutive windows of `horizon_s` in every run, and each run's (voltages, window starts).

    Windows start at multiples of the horizon from each run's start (as `quadfdd.model.hybrid.freerun`
    cuts them); those that start before `skip_s` are left out.
    """
    check_columns(frame, [schema.TIME] + schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors),
                  "the identification data")
    cols = schema.ANGLES + schema.EULER_RATES + schema.voltages(n_motors)
    if not np.all(np.isfinite(frame[cols].to_numpy(dtype=float))):
        raise QuadfddError("the identification data hold NaN or infinite values; drop or fill them first")
    if dt is None:
        dt = sample_period(frame)
    n_steps = int(round(horizon_s / dt))
    if n_steps < 1:
        raise QuadfddError(f"the horizon {horizon_s} s is shorter than one sample ({dt} s)")
    ang, r0, vol, runs = [], [], [], []
    for _, run in runs_of(frame):
        a = run[schema.ANGLES].to_numpy()
        r = run[schema.EULER_RATES].to_numpy()
        v = run[schema.voltages(n_motors)].to_numpy()
        starts = [s for s in range(0, len(run) - n_steps, n_steps) if s * dt >= skip_s - 1e-9]
        runs.append((v, starts, len(ang)))
        for s in starts:
            ang.append(a[s:s + n_steps + 1])
            r0.append(r[s])
            vol.append(v[s:s + n_steps + 1])
    if not ang:
        raise QuadfddError(f"no run is long enough for a window of {horizon_s} s; give longer runs or a shorter horizon")
    return Windows(np.array(ang), np.array(r0), np.array(vol), dt=dt), runs


def predict_windows(w: Windows, runs: list, gains, tau: float, signs: np.ndarray, stiffness=None,
                    offset=None, rates0=None) -> np.ndarray:
    """Free-run angles (n_windows, n_steps + 1, 3) of the lagged prior model over every window.

    The lagged voltage is a function of the voltages alone, so it runs along each whole run; a
    window takes its value at the window's start (no state of the body is needed for it).
    `rates0` (n_windows, 3) replaces the measured initial rates.
    """
    n_w, n_s1, _ = w.angles.shape
    drive = np.empty((n_w, n_s1, signs.shape[1]))
    for v, starts, first in runs:
        vl = step_mean(first_order_lag(v, w.dt, tau)[0], v, tau, w.dt)
        for j, s in enumerate(starts):
            drive[first + j] = vl[s:s + n_s1]
    accel = drive @ signs.T * np.asarray(gains)  # (n_w, n_s1, 3) accelerations from the motors
    if offset is not None:
        accel = accel + np.asarray(offset)
    return _integrate(w.angles[:, 0], w.rates0 if rates0 is None else rates0, accel, stiffness, w.dt)


def _integrate(angles0, rates0, accel, stiffness, dt) -> np.ndarray:
    """x'' = accel + k x from (angles0, rates0), accelerations held over each step (free_run's scheme)."""
    k = np.zeros(3) if stiffness is None else np.asarray(stiffness)
    angles = np.empty(accel.shape)
    angles[:, 0] = angles0
    rates = np.array(rates0, dtype=float)
    for j in range(accel.shape[1] - 1):
        acc = accel[:, j] + k * angles[:, j]
        angles[:, j + 1] = angles[:, j] + rates * dt + 0.5 * acc * dt**2
        rates = rates + acc * dt
    return angles


def fitted_initial_rates(w: Windows, pred: np.ndarray, stiffness=None) -> np.ndarray:
    """The initial rates (n_windows, 3) that best fit each window, given a prediction made with
    the measured ones: the free run is linear in its initial rate, so the least-squares rate is
    closed-form (variable projection of the multiple-shooting initial states)."""
    unit = _integrate(np.zeros((w.n_windows, 3)), np.ones((w.n_windows, 3)), np.zeros_like(pred), stiffness, w.dt)
    err = w.angles - pred
    delta = (unit * err).sum(axis=1) / (unit**2).sum(axis=1)
    return w.rates0 + delta


@dataclass
class Identification:
    """Identified parameters with their cluster-robust 95 % intervals.

    Attributes
    ----------
    names : list of str
        ``g_psi, g_theta, g_phi`` (rad/s²/V, magnitudes), ``tau_m`` (s), then the restoring terms.
    values, stderr : ndarray of shape (n_params,)
    ci95 : ndarray of shape (n_params, 2)
    horizon_s : float
    n_windows : int
    rms_deg : dict of str to float
        RMS free-run angle error over the windows at the optimum (degrees), per angle.
    signs : ndarray of shape (3, n_motors)
    """

    names: list
    values: np.ndarray
    stderr: np.ndarray
    ci95: np.ndarray
    horizon_s: float
    n_windows: int
    rms_deg: dict
    signs: np.ndarray

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    @property
    def gains(self) -> np.ndarray:
        return np.array([self[g] for g in GAINS])

    @property
    def restoring(self) -> bool:
        return "k_psi" in self.names

    def rows(self, reference: HoverParams | None = None) -> list[dict]:
        """One row per parameter: value, 95 % interval, and the reference (Table 5) value."""
        ref = dict(zip(GAINS, prior_gains(reference)))
        ref["tau_m"] = (reference or HoverParams()).tau_m
        out = []
        for k, name in enumerate(self.names):
            sign = -1.0 if name == "g_psi" else 1.0  # Kt,c/Jzz is negative in the paper's notation
            lo, hi = sorted(sign * self.ci95[k])
            row = {"parameter": PAPER_NAMES.get(name, name), "identified": sign * self.values[k],
                   "ci95_low": lo, "ci95_high": hi}
            if name in ref:
                row["table5"] = sign * ref[name]
                row["ratio"] = self.values[k] / ref[name]
            out.append(row)
        return out

    def to_params(self, base: HoverParams | None = None) -> HoverParams:
        """`base` (Table 5 by default) with Kf, Kt,c, tau_m and the inertias matching the gains.

        Only the ratios Kf·l/J and Kt,c/Jzz are identifiable from attitude data; the lever arm
        and Jzz stay `base`'s, kq follows g_psi, Kf follows the mean of g_theta·Jyy/l and
        g_phi·Jxx/l, and Jxx, Jyy are set so that each of the two gains is met exactly. With the
        restoring terms, their stiffness and offset per axis become the plant's
        (`HoverParams.restoring_stiffness`, `restoring_offset`).
        """
        base = base or HoverParams()
        af = base.airframe
        l_pitch, l_roll = np.abs(af.pitch_arm).max(), np.abs(af.roll_arm).max()
        g_psi, g_theta, g_phi = self.gains
        kf = 0.5 * (g_theta * af.jyy / l_pitch + g_phi * af.jxx / l_roll)
        inertia = (kf * l_roll / g_phi, kf * l_pitch / g_theta, af.jzz)
        from dataclasses import replace

        extra = {}
        if self.restoring:
            extra = {"restoring_stiffness": tuple(float(self[n]) for n in ("k_psi", "k_theta", "k_phi")),
                     "restoring_offset": tuple(float(self[n]) for n in ("c_psi", "c_theta", "c_phi"))}
        return base.with_(kf=float(kf), kq=float(g_psi * af.jzz), tau_m=float(self["tau_m"]),
                          airframe=replace(af, name=af.name, inertia=tuple(float(j) for j in inertia)), **extra)

    def to_dict(self) -> dict:
        return {"names": list(self.names), "values": self.values.tolist(), "stderr": self.stderr.tolist(),
                "ci95": self.ci95.tolist(), "horizon_s": self.horizon_s, "n_windows": self.n_windows,
                "rms_deg": self.rms_deg}


def identify(frame: pd.DataFrame, horizon_s: float = 0.5, restoring: bool = False,
             params: HoverParams | None = None, tau0: float = 0.05,
             initial_rates: str = "fit") -> Identification:
    """Fit the gains and τ_m (and the restoring terms) by output error over free-run windows.

    Parameters
    ----------
    frame : DataFrame
        Measured angles, rates and voltages (one or more runs), evenly sampled.
    horizon_s : float
        Window length (s).
    restoring : bool
        Also fit a stiffness and a constant acceleration per channel.
    params : HoverParams, optional
        Start values and the sign pattern (Table 5 by default).
    tau0 : float
        Start value of τ_m (s).
    initial_rates : {"fit", "measured"}
        ``"fit"``: each window's initial rates are fitted too (multiple shooting; closed form,
        `fitted_initial_rates`), since the derivative filter's rates lag the angles by ~10 ms and
        that error grows linearly over a window whatever the parameters. ``"measured"``: the
        filter's rates.

    Returns
    -------
    Identification
    """
    params = params or HoverParams()
    signs = sign_pattern(params)
    w, runs = make_windows(frame, horizon_s, params.n_motors)
    names = list(GAINS) + ["tau_m"] + (list(EXTRAS) if restoring else [])
    x0 = np.concatenate([prior_gains(params), [tau0], np.zeros(6 if restoring else 0)])
    lower = np.concatenate([np.full(3, 1e-6), [1e-3], np.full(6 if restoring else 0, -np.inf)])
    upper = np.concatenate([np.full(3, np.inf), [1.0], np.full(6 if restoring else 0, np.inf)])

    if initial_rates not in ("fit", "measured"):
        raise QuadfddError(f"initial_rates must be 'fit' or 'measured', got {initial_rates!r}")

    def residuals(p):
        k, c = (p[4:7], p[7:10]) if restoring else (None, None)
        pred = predict_windows(w, runs, p[:3], p[3], signs, k, c)
        if initial_rates == "fit":
            pred = predict_windows(w, runs, p[:3], p[3], signs, k, c, rates0=fitted_initial_rates(w, pred, k))
        return (pred - w.angles)[:, 1:].ravel()

    sol = optimize.least_squares(residuals, np.clip(x0, lower + 1e-9, upper - 1e-9), bounds=(lower, upper),
                                 x_scale="jac", diff_step=1e-4)
    if not sol.success:
        raise QuadfddError(f"the identification did not converge ({sol.message}); try another horizon")
    jac, r = sol.jac, sol.fun
    n_w = w.n_windows
    per = len(r) // n_w
    bread = np.linalg.pinv(jac.T @ jac)
    meat = np.zeros_like(bread)
    for k in range(n_w):
        s = jac[k * per:(k + 1) * per].T @ r[k * per:(k + 1) * per]
        meat += np.outer(s, s)
    cov = bread @ meat @ bread * n_w / max(n_w - 1, 1)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    q = stats.t.ppf(0.975, max(n_w - 1, 1))
    ci = np.column_stack([sol.x - q * se, sol.x + q * se])
    err = r.reshape(n_w, -1, 3)
    rms = {a: float(np.rad2deg(np.sqrt(np.mean(err[..., k] ** 2)))) for k, a in enumerate(schema.ANGLES)}
    return Identification(names, sol.x, se, ci, float(horizon_s), n_w, rms, signs)
