"""The paper's prior model (Eq. 1-2): aerodynamic torques only, thrust and drag proportional to voltage.

A stand with a restoring moment (`HoverParams.restoring_stiffness`, `restoring_offset`: the measured
rig) adds its linear stiffness to A and its constant to the affine term `prior_offset`; Table 5 has
neither, and the model is the paper's.
"""

from __future__ import annotations

import numpy as np

from quadfdd.vehicle.params import HoverParams

#: state names in order: yaw, pitch, roll, and their Euler-angle rates (the stand model is written in them)
STATE = ("psi", "theta", "phi", "psi_dot", "theta_dot", "phi_dot")


def aero_input_matrix(params: HoverParams) -> np.ndarray:
    """Aerodynamic torque per motor volt at steady state, rows (yaw, pitch, roll).

    Returns
    -------
    M : ndarray of shape (3, n_motors)
        Yaw row Kt,c·(±1) by spin direction, pitch and roll rows Kf times the lever arms.
    """
    return params.airframe.torque_matrix(params.kf, params.kq)


def prior_model(params: HoverParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State-space matrices (A, B, C) of the prior model, computed from the parameters.

    State x = [psi, theta, phi, psi_dot, theta_dot, phi_dot], input u = [V1..Vn], output the angles:
    ẋ = A x + B u + `prior_offset`.

    Returns
    -------
    A : ndarray of shape (6, 6)
    B : ndarray of shape (6, n_motors)
    C : ndarray of shape (3, 6)
    """
    params = params or HoverParams()
    af = params.airframe
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, :3] = np.diag(params.restoring_stiffness)
    B = np.zeros((6, params.n_motors))
    B[3:] = aero_input_matrix(params) / np.array([af.jzz, af.jyy, af.jxx])[:, None]
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    return A, B, C


def prior_offset(params: HoverParams | None = None) -> np.ndarray:
    """The prior model's constant term, shape (6,): the stand's restoring offset in the accelerations."""
    params = params or HoverParams()
    return np.concatenate([np.zeros(3), np.asarray(params.restoring_offset, dtype=float)])
