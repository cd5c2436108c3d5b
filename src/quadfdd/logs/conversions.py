"""Unit and frame conversions shared by the flight-log readers."""

from __future__ import annotations

import math

import numpy as np

#: rpm -> rad/s
RPM_TO_RAD_S = 2.0 * np.pi / 60.0
_TWO_PI = 2.0 * np.pi


def quaternion_to_euler(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZYX Euler angles (yaw psi, pitch theta, roll phi; rad) of Hamilton quaternions q = (w, x, y, z).

    PX4's ``vehicle_attitude.q`` rotates body (FRD) to earth (NED) axes; its ZYX angles are the usual
    yaw, pitch and roll. The quaternions are normalised first; pitch is clipped into [-pi/2, pi/2].

    One quaternion given as a list or tuple of four plain numbers gives three plain floats (the live
    stream converts one per message: numpy's overhead on one row would be most of its cost), computed by
    `math` in the same operations: equal to the array path to the last bit or two (libm beside numpy's
    vectorised arctan2 and arcsin), far below the float32 the quaternion crossed the link in.

    Parameters
    ----------
    q : array_like of shape (n, 4), or a list or tuple of 4 numbers

    Returns
    -------
    psi, theta, phi : ndarray of shape (n,), or floats
        psi and phi in (-pi, pi], theta in [-pi/2, pi/2].
    """
    if isinstance(q, (list, tuple)) and len(q) == 4 and isinstance(q[0], (int, float)):
        w, x, y, z = q
        w, x, y, z = float(w), float(x), float(y), float(z)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / norm, x / norm, y / norm, z / norm
        s = 2.0 * (w * y - z * x)  # clipped as min(max(s, -1), 1) clips it (NaN passes), without the two calls
        return (math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
                math.asin(-1.0 if s < -1.0 else (1.0 if s > 1.0 else s)),
                math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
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
    """`angle` shifted by the multiple of 2·pi that brings it nearest to `reference` (elementwise); two
    plain floats give a plain float, bit for bit the array path's (both round half to even)."""
    if type(angle) is float and type(reference) is float:
        return angle + _TWO_PI * round((reference - angle) / _TWO_PI)
    angle = np.asarray(angle, dtype=float)
    return angle + 2.0 * np.pi * np.round((np.asarray(reference, dtype=float) - angle) / (2.0 * np.pi))


def pwm_to_unit(pwm: np.ndarray, pwm_min: float, pwm_max: float) -> np.ndarray:
    """Normalised motor command in [0, 1] from a PWM pulse width (µs): (pwm - min) / (max - min), clipped.

    A pulse of 0 (output disabled) and pulses below `pwm_min` (the disarmed value) give 0. A plain
    number gives a plain float, a tuple of plain numbers (one message's channels) a list of them (the
    message-by-message decoders: numpy's scalar overhead would dominate reading a telemetry log), by the
    array path's arithmetic.
    """
    if isinstance(pwm, (int, float)):
        return min(max((float(pwm) - pwm_min) / (pwm_max - pwm_min), 0.0), 1.0)
    if type(pwm) is tuple:  # clipped as min(max(u, 0), 1) clips (NaN and -0.0 pass), without its two calls
        span = pwm_max - pwm_min
        return [0.0 if (u := (float(p) - pwm_min) / span) < 0.0 else (1.0 if u > 1.0 else u) for p in pwm]
    pwm = np.asarray(pwm, dtype=float)
    return np.clip((pwm - pwm_min) / (pwm_max - pwm_min), 0.0, 1.0)


def tilt_angle(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Angle (rad) between the body z axis and the vertical for pitch `theta` and roll `phi` (ZYX)."""
    return np.arccos(np.clip(np.cos(theta) * np.cos(phi), -1.0, 1.0))
