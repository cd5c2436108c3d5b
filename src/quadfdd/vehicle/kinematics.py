"""Attitude kinematics: the body angular rates p, q, r from the ZYX Euler angles and their rates.

Angles (psi, theta, phi) are yaw, pitch, roll of the ZYX convention (the body frame reached by a yaw
psi about z, a pitch theta about the new y, a roll phi about the newest x). The body angular velocity
(p about the body x, q about y, r about z) is exactly

    p = phi_dot − psi_dot sin(theta)
    q = theta_dot cos(phi) + psi_dot sin(phi) cos(theta)
    r = −theta_dot sin(phi) + psi_dot cos(phi) cos(theta)

The two coincide only at level attitude (theta = phi = 0). Every array here is in the order of
`quadfdd.core.schema.AXES` (yaw, pitch, roll): angles (psi, theta, phi), Euler rates (psi_dot, theta_dot,
phi_dot), body rates (r, q, p), as `schema.EULER_RATES` and `schema.BODY_RATES`.
"""

from __future__ import annotations

import numpy as np


def body_rates(angles, euler_rates) -> np.ndarray:
    """Body rates (r, q, p) (rad/s) of shape (..., 3) from angles (psi, theta, phi) (rad) and their
    rates (psi_dot, theta_dot, phi_dot) (rad/s), both (..., 3)."""
    angles, euler_rates = np.asarray(angles, dtype=float), np.asarray(euler_rates, dtype=float)
    theta, phi = angles[..., 1], angles[..., 2]
    psi_dot, theta_dot, phi_dot = euler_rates[..., 0], euler_rates[..., 1], euler_rates[..., 2]
    yaw_share = psi_dot * np.cos(theta)
    p = phi_dot - psi_dot * np.sin(theta)
    q = theta_dot * np.cos(phi) + yaw_share * np.sin(phi)
    r = -theta_dot * np.sin(phi) + yaw_share * np.cos(phi)
    return np.stack([r, q, p], axis=-1)


def euler_rate_bound(theta, body_rate_sum, max_tan: float = 1e6) -> np.ndarray:
    """The largest |theta_dot| or |phi_dot| (rad/s) body rates with |p| + |q| + |r| at most `body_rate_sum`
    allow at pitch `theta` (rad): inverting `body_rates`, phi_dot = p + (q sin(phi) + r cos(phi)) tan(theta)
    and theta_dot = q cos(phi) − r sin(phi), so both are at most (|p| + |q| + |r|) max(1, |tan(theta)|)
    (`max_tan` caps |tan(theta)| near ±90°, where the roll allows any step)."""
    tan = np.minimum(np.abs(np.tan(np.asarray(theta, dtype=float))), max_tan)
    return np.asarray(body_rate_sum, dtype=float) * np.maximum(1.0, tan)


def attitude_quaternions(angles) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of shape (..., 4) of ZYX attitudes (psi, theta, phi) (rad), (..., 3)."""
    a = np.asarray(angles, dtype=float) / 2.0
    cy, sy, cp, sp, cr, sr = np.cos(a[..., 0]), np.sin(a[..., 0]), np.cos(a[..., 1]), np.sin(a[..., 1]), \
        np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def rotation_angle(a, b) -> np.ndarray:
    """The angle (rad, in [0, π]) of the rotation from attitude `a` to attitude `b`, ZYX angles (psi, theta,
    phi) of shape (..., 3): what the body must turn through, whatever the Euler angles' representation (the
    same attitude written with psi + π, π − theta, phi + π is at 0). The body rates bound it: it is at most
    the integral of |(p, q, r)| ≤ |p| + |q| + |r| over the interval."""
    qa, qb = attitude_quaternions(a), attitude_quaternions(b)
    dot = np.abs(np.sum(qa * qb, axis=-1))
    cross = np.sqrt(np.maximum(np.sum(qa * qa, axis=-1) * np.sum(qb * qb, axis=-1) - dot ** 2, 0.0))
    return 2.0 * np.arctan2(cross, dot)
