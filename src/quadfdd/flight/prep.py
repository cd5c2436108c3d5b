"""Flight logs prepared for training: the angles as the monitors see them, the segment, its steady rows.

1. **Segment**: the best analysable segment (`quadfdd.logs.timeline.segments.select_segment`: armed,
   airborne, enough steady flight; thresholds configurable), its take-off climb and landing descent
   trimmed (commands more than `LANDING_DROP` off the hover median at its ends).
2. **Angles**: the yaw heading of a flying vehicle follows the pilot, not the vehicle's health, and a
   trajectory moves pitch and roll too. With ``angles="auto"`` (default) each angle becomes its
   tracking error, angle − setpoint, where the log has the setpoint (``psi_ref`` ...); a heading
   without setpoint becomes its deviation from a causal moving mean (`HeadingHighPass`, time constant
   `heading_tau` s); pitch and roll without setpoint stay absolute. ``"error"`` demands the setpoints,
   ``"raw"`` keeps every angle absolute (the heading still high-passed). The columns keep their names.
3. **Rotor speeds**: estimated rotor speeds (no ESC rpm; `meta["estimated"]`) are the commands passed
   through a motor model, so the rotor-level variables built on them would only repeat the voltages.
   They are dropped: the rotor stage is then absent, and the result says so.

The rates stay what the log has, the body rates ``r, q, p`` (the angle transform does not touch
them): the flight model's torques and effectiveness residuals read those (`quadfdd.model.secondary`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError

ANGLE_MODES = ("auto", "error", "raw")
BUNDLE_KIND = "flight-fdd"
#: time constant (s) of the moving mean a heading without setpoint is taken from
HEADING_TAU_S = 5.0


class HeadingHighPass:
    """Heading minus its causal exponential moving mean: psi − m, m ← m + (1 − a)(psi − m), a = exp(−dt/tau).

    The same recursion serves a whole log (`apply`) and a live stream (`step`), so both see the same
    variable. The mean starts at the first heading.
    """

    def __init__(self, tau: float = HEADING_TAU_S):
        self.tau = tau
        self._mean = None
        self._t = None

    def step(self, t: float, psi: float) -> float:
        """High-passed heading of one sample at time `t` (s)."""
        if self._mean is None:
            self._mean = psi
        else:
            a = math.exp(-max(t - self._t, 0.0) / self.tau)
            self._mean += (1.0 - a) * (psi - self._mean)
        self._t = t
        return psi - self._mean

    def apply(self, t, psi) -> np.ndarray:
        """High-passed heading of a whole series (a fresh filter)."""
        f = HeadingHighPass(self.tau)
        return np.array([f.step(float(a), float(b)) for a, b in zip(t, psi)])


def flight_params(airframe):
    """`HoverParams` of a flying vehicle: the nominal constants with `airframe` (see the module docstring)."""
    from quadfdd.vehicle.params import HoverParams

    return HoverParams(airframe=airframe)


def angle_inputs(columns, mode: str = "auto") -> dict[str, str]:
    """How each angle enters the monitors: ``"error"`` (angle − setpoint), ``"raw"`` or ``"highpass"`` (heading).

    Parameters
    ----------
    columns : collection of str
        The columns the log has.
    mode : {"auto", "error", "raw"}
    """
    if mode not in ANGLE_MODES:
        raise QuadfddError(f"unknown angle mode {mode!r}; choose one of {', '.join(ANGLE_MODES)}")
    out = {}
    for angle, ref in zip(schema.ANGLES, schema.REFS):
        if mode != "raw" and ref in columns:
            out[angle] = "error"
        elif mode == "error":
            raise QuadfddError(f"the log has no setpoint {ref!r} for the angle errors; use angles='auto' or 'raw'")
        else:
            out[angle] = "highpass" if angle == "psi" else "raw"
    return out


def transform_angles(frame: pd.DataFrame, used: dict[str, str], heading_tau: float, source: str) -> pd.DataFrame:
    """`frame` with psi, theta, phi replaced as `used` says (see `angle_inputs`)."""
    out = frame.copy()
    for angle, ref in zip(schema.ANGLES, schema.REFS):
        how = used[angle]
        if how == "error":
            if ref not in frame:
                raise QuadfddError(f"{source}: the model uses the angle error {angle} − {ref}, but the log has no "
                                   f"setpoint {ref}; fit a model with angles='raw' for logs without setpoints")
            out[angle] = frame[angle] - frame[ref]
        elif how == "highpass":
            out[angle] = HeadingHighPass(heading_tau).apply(frame[schema.TIME].to_numpy(), frame[angle].to_numpy())
    return out


@dataclass
class PreparedLog:
    """The part of one log the monitors see.

    Attributes
    ----------
    frame : DataFrame
        Rows of the best segment, angles transformed, estimated rotor speeds dropped, a ``steady`` column.
    segment : dict
        ``start_s``, ``stop_s``, ``steady_s`` of the segment used.
    notes : list of str
    """

    frame: pd.DataFrame
    segment: dict
    notes: list = field(default_factory=list)


def prepare_log(log, used: dict[str, str], heading_tau: float = HEADING_TAU_S, thresholds=None,
                trim: bool = True, drop: float | None = None) -> PreparedLog:
    """Segment, angle transform and rotor-speed handling of one log (module docstring, steps 1-3).

    The landing descent (seen from the whole segment) is always left out; the take-off climb when
    `trim` (the training rows keep it: the scorer's own take-off rule, `scorer.Settling`, picks them)."""
    from quadfdd.logs.timeline.segments import select_segment

    source = log.meta["source"]
    try:
        segs = select_segment(log.frame, **(thresholds or {}))
    except QuadfddError as exc:
        raise QuadfddError(f"{source}: {exc}") from None
    seg = segs.best
    frame = segs.select(log.frame, seg)
    notes = []
    drop = LANDING_DROP if drop is None else float(drop)
    frame, hover = trim_takeoff(frame, drop) if trim else (frame, None)
    if hover is not None:
        notes.append(f"take-off: the climb before {hover:.1f} s (commands more than {drop:.0%} off the "
                     "hover median) is not scored")
    frame, landing = trim_landing(frame, drop)
    if landing is not None:
        notes.append(f"landing: the final descent from {landing:.1f} s (commands below "
                     f"{1 - drop:.0%} of the hover median to the end) is not scored")
    estimated = [c for c in log.meta.get("estimated", []) if c.startswith("Omega")]
    if estimated:
        frame = frame.drop(columns=estimated)
        notes.append("rotor speeds are estimated from the commands (no ESC rpm in the log): the rotor-level "
                     "variables would repeat the voltages, so the rotor stage is absent")
    frame = transform_angles(frame, used, heading_tau, source)
    how = {"error": "angle − setpoint", "raw": "absolute", "highpass": f"heading − its {heading_tau:g} s moving mean"}
    notes.append("angles: " + ", ".join(f"{a} {how[used[a]]}" for a in schema.ANGLES))
    segment = {"start_s": round(seg.start, 6), "stop_s": round(seg.stop, 6), "steady_s": round(seg.steady_seconds, 6)}
    return PreparedLog(frame.reset_index(drop=True), segment, notes)


#: shortest run of consecutive steady samples kept for training (the pipeline's `min_samples`)
MIN_STRETCH = 10
#: the landing descent: commands below (1 - LANDING_DROP) x the hover median until the segment ends (the
#: default; a flight model passes its `envelope_margin`, the scorer's landing bound)
LANDING_DROP = 0.10
#: the named motors must explain this share of the fine statistic (`Namer.name_share`)
NAME_SHARE = 0.95
#: how far (a share) the operating envelope reaches past what the healthy training flight covered
ENVELOPE_MARGIN = 0.10
#: seconds from the first alarm that the contributions explain: the fault's first effect, before the
#: attitude loop's reaction (its time constant is of this order) spreads the commands over every motor.
#: Chosen by leave-one-log-out over every shared log (`benchmarks/flight_cv.py` prints the sensitivity):
#: 0.05 s (at least one sample), where a longer window lets the pitch loop's reaction, which raises the
#: other front motor too, co-name it
EXPLAIN_S = 0.05
#: window (s) of the slow detection: a persistent shift (a cut propeller in hover) that gusts hide from the
#: fast rule; one calibration block long, so every held-out block holds a full window
SLOW_S = 5.0


def _throttle_share(frame: pd.DataFrame):
    """Mean motor command of every row over its median on the steady rows (None when it cannot be told)."""
    volts = [c for c in frame.columns if c.startswith("V") and c[1:].isdigit()]
    if not volts or len(frame) < 4 or "steady" not in frame or not frame["steady"].any():
        return None
    thr = frame[volts].to_numpy(dtype=float).mean(axis=1)
    return thr / np.median(thr[frame["steady"].to_numpy(dtype=bool)])


def trim_takeoff(frame: pd.DataFrame, drop: float | None = None) -> tuple[pd.DataFrame, float | None]:
    """`frame` from the end of its climb: the first stretch where the mean motor command differs from
    its median over the steady rows by more than `LANDING_DROP` (climbing, or still spooling) is
    dropped. Returns the frame and the time the hover starts (None when nothing was dropped)."""
    share = _throttle_share(frame)
    if share is None:
        return frame, None
    off = np.abs(share - 1.0) > (LANDING_DROP if drop is None else drop)
    if not off[0] or off.all():
        return frame, None
    start = int(np.argmin(off))
    return frame.iloc[start:], float(frame[schema.TIME].iloc[start])


def trim_landing(frame: pd.DataFrame, drop: float | None = None) -> tuple[pd.DataFrame, float | None]:
    """`frame` without its final descent, and the time it starts (None when there is none).

    The descent is the final stretch, at least 1 s long, where the mean motor command stays below
    (1 − `LANDING_DROP`) × its median over the steady rows; a crash (commands up) is not a descent.
    """
    share = _throttle_share(frame)
    if share is None:
        return frame, None
    low = share < 1 - (LANDING_DROP if drop is None else drop)
    if not low[-1]:
        return frame, None
    start = len(low) - int(np.argmin(low[::-1])) if not low.all() else 0
    t = frame[schema.TIME].to_numpy(dtype=float)
    if t[-1] - t[start] < 1.0 or start < 2:
        return frame, None
    return frame.iloc[:start], float(t[start])


def steady_stretches(frame: pd.DataFrame, min_samples: int = MIN_STRETCH) -> list[pd.DataFrame]:
    """The runs of consecutive steady rows of `frame` holding at least `min_samples` rows.

    Training keeps them apart (one pipeline run each) so that time derivatives and the motor model
    never straddle a gap left by unsteady rows.
    """
    return [frame.iloc[a:b] for a, b in long_runs(frame["steady"].to_numpy(dtype=bool), min_samples)]


def long_runs(mask, n: int) -> list[tuple[int, int]]:
    """(start, stop) of every run of at least `n` consecutive True values of `mask`."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=bool).astype(np.int8), [0]]))
    return [(int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)) if b - a >= n]


def monitor_frame(frame: pd.DataFrame, run: int) -> pd.DataFrame:
    """Only the columns the pipeline reads (numeric, finite), with a run id."""
    keep = [c for c in frame.columns if c not in (schema.ARMED, schema.LANDED, "steady", schema.BATTERY_V,
                                                  *schema.REFS)]
    out = frame[keep].copy()
    out[schema.RUN] = run
    return out
