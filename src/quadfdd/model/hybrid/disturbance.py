"""The part of the one-step residual that persists: an AR(1) model of what the hybrid model misses.

What neither the prior nor the terms explain (on the stand: a random torque from air flow and
cables) is not white when it is coloured: the residual acceleration a free run's model makes at
one sample then says something about the next ones. `ResidualAR` fits, per axis, the least-squares
AR(1) coefficient of the one-step residual acceleration on healthy runs,

    r[k] = (rate[k+1] - rate[k]) / dt - a_model[k],        r[k+1] ≈ φ r[k],

and a free run started at sample k0 adds the residual's conditional mean φ^(j+1) r[k0-1] to its
model's acceleration at step j (`HybridModel.simulate_free(disturbance=True)`): data available at the
start, nothing from inside the window. On the simulated stand (an Ornstein–Uhlenbeck torque with a
correlation time of 0.05 s, φ = e^(-dt/0.05) = 0.9608 at 500 Hz) the fit recovers φ to ~1e-3 from
true rates. From the derivative filter's rates the residual is mostly the filter's (coloured) noise:
its AR(1) forecast can make a free run worse. So each axis's coefficient is kept only when a
held-out test says it helps (`fit_residual_term`): fitted on one half of the training runs (alternate
runs), it must lower the other half's `FREE_RUN_S` free-run error from the residual, in both directions.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.term_fit import run_positions

#: horizon (s) of the held-out test's free runs (the README's free-run horizon)
FREE_RUN_S = 1.0


def one_step_residuals(frame, rates: np.ndarray, accel: np.ndarray, dt: float) -> np.ndarray:
    """Residual accelerations (n_rows, 3): the rates' forward difference minus the model's, NaN at each
    run's last row (no next sample)."""
    out = np.full(accel.shape, np.nan)
    for idx in run_positions(frame):
        out[idx[:-1]] = (rates[idx[1:]] - rates[idx[:-1]]) / dt - accel[idx[:-1]]
    return out


def residual_before(frame, starts: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """The residual at the sample before each start row (n_starts, 3); NaN where the start opens its run."""
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame))
    prev = np.maximum(starts - 1, 0)
    has_past = (starts >= 1) & (runs[prev] == runs[starts])
    return np.where(has_past[:, None], residuals[prev], np.nan)


def fit_residual_term(frame, residuals: np.ndarray, n_steps: int, dt: float, every: int = 25) -> ResidualAR:
    """`ResidualAR` on all of `frame`, each axis's coefficient zeroed unless it passes the held-out test.

    The test: fitted on one half of the runs (alternate runs), the forecast made at every `every`-th
    sample of the other half must lower the RMS over the next `n_steps` samples of the angle error the
    residual makes (``dt² Σ_j (n − j − ½) r[k0 + j]`` after n steps, the free run's integration), in
    both directions. It is the free run's error from the residual alone, at hundreds of starts (the
    free runs themselves, a few per run, are too few to tell a gain of a few percent).

    Parameters
    ----------
    residuals : ndarray of shape (n_rows, 3)
        The model's one-step residuals on `frame` (`one_step_residuals`).
    """
    pos = run_positions(frame)
    # short runs are tested over half their length, so that each holds many starts
    n_steps = min(n_steps, max(len(p) for p in pos) // 2)
    gains = []
    if len(pos) >= 2 and n_steps >= 1:
        for k in (0, 1):
            fit_runs, test_runs = pos[k::2], pos[1 - k::2]
            fit_rows = np.sort(np.concatenate(fit_runs))
            ar = ResidualAR().fit(frame.iloc[fit_rows], residuals[fit_rows])
            without, with_term = _residual_angle_errors(residuals, test_runs, ar.phi_, n_steps, dt, every)
            # no start in the held-out half (or a zero residual): no evidence, no term
            gains.append(np.where(without > 0, 1.0 - np.sqrt(with_term / np.where(without > 0, without, 1.0)), 0.0))
    model = ResidualAR().fit(frame, residuals)
    model.fitted_phi_ = model.phi_.copy()
    model.gains_ = np.array(gains) if gains else np.zeros((0, 3))
    model.kept_ = model.gains_.min(axis=0) > 0 if gains else np.zeros(3, dtype=bool)
    model.phi_ = np.where(model.kept_, model.phi_, 0.0)
    return model


def _residual_angle_errors(residuals, runs, phi, n_steps, dt, every) -> tuple:
    """Mean squared angle error per axis over starts and steps: (without the forecast, with it)."""
    n = np.arange(1, n_steps + 1)
    # forecast f_j = phi^(j+1) r[k0-1]; its angle after n steps: r[k0-1] * g(n)
    j = np.arange(n_steps)
    weights = np.clip(n[:, None] - j[None, :] - 0.5, 0.0, None)  # (n, j): zero where j >= n
    g = dt**2 * weights @ (phi[None, :] ** (j[:, None] + 1))    # (n_steps, 3)
    sums = np.zeros((2, 3))
    for idx in runs:
        r = residuals[idx]
        starts = np.arange(1, len(idx) - n_steps, every)
        if not len(starts) or not np.all(np.isfinite(r[:len(idx) - 1])):
            continue
        c = np.vstack([np.zeros((1, 3)), np.cumsum(r[:-1], axis=0)])             # c[i] = sum r[:i]
        d = np.vstack([np.zeros((1, 3)), np.cumsum(np.arange(len(r) - 1)[:, None] * r[:-1], axis=0)])
        end = starts[:, None] + n[None, :]                                        # (starts, n)
        s0 = c[end] - c[starts][:, None]                                          # sum_{j<n} r[k0+j]
        s1 = d[end] - d[starts][:, None] - starts[:, None, None] * s0             # sum_{j<n} j r[k0+j]
        e = dt**2 * ((n[None, :, None] - 0.5) * s0 - s1)
        forecast = r[starts - 1][:, None, :] * g[None]
        sums[0] += np.sum(e**2, axis=(0, 1))
        sums[1] += np.sum((e - forecast) ** 2, axis=(0, 1))
    return sums[0], sums[1]


class ResidualAR:
    """Per-axis AR(1) of a residual series, fitted by least squares within runs.

    Attributes
    ----------
    phi_ : ndarray of shape (3,)
        AR(1) coefficients (one per axis: yaw, pitch, roll), in [-1, 1].
    sigma_ : ndarray of shape (3,)
        Standard deviation of the residual (rad/s²).
    kept_ : ndarray of bool, shape (3,)
        Set by `fit_residual_term`: the axes whose coefficient passed the held-out test (the others are 0).
    fitted_phi_ : ndarray of shape (3,)
        Set by `fit_residual_term`: the coefficients before the test zeroed any.
    gains_ : ndarray of shape (n_folds, 3)
        Set by `fit_residual_term`: the held-out relative reduction of the free-run error per fold and axis.
    """

    def fit(self, frame, residuals: np.ndarray) -> ResidualAR:
        """Fit on `residuals` (n_rows, 3) of `frame`'s rows (NaN rows ignored). Returns self."""
        pairs = [(residuals[idx[:-1]], residuals[idx[1:]]) for idx in run_positions(frame) if len(idx) > 1]
        if not pairs:
            raise QuadfddError("the residual model needs runs of two samples or more")
        now = np.concatenate([p[0] for p in pairs])
        nxt = np.concatenate([p[1] for p in pairs])
        ok = np.isfinite(now).all(axis=1) & np.isfinite(nxt).all(axis=1)
        now, nxt = now[ok], nxt[ok]
        power = np.sum(now**2, axis=0)
        self.phi_ = np.clip(np.divide(np.sum(now * nxt, axis=0), power, out=np.zeros(3), where=power > 0), -1.0, 1.0)
        self.sigma_ = np.sqrt(np.mean(now**2, axis=0))
        return self

    def forecast(self, last: np.ndarray, n_steps: int) -> np.ndarray:
        """The residual's conditional mean over the next `n_steps` samples after `last` (n_windows, 3):
        shape (n_windows, n_steps, 3); rows of `last` holding NaN (no past sample) forecast zero."""
        last = np.where(np.isfinite(last), last, 0.0)
        powers = self.phi_[None, :] ** np.arange(1, n_steps + 1)[:, None]
        return last[:, None, :] * powers[None]

    def to_dict(self) -> dict:
        return {"phi": self.phi_.tolist(), "sigma": self.sigma_.tolist(),
                "kept": np.asarray(getattr(self, "kept_", np.abs(self.phi_) > 0)).tolist(),
                "fitted_phi": np.asarray(getattr(self, "fitted_phi_", self.phi_)).tolist(),
                "gains": np.asarray(getattr(self, "gains_", np.zeros((0, 3)))).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> ResidualAR:
        self = cls()
        self.phi_, self.sigma_ = np.asarray(d["phi"], dtype=float), np.asarray(d["sigma"], dtype=float)
        self.kept_ = np.asarray(d.get("kept", np.abs(self.phi_) > 0), dtype=bool)
        self.fitted_phi_ = np.asarray(d.get("fitted_phi", self.phi_), dtype=float)
        self.gains_ = np.asarray(d.get("gains", []), dtype=float).reshape(-1, 3)
        if self.phi_.shape != (3,) or self.sigma_.shape != (3,) or not np.all(np.abs(self.phi_) <= 1):
            raise QuadfddError("its residual model is damaged (needs three AR coefficients in [-1, 1])")
        return self
