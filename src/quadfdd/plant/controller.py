"""The stand's attitude controller: LQR on the prior model about the base voltage."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from quadfdd.core.errors import QuadfddError
from quadfdd.plant.prior import prior_model
from quadfdd.vehicle.params import HoverParams

QUANSER_Q = (500.0, 350.0, 350.0, 0.0, 20.0, 20.0)
QUANSER_R = 0.01


def lqr_law(v_base, feedback, v_min, v_max):
    """The control law V = clip(v_base + K (x_ref − x̂)) from the feedback K (x_ref − x̂); elementwise, so
    numpy runs it over arrays and numba compiles it for the closed loop."""
    return np.minimum(np.maximum(v_base + feedback, v_min), v_max)


@dataclass(frozen=True)
class LQRController:
    """State feedback V = v_base + K (x_ref - x_hat), saturated, with K from the continuous LQR.

    Attributes
    ----------
    q : tuple of 6 floats
        State weights on [psi, theta, phi, psi_dot, theta_dot, phi_dot] (Quanser's default).
    r : float
        Input weight (times the identity).
    setpoint : tuple of 3 floats
        Desired (psi, theta, phi) in rad; the paper's operating point is 0.3 deg on each.
    """

    q: tuple = QUANSER_Q
    r: float = QUANSER_R
    setpoint: tuple = tuple(np.deg2rad([0.3, 0.3, 0.3]))

    def gain(self, params: HoverParams) -> np.ndarray:
        """LQR gain K of shape (n_motors, 6)."""
        if len(self.q) != 6:
            raise QuadfddError(f"LQR state weights need 6 entries, got {len(self.q)}")
        if len(self.setpoint) != 3:
            raise QuadfddError(f"the setpoint needs 3 angles (psi, theta, phi), got {len(self.setpoint)}")
        a, b, _ = prior_model(params)
        rr = self.r * np.eye(b.shape[1])
        p = solve_continuous_are(a, b, np.diag(self.q), rr)
        return np.linalg.solve(rr, b.T @ p)

    def poles(self, params: HoverParams) -> np.ndarray:
        """Poles (1/s) of the loop closed on the prior model it is designed on, eig(A − B K)."""
        a, b, _ = prior_model(params)
        return np.linalg.eigvals(a - b @ self.gain(params))

    def command(self, params: HoverParams, x_hat, x_ref=None, gain=None) -> np.ndarray:
        """The control law, the one every closed loop uses: V = clip(v_base + (x_ref − x̂) Kᵀ).

        Parameters
        ----------
        x_hat : ndarray of shape (n_runs, 6)
            Estimated state [angles, rates].
        x_ref : ndarray of shape (6,) or (n_runs, 6), optional
            Reference state (default `reference()`).
        gain : ndarray of shape (n_motors, 6), optional
            A precomputed `gain(params)` (it solves a Riccati equation: compute it once per loop).
        """
        k = self.gain(params) if gain is None else gain
        ref = self.reference() if x_ref is None else x_ref
        return lqr_law(params.v_base, (ref - x_hat) @ k.T, params.v_min, params.v_max)

    def reference(self) -> np.ndarray:
        """The reference state [setpoint, 0, 0, 0]."""
        return np.concatenate([np.asarray(self.setpoint, dtype=float), np.zeros(3)])
