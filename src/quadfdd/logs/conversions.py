"""Unit and frame conversions shared by the flight-log readers."""

from __future__ import annotations

import numpy as np

#: rpm -> rad/s
RPM_TO_RAD_S = 2.0 * np.pi / 60.0


def quaternion_to_euler(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZYX Euler angles (yaw psi, pitch theta, roll phi; rad) of Hamilton quaternions q = (w, x, y, z).

    PX4's ``vehicle_attitude.q`` rotates body (FRD) to earth (NED) axes; its ZYX angles are the usual
    yaw, pitch and roll. The quaternions are normalised first; pitch is clipped into [-pi/2, pi/2].

    Parameters
    ----------
    q : array_like of shape (n, 4)

    Returns
    -------
    psi, theta, phi : ndarray of shape (n,)
        psi and phi in (-pi, pi], theta in [-pi/2, pi/2].
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    psi = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    theta = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    phi = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return psi, theta, phi


def continuous_angle(a: np.ndarray) -> np.ndarray:
    """Remove the 2·pi jumps of a wrapped angle (rad), NaN-tolerant, so a turn through ±180° stays smooth.

    The result starts in (-pi, pi] (whatever range the source used, e.g. ArduPilot's 0..360° yaw)
    and then moves continuously.
    """
    a = np.asarray(a, dtype=float)
    out = a.copy()
    ok = np.isfinite(a)
    if ok.any():
        un = np.unwrap(a[ok])
        first = un[0]
        out[ok] = un - 2.0 * np.pi * np.ceil((first - np.pi) / (2.0 * np.pi))
    return out


def nearest_turn(angle: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """`angle` shifted by the multiple of 2·pi that brings it nearest to `reference` (elementwise)."""
    angle = np.asarray(angle, dtype=float)
    return angle + 2.0 * np.pi * np.round((np.asarray(reference, dtype=float) - angle) / (2.0 * np.pi))


def pwm_to_unit(pwm: np.ndarray, pwm_min: float, pwm_max: float) -> np.ndarray:
    """Normalised motor command in [0, 1] from a PWM pulse width (µs): (pwm - min) / (max - min), clipped.

    A pulse of 0 (output disabled) and pulses below `pwm_min` (the disarmed value) give 0. A plain
    number gives a plain float (the message-by-message decoders call it per channel: numpy's
    scalar overhead would dominate reading a telemetry log).
    """
    if isinstance(pwm, (int, float)):
        return min(max((float(pwm) - pwm_min) / (pwm_max - pwm_min), 0.0), 1.0)
    pwm = np.asarray(pwm, dtype=float)
    return np.clip((pwm - pwm_min) / (pwm_max - pwm_min), 0.0, 1.0)


def tilt_angle(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Angle (rad) between the body z axis and the vertical for pitch `theta` and roll `phi` (ZYX)."""
    return np.arccos(np.clip(np.cos(theta) * np.cos(phi), -1.0, 1.0))
