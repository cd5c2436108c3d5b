"""Attitude samples the body rates cannot have produced: damaged samples, set aside.

An attitude estimate integrates the gyro: between two of its samples the roll and pitch angles move by what
the body rates allow, at most (|p| + |q| + |r|) max(1, |tan θ|) rad/s (the Euler kinematics:
`quadfdd.vehicle.kinematics.euler_rate_bound`). A DataFlash or ULog message has no checksum: a
damaged one can hold a finite, physically possible angle that no motion produced (an unchecked byte of the
roll turned a level hover into 56° for two samples, with the gyro at 0.1 rad/s; the loss-of-control rule
read it as a flip). A roll or pitch sample is set aside (NaN, bridged by the time base as missing: its rows
marked repaired) when its step from the last sample kept exceeds `STEP_MARGIN` times what the largest rate
about that interval allows, plus `STEP_FLOOR_RAD` (the estimator's corrections, the rates' own sampling).
A step the rates do not explain that stays longer than `RESET_S` is kept: an estimator reset or a gap, not a
damaged sample, and said in a note. Yaw is left alone: estimators reset it (a compass or a lane switch).

A pitch (or pitch setpoint) beyond ±90° is no ZYX Euler angle any estimator or controller writes
(`PITCH_LIMIT_RAD`; roll and yaw are unwrapped by the readers, so they have no such bound): set aside too.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.vehicle.kinematics import euler_rate_bound

#: a step allowed up to this many times what the largest nearby rate explains ...
STEP_MARGIN = 3.0
#: ... plus this (rad): the estimator's own corrections and the rates' sampling between two samples
STEP_FLOOR_RAD = math.radians(5.0)
#: a step the rates do not explain that lasts longer than this (s) is kept (a reset or a gap)
RESET_S = 1.0
#: the ZYX pitch lies in [-90°, 90°]: beyond this (rad; half a degree for a logged value's rounding) it is damaged
PITCH_LIMIT_RAD = math.pi / 2 + math.radians(0.5)


def _wrapped(d: np.ndarray) -> np.ndarray:
    """Angle differences (rad) in [-π, π)."""
    return (d + np.pi) % (2.0 * np.pi) - np.pi


def rate_bounds(t_att: np.ndarray, t_rates: np.ndarray, rates: dict) -> np.ndarray:
    """For each attitude interval (t_att[k-1], t_att[k]]: the largest |p| + |q| + |r| (rad/s) of the rates
    sampled in it or within one rates period of it (the rates' own sampling), from the `rates` stream's
    values r, q, p at `t_rates`. NaN rates count as unbounded (nothing to hold the step to)."""
    w = np.abs(np.asarray(rates["p"], dtype=float)) + np.abs(np.asarray(rates["q"], dtype=float)) \
        + np.abs(np.asarray(rates["r"], dtype=float))
    w = np.where(np.isfinite(w), w, np.inf)
    n = t_att.size
    if n < 2 or w.size == 0:
        return np.full(max(n - 1, 0), np.inf)
    h = float(np.median(np.diff(t_rates))) if t_rates.size > 1 else 0.0
    lo = np.searchsorted(t_rates, t_att[:-1] - h, side="left")
    hi = np.searchsorted(t_rates, t_att[1:] + h, side="right")
    out = np.full(n - 1, np.inf)
    some = hi > lo
    if some.any():
        # each window's largest value: reduceat over its [start, end) pairs (every other result), the rates
        # padded by one so that an end at the last sample is a valid index
        idx = np.stack([lo[some], hi[some]], axis=1).ravel()
        out[some] = np.maximum.reduceat(np.append(w, -np.inf), idx)[::2]
    return out


def unexplained_steps(t: np.ndarray, theta: np.ndarray, phi: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Samples whose roll or pitch step from the last sample kept exceeds what `bound` (the largest rate per
    interval, `rate_bounds`) allows (module docstring); a stretch longer than `RESET_S` is kept."""
    n = t.size
    bad = np.zeros(n, dtype=bool)
    if n < 2:
        return bad
    # the larger of the interval's two ends' bounds (the pitch at either end)
    rate = np.maximum(euler_rate_bound(theta[1:], bound), euler_rate_bound(theta[:-1], bound))
    kinematic = STEP_MARGIN * rate * np.diff(t)
    step = np.maximum(np.abs(_wrapped(np.diff(phi))), np.abs(np.diff(theta)))
    if not np.any(step > kinematic + STEP_FLOOR_RAD):  # the usual case: nothing to walk through
        return bad
    last = 0
    allowed_sum = STEP_FLOOR_RAD  # the step allowed since the last sample kept: the rates' share, one floor
    for k in range(1, n):
        allowed_sum += float(kinematic[k - 1])
        if not (math.isfinite(phi[k]) and math.isfinite(theta[k])):
            continue
        dphi = (float(phi[k] - phi[last]) + math.pi) % (2.0 * math.pi) - math.pi
        d = max(abs(dphi), abs(float(theta[k] - theta[last])))
        if d > allowed_sum and t[k] - t[last] <= RESET_S:
            bad[k] = True
        else:
            last, allowed_sum = k, STEP_FLOOR_RAD
    return bad


def set_aside_unexplained(attitude, rates) -> str | None:
    """Replace by NaN, in place, the roll and pitch samples of the `attitude` stream the `rates` stream cannot
    have produced (`unexplained_steps`); their yaw is kept. Returns the note, or None."""
    theta = np.asarray(attitude.values["theta"], dtype=float)
    phi = np.asarray(attitude.values["phi"], dtype=float)
    bound = rate_bounds(np.asarray(attitude.t, dtype=float), np.asarray(rates.t, dtype=float), rates.values)
    bad = unexplained_steps(np.asarray(attitude.t, dtype=float), theta, phi, bound)
    if not bad.any():
        return None
    for name, v in (("theta", theta), ("phi", phi)):
        v = v.copy()
        v[bad] = np.nan
        attitude.values[name] = v
    t = np.asarray(attitude.t)[bad]
    return (f"{attitude.source}: {int(bad.sum())} roll/pitch sample(s) between {t[0]:.2f} and {t[-1]:.2f} s moved "
            "further from the last kept sample than the body rates allow (a damaged sample, not a motion): set "
            "aside and bridged as missing samples")


def set_aside_beyond_pitch(stream) -> str | None:
    """Replace by NaN, in place, the pitch (``theta``) and pitch setpoint (``theta_ref``) samples of `stream`
    beyond ±90° (`PITCH_LIMIT_RAD`): no Euler pitch is. Returns the note, or None."""
    found = []
    for name in ("theta", "theta_ref"):
        if name not in stream.values:
            continue
        v = np.asarray(stream.values[name], dtype=float)
        over = np.isfinite(v) & (np.abs(v) > PITCH_LIMIT_RAD)
        if over.any():
            v = v.copy()
            v[over] = np.nan
            stream.values[name] = v
            found.append(f"{int(over.sum())} of {name}")
    if not found:
        return None
    return (f"{stream.source}: pitch values beyond ±90° (no Euler pitch is) set aside as damaged and bridged as "
            f"missing samples: {', '.join(found)}")
