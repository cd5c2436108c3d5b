"""Free-run attitude prediction: integrate a model's angular accelerations from measured voltages.

Each run is cut into consecutive windows of `horizon_s`. A window starts from the angles and rates
at its first sample (measured, or the simulator's true ones) and is integrated with the measured
voltages alone (held over each sample, as the drive holds them), never corrected by later
measurements. All windows of all runs step together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.data.dataset import check_columns

PRED = [f"{a}_pred" for a in schema.ANGLES]


@dataclass
class FreeRun:
    """Predicted attitude over free-run windows.

    Attributes
    ----------
    rows : ndarray of int, shape (n_windows, n_steps + 1)
        Positions (``iloc``) in the frame of the samples each window covers; column 0 is the start.
    angles : ndarray of shape (n_windows, n_steps + 1, 3)
        Predicted (psi, theta, phi), rad.
    dt : float
        Sample period (s).
    """

    rows: np.ndarray
    angles: np.ndarray
    dt: float

    @property
    def horizon_s(self) -> float:
        return (self.rows.shape[1] - 1) * self.dt

    def errors(self, frame: pd.DataFrame, truth=None) -> np.ndarray:
        """Predicted minus reference angles, shape (n_windows, n_steps + 1, 3).

        The reference is `truth` (three column names), by default the true angles when the frame
        has them, else the measured ones.
        """
        cols = truth or (schema.true_of(schema.ANGLES) if set(schema.true_of(schema.ANGLES)) <= set(frame.columns)
                         else schema.ANGLES)
        ref = frame[list(cols)].to_numpy()[self.rows]
        return self.angles - ref

    def rms_error(self, frame: pd.DataFrame, truth=None) -> dict[str, float]:
        """RMS angle error (rad) over all windows and steps, per angle."""
        err = self.errors(frame, truth)
        return {a: float(np.sqrt(np.mean(err[..., k] ** 2))) for k, a in enumerate(schema.ANGLES)}

    def to_frame(self) -> pd.DataFrame:
        """One row per window and step: window, step, row (frame position), psi_pred, theta_pred, phi_pred."""
        n_w, n_s = self.rows.shape
        data = {"window": np.repeat(np.arange(n_w), n_s), "step": np.tile(np.arange(n_s), n_w),
                "row": self.rows.ravel()}
        data.update({name: self.angles[..., k].ravel() for k, name in enumerate(PRED)})
        return pd.DataFrame(data)


def window_rows(frame: pd.DataFrame, n_steps: int) -> np.ndarray:
    """Frame positions of consecutive windows of ``n_steps + 1`` samples within each run."""
    runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame))
    out = []
    for r in pd.unique(runs):
        idx = np.flatnonzero(runs == r)
        for start in range(0, len(idx) - n_steps, n_steps):
            out.append(idx[start:start + n_steps + 1])
    if not out:
        raise QuadfddError(f"no run is long enough for a free run of {n_steps} samples; give longer runs "
                           "or a shorter horizon")
    return np.array(out)


def start_columns(frame: pd.DataFrame, start: str) -> list[str]:
    """The columns a free run starts from: the measured angles and rates, or (``"true"``) the simulator's."""
    if start not in ("measured", "true"):
        raise QuadfddError(f"start must be 'measured' or 'true', got {start!r}")
    initial = schema.ANGLES + schema.EULER_RATES
    if start == "true":
        initial = schema.true_of(initial)
        check_columns(frame, initial, "the data (start='true' needs the simulator's true angles and rates)")
    return initial


def free_run(frame: pd.DataFrame, rows: np.ndarray, dt: float, accel_static, accel_series: np.ndarray,
             n_motors: int = schema.N_MOTORS_QUAD, initial=None, extra=None) -> FreeRun:
    """Integrate the angles over each window of `rows`.

    Parameters
    ----------
    frame : DataFrame
        Measured angles, rates and voltages.
    rows : ndarray of int, shape (n_windows, n_steps + 1)
    dt : float
    accel_static : callable ``(angles (n_windows, 3), rates (n_windows, 3), volts (n_windows, m)) -> (n_windows, 3)``
        The model's angular accelerations (psi, theta, phi) from the predicted angles and rates and
        the measured voltages.
    accel_series : ndarray of shape (n_rows, 3)
        Accelerations of the model's dynamic terms, precomputed along each run from the voltages.
    n_motors : int
    initial : list of 6 str, optional
        Columns of the initial angles and rates (the measured ones by default).
    extra : ndarray of shape (n_windows, n_steps, 3), optional
        Accelerations added at each step of each window (a residual forecast made at its start).
    """
    volts = frame[schema.voltages(n_motors)].to_numpy()
    start = frame[list(initial or schema.ANGLES + schema.EULER_RATES)].to_numpy()[rows[:, 0]]
    angles0, rates = start[:, :3], start[:, 3:]
    angles = np.empty(rows.shape + (3,))
    angles[:, 0] = angles0
    for k in range(rows.shape[1] - 1):
        a = accel_static(angles[:, k], rates, volts[rows[:, k]]) + accel_series[rows[:, k]]
        if extra is not None:
            a = a + extra[:, k]
        # exact for accelerations held over the step (the prior model's zero-order hold)
        angles[:, k + 1] = angles[:, k] + rates * dt + 0.5 * a * dt**2
        rates = rates + a * dt
    return FreeRun(rows, angles, dt)
