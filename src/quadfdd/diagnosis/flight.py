"""The double-granularity procedure on real flight logs: prepare a log, train, score, summarise.

A flight log (`quadfdd.io.logs.FlightLog`) is turned into the pipeline's input in four documented steps:

1. **Segment**: the best analysable segment (`quadfdd.io.timeline.segments.select_segment`: armed, airborne,
   enough steady flight; thresholds configurable). Training uses its steady rows only; scoring uses
   all of its rows, so a fault that upsets the vehicle stays in the data.
2. **Angles**: the yaw heading of a flying vehicle follows the pilot, not the vehicle's health, and a
   trajectory moves pitch and roll too. With ``angles="auto"`` (default) each angle becomes its
   tracking error, angle − setpoint, where the log has the setpoint (``psi_ref`` ...; all the shared
   PX4, RflyMAD and ArduPilot logs have them); a heading without setpoint becomes its deviation
   from a causal moving mean (`HeadingHighPass`, time constant `heading_tau` s); pitch and roll
   without setpoint stay absolute. ``"error"`` demands the setpoints, ``"raw"`` keeps every angle
   absolute (the heading still high-passed). The columns keep their names (psi, theta, phi).
3. **Rotor speeds**: estimated rotor speeds (no ESC rpm; `meta["estimated"]`) are the commands passed
   through a motor model, so the rotor-level variables built on them (rotor-speed residual, rotor
   gyroscopic torques, momenta) would only repeat the voltages. They are dropped: the rotor stage is
   then absent, and the result says so.
4. **Constants**: the vehicle's Kf, |Kt,c| and Jr are not in a log. `flight_params` keeps the
   nominal (paper Table 5) constants with the log's airframe, so the aerodynamic torques are the
   mixer's outputs times a constant; PCA standardises every variable, so the constant scale does
   not matter, and the body gyroscopic torques use the airframe's inertia.

The pipeline runs with ``fine="auto"`` (drive residuals where ``Vc*`` exist, the paper's fine
variables otherwise) and ``statistic_rule="isolating"``: four motor voltages leave the motor
monitor one residual dimension, where SPE contributions are the same for every sample and cannot
name a motor.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.errors import NotFittedError, QuadfddError
from quadfdd.estimator import ParamsMixin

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


def prepare_log(log, used: dict[str, str], heading_tau: float = HEADING_TAU_S, thresholds=None) -> PreparedLog:
    """Segment, angle transform and rotor-speed handling of one log (module docstring, steps 1-3)."""
    from quadfdd.io.timeline.segments import select_segment

    source = log.meta["source"]
    try:
        segs = select_segment(log.frame, **(thresholds or {}))
    except QuadfddError as exc:
        raise QuadfddError(f"{source}: {exc}") from None
    seg = segs.best
    frame = segs.select(log.frame, seg)
    notes = []
    frame, hover = trim_takeoff(frame)
    if hover is not None:
        notes.append(f"take-off: the climb before {hover:.1f} s (commands more than {LANDING_DROP:.0%} off the "
                     "hover median) is not scored")
    frame, landing = trim_landing(frame)
    if landing is not None:
        notes.append(f"landing: the final descent from {landing:.1f} s (commands below "
                     f"{1 - LANDING_DROP:.0%} of the hover median to the end) is not scored")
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
#: the landing descent: commands below (1 - LANDING_DROP) x the hover median until the segment ends
LANDING_DROP = 0.10
#: loss of control: an attitude error beyond this (deg) ends what can be explained
LOSS_OF_CONTROL_DEG = 30.0
#: the named motors must explain this share of the fine statistic (`DoubleGranularityFDD.name_share`)
NAME_SHARE = 0.95
#: a first alarm this long (s) before a labelled onset is a false one (not label timing)
EARLY_ALARM_S = 0.5
#: a normalised motor command at or above this counts as saturated
SATURATED_COMMAND = 0.98
#: seconds from the first alarm that the contributions explain: the fault's first effect, before the
#: attitude loop's reaction (its time constant is of this order) spreads the commands over every motor.
#: Measured on the shared logs (`benchmarks/flight_logs.py` prints the sensitivity): at 20 Hz a window of
#: 0.15 s or more lets the pitch loop's reaction, which raises the other front motor too, co-name it
EXPLAIN_S = 0.1
#: window (s) of the slow detection: a persistent shift (a cut propeller in hover) that gusts hide from the
#: fast rule; one calibration block long, so every held-out block holds a full window
SLOW_S = 5.0
#: seconds from the first alarm over which motors pinned at their maximum are reported as evidence
SATURATION_WINDOW_S = 1.0


def _throttle_share(frame: pd.DataFrame):
    """Mean motor command of every row over its median on the steady rows (None when it cannot be told)."""
    volts = [c for c in frame.columns if c.startswith("V") and c[1:].isdigit()]
    if not volts or len(frame) < 4 or "steady" not in frame or not frame["steady"].any():
        return None
    thr = frame[volts].to_numpy(dtype=float).mean(axis=1)
    return thr / np.median(thr[frame["steady"].to_numpy(dtype=bool)])


def trim_takeoff(frame: pd.DataFrame) -> tuple[pd.DataFrame, float | None]:
    """`frame` from the end of its climb: the first stretch where the mean motor command differs from
    its median over the steady rows by more than `LANDING_DROP` (climbing, or still spooling) is
    dropped. Returns the frame and the time the hover starts (None when nothing was dropped)."""
    share = _throttle_share(frame)
    if share is None:
        return frame, None
    off = np.abs(share - 1.0) > LANDING_DROP
    if not off[0] or off.all():
        return frame, None
    start = int(np.argmin(off))
    return frame.iloc[start:], float(frame[schema.TIME].iloc[start])


def trim_landing(frame: pd.DataFrame) -> tuple[pd.DataFrame, float | None]:
    """`frame` without its final descent, and the time it starts (None when there is none).

    The descent is the final stretch, at least 1 s long, where the mean motor command stays below
    (1 − `LANDING_DROP`) × its median over the steady rows; a crash (commands up) is not a descent.
    """
    share = _throttle_share(frame)
    if share is None:
        return frame, None
    low = share < 1 - LANDING_DROP
    if not low[-1]:
        return frame, None
    start = len(low) - int(np.argmin(low[::-1])) if not low.all() else 0
    t = frame[schema.TIME].to_numpy(dtype=float)
    if t[-1] - t[start] < 1.0 or start < 2:
        return frame, None
    return frame.iloc[:start], float(t[start])


def loss_of_control(frame: pd.DataFrame, after: float) -> float | None:
    """First time at or after `after` where an attitude error (or absolute tilt) exceeds
    `LOSS_OF_CONTROL_DEG`; None if the vehicle stays in control."""
    t = frame[schema.TIME].to_numpy(dtype=float)
    err = np.abs(frame[["theta", "phi"]].to_numpy(dtype=float)).max(axis=1)
    hit = np.flatnonzero((t >= after) & (err > np.deg2rad(LOSS_OF_CONTROL_DEG)))
    return float(t[hit[0]]) if hit.size else None


def saturated_motors(frame: pd.DataFrame, t0: float, t1: float) -> dict[int, float]:
    """Motor -> seconds its normalised command is at or above `SATURATED_COMMAND` within [t0, t1)."""
    if schema.BATTERY_V not in frame:
        return {}
    t = frame[schema.TIME].to_numpy(dtype=float)
    sel = (t >= t0) & (t < t1)
    if sel.sum() < 2:
        return {}
    dt = float(np.median(np.diff(t)))
    bat = np.maximum(frame[schema.BATTERY_V].to_numpy(dtype=float)[sel], 1e-9)
    out = {}
    for c in [c for c in frame.columns if c.startswith("V") and c[1:].isdigit()]:
        n = int(np.sum(frame[c].to_numpy(dtype=float)[sel] / bat >= SATURATED_COMMAND))
        if n:
            out[int(c[1:])] = n * dt
    return out


def steady_stretches(frame: pd.DataFrame, min_samples: int = MIN_STRETCH) -> list[pd.DataFrame]:
    """The runs of consecutive steady rows of `frame` holding at least `min_samples` rows.

    Training keeps them apart (one pipeline run each) so that time derivatives and the motor model
    never straddle a gap left by unsteady rows.
    """
    steady = frame["steady"].to_numpy(dtype=bool)
    edges = np.diff(np.concatenate([[0], steady.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [frame.iloc[a:b] for a, b in zip(starts, stops) if b - a >= min_samples]


def monitor_frame(frame: pd.DataFrame, run: int) -> pd.DataFrame:
    """Only the columns the pipeline reads (numeric, finite), with a run id."""
    keep = [c for c in frame.columns if c not in (schema.ARMED, schema.LANDED, "steady", schema.BATTERY_V,
                                                  *schema.REFS)]
    out = frame[keep].copy()
    out[schema.RUN] = run
    return out


class FlightFDD(ParamsMixin):
    """Double-granularity FDD fitted on flight logs.

    Parameters
    ----------
    angles : {"auto", "error", "raw"}
        How the angles enter (module docstring, step 2).
    heading_tau : float
        Time constant (s) of the moving mean of a heading without setpoint.
    segment : dict, optional
        Thresholds passed to `select_segment` (min_throttle, max_tilt, max_rate, min_duration, skip_start).
    n_components, alpha, contribution
        Passed to `DoubleGranularityFDD`.
    persistence : int
        Consecutive samples over a limit that make an alarm, when `persistence_s` is None.
    persistence_s : float or None
        The same in seconds (default 0.1 s; at least 2 samples), turned into samples at the training
        logs' rate: a rule in samples would mean 13 ms at 227 Hz and 150 ms at 20 Hz.
    false_alarm_rate : float or None
        False alarms per flight-minute the verdict may make (default 0.01), calibrated on blocks of
        `block_s` seconds of the healthy training flight (`quadfdd.diagnosis.calibration`); with too
        little healthy flight the verdict is ``inconclusive`` and says how much is needed.
    block_s : float
    explain_s : float
        Seconds from the first alarm that the contributions explain (default `EXPLAIN_S`, 0.1 s; at
        least one sample; never past a loss of control, |pitch| or |roll| error over
        `LOSS_OF_CONTROL_DEG`).
    slow_s : float or None
        Window (s) of the slow detection (`DoubleGranularityFDD.slow_s`, default `SLOW_S`, 5 s): the
        trailing mean of the detection statistic, calibrated to the same budget; None: the fast rule alone.

    Attributes
    ----------
    fdd_ : DoubleGranularityFDD
    angles_used_ : dict str -> str
    rate_hz_ : float
        Rate of the training logs; logs scored with this model are read at it.
    airframe_ : Airframe
    trained_on_ : list of dict
        Source, segment and training window of each training log.
    notes_ : list of str
    """

    def __init__(self, angles="auto", heading_tau=HEADING_TAU_S, segment=None, n_components=0.90, alpha=0.99,
                 persistence=3, contribution="paper", persistence_s=0.1, false_alarm_rate=0.01, block_s=5.0,
                 explain_s=EXPLAIN_S, slow_s=SLOW_S):
        self.angles = angles
        self.heading_tau = heading_tau
        self.segment = segment
        self.n_components = n_components
        self.alpha = alpha
        self.persistence = persistence
        self.contribution = contribution
        self.persistence_s = persistence_s
        self.false_alarm_rate = false_alarm_rate
        self.block_s = block_s
        self.explain_s = explain_s
        self.slow_s = slow_s

    def persistence_samples(self, rate_hz: float) -> int:
        """The persistence rule in samples at `rate_hz`."""
        if self.persistence_s is None:
            return int(self.persistence)
        return max(2, int(round(float(self.persistence_s) * rate_hz)))

    def _pipeline(self, airframe, rate_hz):
        from quadfdd.diagnosis.pipeline import DoubleGranularityFDD

        return DoubleGranularityFDD(params=flight_params(airframe), n_components=self.n_components, alpha=self.alpha,
                                    fine="auto", contribution=self.contribution,
                                    persistence=self.persistence_samples(rate_hz), statistic_rule="isolating",
                                    centering="global", false_alarm_rate=self.false_alarm_rate,
                                    false_alarm_unit="minute", block_s=self.block_s, explain_s=self.explain_s,
                                    name_share=NAME_SHARE, slow_s=self.slow_s)

    def fit(self, logs, train_seconds=None) -> FlightFDD:
        """Fit on the steady rows of each log's best segment (or of its first `train_seconds` s).

        Parameters
        ----------
        logs : list of FlightLog
            Healthy logs, same airframe and rate.
        train_seconds : float, optional
            Train on the first seconds of each segment only.
        """
        from quadfdd.io.timeline.segments import split_train

        if not logs:
            raise QuadfddError("give at least one healthy log to train on")
        if not (isinstance(self.heading_tau, (int, float)) and self.heading_tau > 0):
            raise QuadfddError(f"heading_tau must be a positive number of seconds, got {self.heading_tau!r}")
        rates = {float(log.meta["rate_hz"]) for log in logs}
        frames = {log.airframe.name for log in logs}
        if len(rates) > 1 or len(frames) > 1:
            raise QuadfddError(f"the training logs differ in rate ({sorted(rates)} Hz) or airframe ({sorted(frames)}); "
                               "read them at one rate (rate_hz=) with one airframe")
        used = {}
        for log in logs:  # the angle transform must be one that every training log supports
            mine = angle_inputs(log.frame.columns, self.angles)
            used = mine if not used else {a: (u if u == mine[a] else _weaker(u, mine[a])) for a, u in used.items()}
        parts, self.trained_on_, notes = [], [], []
        for log in logs:
            prep = prepare_log(log, used, self.heading_tau, self.segment)
            rows = prep.frame
            if train_seconds is not None:
                rows = rows[rows[schema.TIME].to_numpy() < split_train(rows, train_seconds).score[schema.TIME].iloc[0]]
                window = f"first {float(train_seconds):g} s of the segment"
            else:
                window = "the segment"
            stretches = steady_stretches(rows, MIN_STRETCH)
            if not stretches:
                raise QuadfddError(f"{log.meta['source']}: no {MIN_STRETCH} consecutive steady samples in {window} "
                                   "to train on; train on more seconds or relax the steadiness thresholds")
            for part in stretches:
                parts.append(monitor_frame(part, len(parts)))
            self.trained_on_.append({"source": log.meta["source"], "segment": prep.segment, "window": window,
                                     "n_samples": int(sum(len(p) for p in stretches))})
            # what was trimmed from a training log is about that log, not about the logs it scores
            own = [f"training log {log.meta['source']}: {n}" if n.startswith(("take-off", "landing")) else n
                   for n in prep.notes]
            notes += [n for n in own if n not in notes]
        self.angles_used_, self.rate_hz_, self.airframe_ = used, rates.pop(), logs[0].airframe
        self.fdd_ = self._pipeline(self.airframe_, self.rate_hz_).fit(pd.concat(parts, ignore_index=True))
        healthy_s = sum(p["n_samples"] for p in self.trained_on_) / self.rate_hz_
        cal = self.fdd_.calibration_
        self.healthy_s_ = healthy_s
        if cal.get("scale") is not None:
            notes.append(f"false-alarm budget {cal['budget']:g} per flight-minute, calibrated on {cal['n_groups']} "
                         f"blocks of {self.block_s:g} s ({healthy_s:.0f} s of steady healthy flight in "
                         f"{len(logs)} log(s)): detection limits x {cal['scale']:.2f}"
                         + (f"; the {cal['slow_s']:g} s mean's limit {cal['slow_limit']:.2f} x the 99 % limits"
                            if cal.get("slow_limit") is not None else ""))
        elif cal.get("status") == "inconclusive":
            notes.append(f"false-alarm budget not calibrated ({healthy_s:.0f} s of steady healthy flight in "
                         f"{len(logs)} log(s)): {cal['reason']}")
        for stage, why in self.fdd_.skipped_.items():
            notes.append(f"{stage} stage absent: {why}")
        notes += [f"{stage} stage uses the {how} variables ({', '.join(self.fdd_.variables_[stage])})"
                  for stage, how in self.fdd_.fine_used_.items()]
        self.notes_ = notes
        return self

    def _check_fitted(self):
        if not hasattr(self, "fdd_"):
            raise NotFittedError("FlightFDD is not fitted: call fit(logs) or load a model file first")

    def score(self, log, start: float | None = None, train: str = "") -> LogScore:
        """Diagnose the best segment of `log` (from `start` s on) and summarise against its fault label.

        Parameters
        ----------
        log : FlightLog
        start : float, optional
            Score only rows at t >= start (the rows after a training window).
        train : str
            How the model was trained, for the summary.
        """
        self._check_fitted()
        source = log.meta["source"]
        if log.airframe.n_motors != self.airframe_.n_motors:
            raise QuadfddError(f"{source}: the log has {log.airframe.n_motors} motors, the model {self.airframe_.n_motors}")
        prep = prepare_log(log, self.angles_used_, self.heading_tau, self.segment)
        rows = prep.frame
        if start is not None:
            rows = rows[rows[schema.TIME].to_numpy() >= start - 1e-9]
        if len(rows) < self.fdd_.min_samples:
            raise QuadfddError(f"{source}: only {len(rows)} samples to score after training; train on fewer seconds")
        notes = list(self.notes_)
        diag, rows = self._episode(rows, notes)
        score = LogScore.from_diagnosis(log.meta, prep, diag, self.fdd_.persistence, train, notes,
                                        rows.reset_index(drop=True))
        onset = log.meta.get("fault_onset")
        if onset is not None and score.detected_after_onset:
            early = diag.first_alarm is not None and diag.t[diag.first_alarm] < onset - EARLY_ALARM_S
            if not early:
                score.components_after_onset = list(score.components)
            else:
                # evaluation only (the label never enters the procedure): what the alarm episode at the onset
                # names, when an earlier (false) alarm took the log's verdict. The episode may start up to
                # EARLY_ALARM_S before the label (label timing: at 20 Hz the commands move a sample before it)
                full = prep.frame if start is None else prep.frame[prep.frame[schema.TIME].to_numpy() >= start - 1e-9]
                after = full[full[schema.TIME].to_numpy() >= onset - EARLY_ALARM_S - 1e-9]
                if len(after) >= self.fdd_.min_samples:
                    d2, _ = self._episode(after, [])
                    score.components_after_onset = list(d2.components)
        return score

    def _episode(self, rows: pd.DataFrame, notes: list):
        """Diagnose `rows`, explaining no further than a loss of control after the first alarm; the
        diagnosis and the rows it used (saturation evidence added)."""
        diag = self.fdd_.diagnose(monitor_frame(rows, 0))[0]
        if diag.first_alarm is None:
            return diag, rows
        t_alarm = float(diag.t[diag.first_alarm])
        lost = loss_of_control(rows, t_alarm)
        if lost is not None and np.sum(rows[schema.TIME].to_numpy() < lost) >= self.fdd_.min_samples:
            rows = rows[rows[schema.TIME].to_numpy() < lost]
            diag = self.fdd_.diagnose(monitor_frame(rows, 0))[0]
            notes.append(f"loss of control at {lost:.2f} s (attitude error over {LOSS_OF_CONTROL_DEG:g} deg): "
                         "the rows after it are not scored or explained")
        sat = saturated_motors(rows, t_alarm, t_alarm + SATURATION_WINDOW_S)
        if sat:
            diag.evidence.append("saturation: " + ", ".join(
                f"motor {i} at its maximum command for {s_:.2f} s" for i, s_ in sorted(sat.items()))
                + f" within {SATURATION_WINDOW_S:g} s of the first alarm")
        return diag, rows

    # ---------------------------------------------------------------------- persistence
    def save(self, path):
        """Save as a zip of JSON and .npz (no pickle), loadable by `FlightFDD.load`."""
        from dataclasses import asdict as _asdict

        from quadfdd.io.persist import prefix_arrays, save_bundle

        self._check_fitted()
        fdd_meta, fdd_arrays = self.fdd_.to_bundle()
        meta = {"options": {k: getattr(self, k) for k in ("angles", "heading_tau", "segment", "n_components",
                                                          "alpha", "persistence", "contribution", "persistence_s",
                                                          "false_alarm_rate", "block_s", "explain_s", "slow_s")},
                "healthy_s": getattr(self, "healthy_s_", None),
                "angles_used": self.angles_used_, "rate_hz": self.rate_hz_, "airframe": _asdict(self.airframe_),
                "trained_on": self.trained_on_, "notes": self.notes_, "pipeline": fdd_meta}
        return save_bundle(path, BUNDLE_KIND, meta, prefix_arrays(fdd_arrays, "pipeline/"))

    @classmethod
    def load(cls, path) -> FlightFDD:
        """Load a model saved by `save`."""
        from quadfdd.diagnosis.pipeline import DoubleGranularityFDD
        from quadfdd.io.persist import load_bundle, select_arrays
        from quadfdd.jsonutil import all_finite
        from quadfdd.vehicle.airframe import Airframe

        meta, arrays = load_bundle(path, BUNDLE_KIND)
        try:
            self = cls(**meta["options"])
            self.angles_used_ = dict(meta["angles_used"])
            self.rate_hz_ = float(meta["rate_hz"])
            self.airframe_ = Airframe(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["airframe"].items()})
            self.trained_on_, self.notes_ = meta["trained_on"], meta["notes"]
            self.fdd_ = DoubleGranularityFDD.from_bundle(meta["pipeline"], select_arrays(arrays, "pipeline/"), path)
            if not (np.isfinite(self.rate_hz_) and self.rate_hz_ > 0):
                raise ValueError(f"rate_hz is {self.rate_hz_}, not a positive number")
            if not (isinstance(self.heading_tau, (int, float)) and np.isfinite(self.heading_tau) and self.heading_tau > 0):
                raise ValueError(f"heading_tau is {self.heading_tau!r}, not a positive number")
            if not all_finite(meta["options"]) or not set(self.angles_used_.values()) <= {"error", "raw", "highpass"}:
                raise ValueError("its options hold a value fit never writes (not finite, or an unknown angle input)")
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise QuadfddError(f"{path}: the model file is incomplete or damaged ({exc}); refit it with "
                               "'quadfdd log --train ... --save'") from None
        return self


def _weaker(a: str, b: str) -> str:
    """The angle input two logs both support: an error only when both have the setpoint."""
    return a if a == b else ("highpass" if "highpass" in (a, b) else "raw")


# ------------------------------------------------------------------------------- results
@dataclass
class LogScore:
    """What scoring one log found, against its fault label when it has one.

    Attributes
    ----------
    source, format : str
    rate_hz : float
    segment : dict
        The segment scored (start_s, stop_s, steady_s).
    scored_from_s, scored_to_s : float
        Time span of the scored rows.
    n_scored : int
    train : str
        How the monitors were trained.
    onset_s : float or None
        Labelled fault onset.
    detected : bool
        Whether the detection stage alarmed (`persistence` consecutive samples over a limit) anywhere.
    first_alarm_s : float or None
        Time of the first such alarm.
    detected_after_onset : bool or None
        Whether an alarm starts at or after the onset, or less than `EARLY_ALARM_S` (0.5 s) before it
        (label timing; None without a label).
    delay_s : float or None
        Onset to the first such alarm (negative when the data move before the label).
    false_alarm_rate : float or None
        Share of the scored samples more than `EARLY_ALARM_S` before the onset where the detection T²
        or SPE is over its limit (None without an onset or without scored samples before it).
    false_alarm_before_onset : bool or None
        Whether a persistent alarm starts more than `EARLY_ALARM_S` before the onset.
    alarm_rate : float
        Share of all scored samples over a detection limit.
    alarms_per_minute : float
        Persistent alarm episodes (starts of `persistence` consecutive samples over a limit) per minute
        of scored flight: on a healthy log, the false alarms per flight-minute the budget bounds.
    verdict : str
    channels : list of str
    component_type : str
    components : list of int
    component_names : list of str
    status, reason : str
        ``fault`` / ``no fault`` / ``inconclusive`` at the model's false-alarm budget, and why.
    components_after_onset : list of int or None
        Evaluation only, for a labelled log: the components named by the alarm episode that starts at
        or after the onset (the log's own verdict explains its first alarm, which may be a false one).
    stages : list of str
        The stages the model has.
    notes : list of str
    evidence : list of str
    diagnosis : Diagnosis
        The full result (not in `to_dict` unless asked).
    frame : DataFrame
        The scored rows (for the charts; never serialised).
    """

    source: str
    format: str
    rate_hz: float
    segment: dict
    scored_from_s: float
    scored_to_s: float
    n_scored: int
    train: str
    onset_s: float | None
    detected: bool
    first_alarm_s: float | None
    detected_after_onset: bool | None
    delay_s: float | None
    false_alarm_rate: float | None
    false_alarm_before_onset: bool | None
    alarm_rate: float
    alarms_per_minute: float
    verdict: str
    channels: list
    component_type: str
    components: list
    component_names: list
    stages: list
    notes: list
    evidence: list
    status: str = ""
    reason: str = ""
    components_after_onset: list | None = None
    diagnosis: object = field(repr=False, default=None)
    frame: object = field(repr=False, default=None)

    @classmethod
    def from_diagnosis(cls, meta, prep: PreparedLog, diag, persistence: int, train: str, notes, frame) -> LogScore:
        from quadfdd.diagnosis.pipeline import first_stretch

        t = np.asarray(diag.t, dtype=float)
        over = detection_over_limit(diag)
        onset = meta.get("fault_onset")
        far = pre_alarm = after = delay = None
        if onset is not None:
            # alarms up to EARLY_ALARM_S before the label are label timing (at 20 Hz the commands move a
            # sample before it), not false alarms: they count as detections with a negative delay
            pre = t < onset - EARLY_ALARM_S - 1e-9
            if pre.any():
                far = float(np.mean(over[pre]))
                pre_alarm = first_stretch(over[pre], persistence) is not None
            k = first_stretch(over[~pre], persistence)
            after = k is not None
            delay = None if k is None else float(t[~pre][k] - onset)
        return cls(source=meta["source"], format=meta["format"], rate_hz=float(meta["rate_hz"]),
                   segment=prep.segment, scored_from_s=float(t[0]), scored_to_s=float(t[-1]), n_scored=int(t.size),
                   train=train, onset_s=onset, detected=bool(diag.detected),
                   first_alarm_s=None if diag.first_alarm is None else float(t[diag.first_alarm]),
                   detected_after_onset=after, delay_s=delay, false_alarm_rate=far, false_alarm_before_onset=pre_alarm,
                   alarm_rate=float(np.mean(over)), alarms_per_minute=alarm_episodes(over, persistence) / max(
                       (t[-1] - t[0]) / 60.0, 1e-9) if t.size > 1 else 0.0,
                   verdict=diag.verdict(), channels=list(diag.channels),
                   component_type=diag.component_type, components=list(diag.components),
                   component_names=list(diag.component_names), stages=list(diag.stages),
                   notes=list(prep.notes) + [n for n in notes if n not in prep.notes], evidence=list(diag.evidence),
                   status=diag.status, reason=diag.reason, diagnosis=diag, frame=frame)

    def to_dict(self, diagnosis: bool = False) -> dict:
        """A JSON-able dict (with the full diagnosis when `diagnosis`)."""
        from quadfdd.jsonutil import jsonable

        d = {k: v for k, v in asdict(self).items() if k not in ("diagnosis", "frame")}
        if diagnosis and self.diagnosis is not None:
            d["diagnosis"] = self.diagnosis.to_dict()
        return jsonable(d)

    def row(self) -> dict:
        """One line of the per-log summary table (`summary_row`)."""
        return summary_row(self.to_dict())

    def plot(self):
        """Stage statistics against their limits and the log's signals on one time axis; returns the figure."""
        from quadfdd.report.flight import log_chart

        return log_chart(self)


def summary_row(score: dict) -> dict:
    """One line of the per-log summary table from a `LogScore.to_dict()`."""
    verdict = score.get("status") or ("fault" if score["detected"] else "no fault")
    motors = ",".join(str(c) for c in score["components"]) or "-"
    if verdict == "inconclusive" and motors != "-":  # named by an uncalibrated alarm: a candidate, not a fault
        motors = f"candidate {motors}"
    return {"log": score["source"], "scored_s": f"{score['scored_from_s']:.1f}-{score['scored_to_s']:.1f}",
            "onset_s": score["onset_s"], "first_alarm_s": score["first_alarm_s"], "delay_s": score["delay_s"],
            "false_alarm_rate": score["false_alarm_rate"], "alarm_rate": score["alarm_rate"], "verdict": verdict,
            "type": score["component_type"] if score["detected"] else "-", "motors": motors}


def alarm_episodes(over, k: int) -> int:
    """How many times `k` consecutive True values start anew in `over` (an episode ends at a False)."""
    over = np.asarray(over, dtype=bool)
    k = max(int(k), 1)
    if over.size < k:
        return 0
    run = np.convolve(over.astype(int), np.ones(k, dtype=int), mode="valid") == k
    return int(np.sum(run[1:] & ~run[:-1]) + run[0]) if run.size else 0


def detection_over_limit(diag) -> np.ndarray:
    """Per scored sample: is the detection T² or SPE over its limit."""
    return diag.stages["detection"].over_limit()


def read_options(rate_hz=None, airframe=None, battery_voltage=None) -> dict:
    """Keyword arguments of `read_log` that a scoring job passes on (None values dropped)."""
    return {k: v for k, v in {"rate_hz": rate_hz, "airframe": airframe, "battery_voltage": battery_voltage}.items()
            if v is not None}


def score_log(path, model: FlightFDD | None = None, train_seconds: float = 10.0, *, read=None,
              **options) -> LogScore:
    """Score one log file: with a fitted `model`, its whole best segment; without, train a fresh
    `FlightFDD(**options)` on the first `train_seconds` of the segment and score the rest.

    Parameters
    ----------
    path : str or Path
    model : FlightFDD, optional
    train_seconds : float
        Used without a model.
    read : dict, optional
        `read_log` options (rate_hz, airframe, battery_voltage). With a model the log is read at the
        model's rate.
    """
    from quadfdd.io.logs import read_log

    read = dict(read or {})
    if model is not None:
        model._check_fitted()
        read["rate_hz"] = model.rate_hz_
        read.setdefault("airframe", model.airframe_)
        log = read_log(path, **read)
        names = ", ".join(p["source"] for p in model.trained_on_)
        return model.score(log, train=f"the healthy log(s) {names}")
    log = read_log(path, **read)
    fresh = FlightFDD(**options).fit([log], train_seconds=train_seconds)
    seg_start = fresh.trained_on_[0]["segment"]["start_s"]
    return fresh.score(log, start=seg_start + float(train_seconds),
                       train=f"the first {float(train_seconds):g} s of its own segment (steady rows)")
