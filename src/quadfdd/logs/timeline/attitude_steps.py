"""Attitude samples the body rates cannot have produced: damaged samples, set aside.

An attitude estimate integrates the gyro: between two of its samples the roll and pitch angles move by what
the body rates allow, at most (|p| + |q| + |r|) max(1, |tan θ|) rad/s (the Euler kinematics:
`quadfdd.vehicle.kinematics.euler_rate_bound`). A DataFlash or ULog message has no checksum: a
damaged one can hold a finite, physically possible angle that no motion produced (an unchecked byte of the
roll turned a level hover into 111° for one sample, with the gyro at 0.1 rad/s; the loss-of-control rule
read it as a flip). An attitude sample is set aside whole (its three angles NaN, bridged by the time base as
missing: its rows marked repaired) when its roll or pitch step from the last sample kept exceeds
`STEP_MARGIN` times what the largest rate about that interval allows, plus `STEP_FLOOR_RAD` (the
estimator's corrections, the rates' own sampling).
A step the rates do not explain that stays longer than `RESET_S` is kept: an estimator reset or a gap, not a
damaged sample. Estimators reset the heading (a compass or a lane switch), so a heading step is damage only
when it comes back: a sample whose attitude turns away from the last kept one further than the rates allow
(the rotation between the two attitudes, at most the integral of |p| + |q| + |r|, with the same margin and
floor) and comes back within `RESET_S` (away from the sample it comes back to too) is set aside whole (one
byte of a hover's ATT.Yaw turned 57° into 283° for one sample, and the fast rule alarmed); a step that
stays is kept, every sample of it.

A setpoint is no integral of the gyro, but a controller moves it at a limited rate: the firmwares' angle-rate
limits (`SETPOINT_RATE_RAD`: the pilot's or the mission's yaw rate, the roll and pitch rate limits), or as fast
as the vehicle turns (a setpoint reset to the attitude follows it, a spin included). A setpoint sample whose
roll, pitch or yaw setpoint moves away from the last kept one further than the larger of the two allows and
comes back within `RESET_S` is damaged (one byte of a hover's ATT.DesYaw turned 58° into 0° for one sample, and
the yaw error made a healthy hover inconclusive; one of ATT.DesRoll turned 2° into 40° in a training flight, and
its detection limits grew 500-fold); one that stays (a reset to the heading at arming or at a mode change) is
kept. Each axis is held to its own limit, by the one rule (`returning_setpoints`).

A pitch (or pitch setpoint) beyond ±90° is no ZYX Euler angle any estimator or controller writes
(`PITCH_LIMIT_RAD`; roll and yaw are unwrapped by the readers, so they have no such bound): set aside too.
A damaged message is damaged whole: where the attitude and its setpoint are fields of one message (DataFlash
ATT), a sample set aside in one is set aside in the other.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.vehicle.kinematics import attitude_quaternions, euler_rate_bound, rotation_angle

#: a step allowed up to this many times what the largest nearby rate explains ...
STEP_MARGIN = 3.0
#: ... plus this (rad): the estimator's own corrections and the rates' sampling between two samples
STEP_FLOOR_RAD = math.radians(5.0)
#: a step the rates do not explain that lasts longer than this (s) is kept (a reset or a gap)
RESET_S = 1.0
#: the angle-rate limits (rad/s) a setpoint moves at, unless the vehicle turns faster: the firmwares' defaults
#: (PX4 MC_YAWRATE_MAX 200°/s, ArduPilot PILOT_Y_RATE 202.5°/s; PX4 MC_ROLLRATE_MAX and MC_PITCHRATE_MAX 220°/s,
#: ArduPilot shaping its roll and pitch targets by ATC_ACCEL_R_MAX/P_MAX 1100°/s² instead: some 200°/s over a
#: 40° step); limits, so held without `STEP_MARGIN`
SETPOINT_RATE_RAD = {"psi_ref": math.radians(200.0), "theta_ref": math.radians(220.0),
                     "phi_ref": math.radians(220.0)}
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


def returning_steps(t: np.ndarray, angles: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Samples whose attitude (`angles` (psi, theta, phi), shape (n, 3)) turns away from the last kept sample
    further than `bound` (the largest |p| + |q| + |r| per interval, `rate_bounds`) allows and comes back
    within `RESET_S`, away from the sample it comes back to too (module docstring); a step that stays is
    kept. Distances are rotation angles (`rotation_angle`): an Euler representation's flip is no step."""
    n = t.size
    bad = np.zeros(n, dtype=bool)
    if n < 3:
        return bad
    # a turn is at most π: an allowance of a full turn holds nothing (NaN rates), and keeps the sums below finite
    with np.errstate(invalid="ignore", over="ignore"):
        allowed = STEP_MARGIN * bound * np.diff(t)
    allowed = np.where(np.isfinite(allowed), np.minimum(allowed, 2.0 * np.pi), 2.0 * np.pi)
    finite = np.isfinite(angles).all(axis=1)
    steps = rotation_angle(angles[:-1], angles[1:])
    if not np.any(finite[1:] & finite[:-1] & (steps > allowed + STEP_FLOOR_RAD)):  # the usual case
        return bad
    reach = np.concatenate([[0.0], np.cumsum(allowed)])  # reach[j] - reach[i]: the turn allowed from i to j
    ends = np.searchsorted(t, t + RESET_S, side="right")  # past the last sample within RESET_S of each

    quats = attitude_quaternions(np.where(finite[:, None], angles, 0.0))

    def away(i: int, j) -> np.ndarray:  # sample(s) j turned from i further than the rates allow
        dot = np.minimum(np.abs(quats[j] @ quats[i]), 1.0)  # cos of half the rotation (`rotation_angle`)
        return 2.0 * np.arccos(dot) > reach[j] - reach[i] + STEP_FLOOR_RAD

    # the walk visits only the samples whose step from the one before is too large (or follows a missing one):
    # between two of them every sample is kept, each within what the rates allow of the one before
    candidates = np.flatnonzero(finite[1:] & ~(finite[:-1] & (steps <= allowed + STEP_FLOOR_RAD))) + 1
    kept_before = np.maximum.accumulate(np.where(finite, np.arange(n), 0))

    def walk_from(j: int) -> tuple[int, int]:  # (the last kept sample, the next candidate) after sample j kept
        i = int(np.searchsorted(candidates, j, side="right"))
        return (j, n) if i == candidates.size else (int(kept_before[candidates[i] - 1]), int(candidates[i]))

    last, k = walk_from(int(np.argmax(finite)))
    while k < n:
        if not away(last, k):
            last, k = walk_from(k)
            continue
        window = np.arange(k + 1, ends[last])  # a later sample within RESET_S near the last kept one, away from k
        back = window[finite[window] & ~away(last, window) & away(k, window)] if window.size else window
        if back.size:  # it came back: the samples away were damaged
            bad[k:back[0]] = finite[k:back[0]]
            last, k = walk_from(int(back[0]))
        else:  # a step that stays: a reset or a motion the rates do not show, kept
            last, k = walk_from(k)
    return bad


def returning_setpoints(setpoint, rates) -> np.ndarray:
    """The samples of `setpoint` whose roll, pitch or yaw setpoint (``phi_ref``, ``theta_ref``, ``psi_ref``)
    moves away further than its angle-rate limit (`SETPOINT_RATE_RAD`) or the vehicle's own `rates` allow and
    comes back within `RESET_S` (module docstring): `returning_steps` on each axis alone."""
    n = 0 if setpoint is None else len(setpoint.t)
    bad = np.zeros(n, dtype=bool)
    axes = [name for name in SETPOINT_RATE_RAD if setpoint is not None and name in setpoint.values]
    if not axes:
        return bad
    t = np.asarray(setpoint.t, dtype=float)
    vehicle = rate_bounds(t, np.asarray(rates.t, dtype=float), rates.values)
    zero = np.zeros(n)
    for name in axes:
        # `returning_steps` allows STEP_MARGIN times a sampled rate; a limit is a limit, so it enters divided by it
        bound = np.maximum(SETPOINT_RATE_RAD[name] / STEP_MARGIN, vehicle)
        angle = np.asarray(setpoint.values[name], dtype=float)  # one axis: the rotation is the angle's own step
        bad |= returning_steps(t, np.column_stack([angle, zero, zero]), bound)
    return bad


def beyond_pitch(stream, name: str) -> np.ndarray:
    """The samples of `stream` whose `name` (``theta`` or ``theta_ref``) lies beyond ±90° (`PITCH_LIMIT_RAD`)."""
    if stream is None or name not in stream.values:
        return np.zeros(0 if stream is None else len(stream.t), dtype=bool)
    v = np.asarray(stream.values[name], dtype=float)
    return np.isfinite(v) & (np.abs(v) > PITCH_LIMIT_RAD)


def _one_message(a, b) -> bool:
    """Whether streams `a` and `b` are the fields of one message (a DataFlash ATT carries the attitude and its
    setpoint): the same source and the same stamps."""
    return (a is not None and b is not None and a is not b and a.source == b.source and len(a.t) == len(b.t)
            and bool(np.array_equal(np.asarray(a.t), np.asarray(b.t))))


def _clear(stream, bad: np.ndarray) -> None:
    """Every value of `stream`'s samples `bad` replaced by NaN (a new array per signal)."""
    for name, v in list(stream.values.items()):
        v = np.array(v, dtype=float)
        v[bad] = np.nan
        stream.values[name] = v


def set_aside_damaged(attitude, rates, setpoint=None) -> list[str]:
    """Replace by NaN, in place, every angle of the `attitude` samples that are damaged (module docstring): a
    pitch beyond ±90°, or a roll or pitch step the `rates` cannot have produced (`unexplained_steps`); and of
    the `setpoint` samples with a pitch setpoint beyond ±90°. A damaged message is damaged whole: when the
    attitude and the setpoint are fields of one message, a sample set aside in one is set aside in both; and of
    the `setpoint` samples whose roll, pitch or yaw setpoint moved away faster than it can and came back
    (`returning_setpoints`). Returns the notes."""
    t = np.asarray(attitude.t, dtype=float)
    linked = _one_message(attitude, setpoint)
    pitch = beyond_pitch(attitude, "theta")
    pitch_ref = beyond_pitch(setpoint, "theta_ref")
    if linked:
        pitch = pitch | pitch_ref
    if pitch.any():
        _clear(attitude, pitch)
    bound = rate_bounds(t, np.asarray(rates.t, dtype=float), rates.values)
    theta = np.asarray(attitude.values["theta"], dtype=float)
    steps = unexplained_steps(t, theta, np.asarray(attitude.values["phi"], dtype=float), bound)
    if "psi" in attitude.values:
        angles = np.column_stack([np.asarray(attitude.values[a], dtype=float) for a in ("psi", "theta", "phi")])
        steps |= returning_steps(t, angles, bound)
    moved_ref = returning_setpoints(setpoint, rates) & ~((pitch_ref | steps) if linked else pitch_ref)
    whole = (steps | moved_ref) if linked else steps  # the attitude's samples set aside for a step
    if whole.any():
        _clear(attitude, whole)
    if setpoint is not None:
        ref = (pitch | whole) if linked else (pitch_ref | moved_ref)
        if ref.any():
            _clear(setpoint, ref)
    notes = []
    both = f"{attitude.source} (the attitude and its setpoint)" if linked else attitude.source
    beyond = [(both, pitch)] if linked else [(attitude.source, pitch)] + ([(setpoint.source, pitch_ref)] if setpoint else [])
    for where, found in beyond:
        if found.any():
            notes.append(f"{where}: {int(found.sum())} sample(s) with a pitch or pitch setpoint beyond ±90° (no Euler "
                         "pitch is) set aside as damaged and bridged as missing samples")
    if steps.any():
        at = t[steps]
        notes.append(f"{both}: {int(steps.sum())} sample(s) between {at[0]:.2f} and {at[-1]:.2f} s whose roll or "
                     "pitch moved further from the last kept sample than the body rates allow, or whose heading did "
                     "and came back (a damaged sample, not a motion): set aside and bridged as missing samples")
    if moved_ref.any():
        at = np.asarray(setpoint.t, dtype=float)[moved_ref]
        where = both if linked else setpoint.source
        notes.append(f"{where}: {int(moved_ref.sum())} sample(s) between {at[0]:.2f} and {at[-1]:.2f} s whose roll, "
                     "pitch or yaw setpoint moved further than its rate limit or the vehicle's rates allow and came "
                     "back (a damaged sample): set aside and bridged as missing samples")
    return notes
