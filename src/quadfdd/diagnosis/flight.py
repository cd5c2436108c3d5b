"""The double-granularity procedure on real flight logs: train on healthy flights, score, summarise.

Scoring is the causal `quadfdd.diagnosis.scorer.FlightScorer` over every sample of a log (the same
object `quadfdd live` feeds one sample at a time). Training turns healthy logs
(`quadfdd.io.logs.FlightLog`) into the pipeline's input in four documented steps:

1. **Segment**: the best analysable segment (`quadfdd.io.timeline.segments.select_segment`: armed, airborne,
   enough steady flight; thresholds configurable). Its steady hover (take-off climb and landing
   descent trimmed) sets the operating envelope (`scorer.Envelope`); training then takes the rows the
   scorer would score: past the take-off transient (`scorer.Settling`), inside the envelope, measured
   (not repaired by the reader).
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

The pipeline runs with ``fine="auto"`` (drive residuals where ``Vc*`` exist, else the effectiveness
and trim residuals, else the paper's fine variables), ``statistic_rule="isolating"`` (four motor
voltages leave the motor monitor one residual dimension, where SPE contributions are the same for every
sample and cannot name a motor), ``causal=True`` (every variable computed from the past samples
alone) and a per-minute budget shared by the fast, slow and motor rules.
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


def prepare_log(log, used: dict[str, str], heading_tau: float = HEADING_TAU_S, thresholds=None,
                trim: bool = True) -> PreparedLog:
    """Segment, angle transform and rotor-speed handling of one log (module docstring, steps 1-3).

    The landing descent (seen from the whole segment) is always left out; the take-off climb when
    `trim` (the training rows keep it: the scorer's own take-off rule, `scorer.Settling`, picks them)."""
    from quadfdd.io.timeline.segments import select_segment

    source = log.meta["source"]
    try:
        segs = select_segment(log.frame, **(thresholds or {}))
    except QuadfddError as exc:
        raise QuadfddError(f"{source}: {exc}") from None
    seg = segs.best
    frame = segs.select(log.frame, seg)
    notes = []
    frame, hover = trim_takeoff(frame) if trim else (frame, None)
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
#: the named motors must explain this share of the fine statistic (`DoubleGranularityFDD.name_share`)
NAME_SHARE = 0.95
#: a first alarm this long (s) before a labelled onset is a false one (not label timing)
EARLY_ALARM_S = 0.5
#: how far (a share) the operating envelope reaches past what the healthy training flight covered
ENVELOPE_MARGIN = 0.10
#: seconds from the first alarm that the contributions explain: the fault's first effect, before the
#: attitude loop's reaction (its time constant is of this order) spreads the commands over every motor.
#: Measured on the shared logs (`benchmarks/flight_logs.py` prints the sensitivity): at 20 Hz a window of
#: 0.15 s or more lets the pitch loop's reaction, which raises the other front motor too, co-name it
EXPLAIN_S = 0.1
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
    """Double-granularity FDD fitted on flight logs, scored by one causal scorer
    (`quadfdd.diagnosis.scorer.FlightScorer`, the same for a log and a live stream).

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
        False alarms per flight-minute the verdict may make (default 0.01), shared between the fast,
        slow and motor rules, each calibrated on blocks of `block_s` seconds of the healthy training
        flight (`quadfdd.diagnosis.calibration.ar_calibrate`); with too little healthy flight the
        verdict is ``inconclusive`` and says how much is needed.
    block_s : float
    explain_s : float
        Seconds from the first alarm that the contributions explain (default `EXPLAIN_S`; at least one
        sample).
    slow_s : float or None
        Window (s) of the slow rule: the trailing mean of the detection statistic, calibrated to its
        share of the budget; None: no slow rule.
    envelope_margin : float
        How far (a share) the operating envelope reaches past what the training flight covered
        (`quadfdd.diagnosis.scorer.Envelope`).

    Attributes
    ----------
    fdd_ : DoubleGranularityFDD
    angles_used_ : dict str -> str
    rate_hz_ : float
        Rate of the training logs; logs scored with this model are read at it.
    airframe_ : Airframe
    envelope_ : Envelope
    trained_on_ : list of dict
        Source, segment and training window of each training log.
    notes_ : list of str
    """

    def __init__(self, angles="auto", heading_tau=HEADING_TAU_S, segment=None, n_components=0.90, alpha=0.99,
                 persistence=3, contribution="paper", persistence_s=0.1, false_alarm_rate=0.01, block_s=5.0,
                 explain_s=EXPLAIN_S, slow_s=SLOW_S, envelope_margin=ENVELOPE_MARGIN):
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
        self.envelope_margin = envelope_margin

    OPTIONS = ("angles", "heading_tau", "segment", "n_components", "alpha", "persistence", "contribution",
               "persistence_s", "false_alarm_rate", "block_s", "explain_s", "slow_s", "envelope_margin")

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
                                    name_share=NAME_SHARE, slow_s=self.slow_s, causal=True)

    def fit(self, logs, train_seconds=None) -> FlightFDD:
        """Fit on the steady rows of each log's best segment (or of its first `train_seconds` s).

        Parameters
        ----------
        logs : list of FlightLog
            Healthy logs, same airframe and rate.
        train_seconds : float, optional
            Train on the first seconds of each segment only.
        """
        from quadfdd.diagnosis.scorer import Envelope, Settling, condition
        from quadfdd.io.timeline.segments import split_train

        if not logs:
            raise QuadfddError("give at least one healthy log to train on")
        if not (isinstance(self.heading_tau, (int, float)) and self.heading_tau > 0):
            raise QuadfddError(f"heading_tau must be a positive number of seconds, got {self.heading_tau!r}")
        m = self.envelope_margin
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (np.isfinite(m) and 0 <= m < 1):
            raise QuadfddError(f"envelope_margin must be a share in [0, 1), got {m!r}")
        rates = {float(log.meta["rate_hz"]) for log in logs}
        frames = {log.airframe.name for log in logs}
        if len(rates) > 1 or len(frames) > 1:
            raise QuadfddError(f"the training logs differ in rate ({sorted(rates)} Hz) or airframe ({sorted(frames)}); "
                               "read them at one rate (rate_hz=) with one airframe")
        used = {}
        for log in logs:  # the angle transform must be one that every training log supports
            mine = angle_inputs(log.frame.columns, self.angles)
            used = mine if not used else {a: (u if u == mine[a] else _weaker(u, mine[a])) for a, u in used.items()}
        preps, windows, steady = [], [], []
        for log in logs:
            # the envelope comes from the steady hover (take-off climb and landing descent trimmed); the
            # training rows from the segment past the take-off transient as the scorer sees it
            hover = prepare_log(log, used, self.heading_tau, self.segment).frame
            prep = prepare_log(log, used, self.heading_tau, self.segment, trim=False)
            rows = prep.frame
            if train_seconds is not None:
                cut = split_train(rows, train_seconds).score[schema.TIME].iloc[0]
                rows, hover = rows[rows[schema.TIME].to_numpy() < cut], hover[hover[schema.TIME].to_numpy() < cut]
                windows.append(f"first {float(train_seconds):g} s of the segment")
            else:
                windows.append("the segment")
            repaired = rows["repaired"].to_numpy(dtype=bool) if "repaired" in rows else np.zeros(len(rows), dtype=bool)
            keep = hover["steady"].to_numpy(dtype=bool).copy()
            if "repaired" in hover:
                keep &= ~hover["repaired"].to_numpy(dtype=bool)
            steady.append(hover[keep])
            preps.append((log, prep, rows, repaired))
        # the envelope: what the steady healthy flight covered; training then takes every row the scorer
        # would score (past the take-off transient, inside the envelope), never what the reader repaired
        steady = pd.concat(steady, ignore_index=True)
        if len(steady) < MIN_STRETCH:
            raise QuadfddError(f"{len(steady)} steady samples in the training logs; train on longer healthy flights "
                               "or relax the steadiness thresholds")
        self.airframe_ = logs[0].airframe
        self.envelope_ = Envelope.fit({c: steady[c].to_numpy() for c in steady.columns}, self.airframe_.n_motors,
                                      float(self.envelope_margin))
        parts, flights, self.trained_on_, notes = [], [], [], []
        for (log, prep, rows, repaired), window in zip(preps, windows):
            cols = {c: rows[c].to_numpy() for c in rows.columns}
            throttle, tilt = condition(cols, self.airframe_.n_motors)
            # the rows the scorer would score: past the take-off transient (the same rule; the segment starts
            # `skip_start` after take-off already), inside the envelope, measured
            settling = Settling.mask(cols[schema.TIME], self.envelope_.reached(throttle), 0.0) \
                if train_seconds is None else np.zeros(len(rows), dtype=bool)
            inside = self.envelope_.inside(throttle, tilt) & ~_long_runs(repaired, MIN_STRETCH) & ~settling
            stretches = steady_stretches(rows.assign(steady=inside), MIN_STRETCH)
            if not stretches:
                raise QuadfddError(f"{log.meta['source']}: no {MIN_STRETCH} consecutive samples inside the operating "
                                   f"envelope in {window} to train on; train on more seconds or relax the "
                                   "steadiness thresholds")
            for part in stretches:
                parts.append(monitor_frame(part, len(parts)))
                flights += [len(self.trained_on_)] * len(part)
            self.trained_on_.append({"source": log.meta["source"], "segment": prep.segment, "window": window,
                                     "n_samples": int(sum(len(p) for p in stretches))})
            # what was trimmed from a training log is about that log, not about the logs it scores
            own = [f"training log {log.meta['source']}: {n}" if n.startswith(("take-off", "landing")) else n
                   for n in prep.notes]
            notes += [n for n in own if n not in notes]
        self.angles_used_, self.rate_hz_ = used, rates.pop()
        self.fdd_ = self._pipeline(self.airframe_, self.rate_hz_).fit(pd.concat(parts, ignore_index=True), flights)
        healthy_s = sum(p["n_samples"] for p in self.trained_on_) / self.rate_hz_
        self.healthy_s_ = healthy_s
        self.notes_ = notes + self._calibration_notes(len(logs))
        return self

    def _calibration_notes(self, n_logs: int) -> list[str]:
        cal, notes = self.fdd_.calibration_, []
        healthy_s = self.healthy_s_
        if cal.get("scale") is not None:
            rules = cal.get("rules", {})
            parts = []
            for name, what in (("fast", "detection limits"), ("slow", f"the {cal.get('slow_s', 0):g} s mean's limit"),
                               ("motor", "motor-stage limits")):
                r = rules.get(name)
                if r and r.get("scale") is not None:
                    lo, hi = r.get("scale_interval", [r["scale"], r["scale"]])
                    parts.append(f"{what} x {r['scale']:.2f} (point {r.get('scale_point', r['scale']):.2f}, "
                                 f"bootstrap 5-95 % {lo:.2f}-{hi:.2f})")
            notes.append(f"false-alarm budget {cal['budget']:g} per flight-minute, {cal.get('budget_share', 0):.3g} to "
                         f"each rule, calibrated on {cal['n_groups']} held-out blocks of {self.block_s:g} s "
                         f"({healthy_s:.0f} s of steady healthy flight in {n_logs} log(s)): " + "; ".join(parts))
            notes.append(f"the budget's tail is modelled (an AR model of the held-out statistic, simulated) from "
                         f"{cal.get('held_out_minutes', 0):.1f} held-out minutes; counting it would need about "
                         f"{cal.get('minutes_to_count', 0):.0f} minutes of healthy flight")
            notes.append("each held-out block was scored by monitors fitted on the other training flights: the limits "
                         "hold the flight-to-flight differences" if cal.get("held_out_across_flights") else
                         "trained on one flight: each held-out block was scored by monitors fitted on the rest of the "
                         "same flight, so flight-to-flight differences (battery, load, wind) are not in the limits; "
                         "train on two healthy flights or more")
        elif cal.get("status") == "inconclusive":
            notes.append(f"false-alarm budget not calibrated ({healthy_s:.0f} s of steady healthy flight in "
                         f"{n_logs} log(s)): {cal['reason']}")
        for stage, why in self.fdd_.skipped_.items():
            notes.append(f"{stage} stage absent: {why}")
        notes += [f"{stage} stage uses the {how} variables ({', '.join(self.fdd_.variables_[stage])})"
                  for stage, how in self.fdd_.fine_used_.items()]
        if "rotor" in self.fdd_.monitors_:
            notes.append("the rotor stage is not scored: its variables need the rotor speeds' history, which the "
                         "causal scorer does not stream")
        return notes

    def _check_fitted(self):
        if not hasattr(self, "fdd_"):
            raise NotFittedError("FlightFDD is not fitted: call fit(logs) or load a model file first")

    def _stream(self) -> SegmentStream:
        """The stateful transform of one airborne segment: angles and every stage's variables."""
        return SegmentStream(self)

    def scorer(self, **options):
        """A fresh causal `FlightScorer` of one flight with this model."""
        from quadfdd.diagnosis.scorer import FlightScorer

        return FlightScorer(self, **options)

    def score(self, log, start: float | None = None, train: str = "") -> LogScore:
        """Score every airborne sample of `log` (from `start` s on) with the causal scorer and summarise
        against its fault label.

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
        frame = log.frame
        if start is not None:
            frame = frame[frame[schema.TIME].to_numpy() >= start - 1e-9]
        missing = [r for a, r in zip(schema.ANGLES, schema.REFS) if self.angles_used_[a] == "error" and r not in frame]
        if missing:
            raise QuadfddError(f"{source}: the model uses the angle errors, but the log has no setpoint "
                               f"{', '.join(missing)}; fit a model with angles='raw' for logs without setpoints")
        scorer = self.scorer()
        scorer.feed({c: frame[c].to_numpy() for c in frame.columns})
        result = scorer.finish()
        if result["counts"]["scored"] < 2 and result["status"] != "fault":
            raise QuadfddError(f"{source}: only {result['counts']['scored']} airborne samples inside the model's "
                               "envelope to score; give a longer flight or train on fewer seconds")
        reader = [n for n in log.meta.get("notes", []) if n]
        notes = [*reader, *[n for n in self.notes_ if n not in reader]]
        return LogScore.from_result(log.meta, result, scorer, train, notes, frame)

    # ---------------------------------------------------------------------- persistence
    def save(self, path):
        """Save as a zip of JSON and .npz (no pickle), loadable by `FlightFDD.load`."""
        from dataclasses import asdict as _asdict

        from quadfdd.io.persist import prefix_arrays, save_bundle

        self._check_fitted()
        fdd_meta, fdd_arrays = self.fdd_.to_bundle()
        meta = {"options": {k: getattr(self, k) for k in self.OPTIONS},
                "healthy_s": getattr(self, "healthy_s_", None), "envelope": self.envelope_.to_dict(),
                "angles_used": self.angles_used_, "rate_hz": self.rate_hz_, "airframe": _asdict(self.airframe_),
                "trained_on": self.trained_on_, "notes": self.notes_, "pipeline": fdd_meta}
        return save_bundle(path, BUNDLE_KIND, meta, prefix_arrays(fdd_arrays, "pipeline/"))

    @classmethod
    def load(cls, path) -> FlightFDD:
        """Load a model saved by `save`."""
        from quadfdd.diagnosis.pipeline import DoubleGranularityFDD
        from quadfdd.diagnosis.scorer import Envelope
        from quadfdd.io.persist import load_bundle, select_arrays
        from quadfdd.jsonutil import all_finite
        from quadfdd.vehicle.airframe import Airframe

        meta, arrays = load_bundle(path, BUNDLE_KIND)
        if "envelope" not in meta:
            raise QuadfddError(f"{path}: the model was saved by an earlier quadfdd, before the causal scorer and its "
                               "operating envelope; refit it with 'quadfdd log --train ... --save'")
        try:
            self = cls(**meta["options"])
            self.angles_used_ = dict(meta["angles_used"])
            self.rate_hz_ = float(meta["rate_hz"])
            self.airframe_ = Airframe(**{k: tuple(v) if isinstance(v, list) else v for k, v in meta["airframe"].items()})
            self.trained_on_, self.notes_ = meta["trained_on"], meta["notes"]
            self.healthy_s_ = meta.get("healthy_s")
            self.envelope_ = Envelope.from_dict(meta["envelope"])
            self.fdd_ = DoubleGranularityFDD.from_bundle(meta["pipeline"], select_arrays(arrays, "pipeline/"), path)
            if not self.fdd_.causal:
                raise ValueError("its pipeline is not causal")
            if not (np.isfinite(self.rate_hz_) and self.rate_hz_ > 0):
                raise ValueError(f"rate_hz is {self.rate_hz_}, not a positive number")
            if not (isinstance(self.heading_tau, (int, float)) and np.isfinite(self.heading_tau) and self.heading_tau > 0):
                raise ValueError(f"heading_tau is {self.heading_tau!r}, not a positive number")
            if not all_finite(meta["options"]) or not set(self.angles_used_.values()) <= {"error", "raw", "highpass"}:
                raise ValueError("its options hold a value fit never writes (not finite, or an unknown angle input)")
            if set(self.angles_used_) != set(schema.ANGLES):
                raise ValueError(f"its angle inputs {sorted(self.angles_used_)} are not psi, theta, phi")
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise QuadfddError(f"{path}: the model file is incomplete or damaged ({exc}); refit it with "
                               "'quadfdd log --train ... --save'") from None
        return self


class SegmentStream:
    """The stateful transform of one airborne segment for the causal scorer: the angles as the model
    monitors them (the heading's high-pass filter carried from sample to sample) and each scored stage's
    variables (the secondary variables' causal stream, `SecondaryStream`)."""

    def __init__(self, model: FlightFDD):
        self.model = model
        self.fdd = model.fdd_
        self.heading = HeadingHighPass(model.heading_tau)
        self.secondary = self.fdd.secondary_.stream()

    def angles(self, cols) -> np.ndarray:
        """(n, 3) angles psi, theta, phi as the model monitors them."""
        n = len(cols[schema.TIME])
        out = np.empty((n, 3))
        for i, (angle, ref) in enumerate(zip(schema.ANGLES, schema.REFS)):
            how = self.model.angles_used_[angle]
            value = np.asarray(cols[angle], dtype=float)
            if how == "error":
                out[:, i] = value - np.asarray(cols[ref], dtype=float)
            elif how == "highpass":
                t = np.asarray(cols[schema.TIME], dtype=float)
                out[:, i] = [self.heading.step(float(a), float(b)) for a, b in zip(t, value)]
            else:
                out[:, i] = value
        return out

    def stage_inputs(self, cols, angles) -> dict:
        """Each scored stage's variables, (n, m_stage) in the stage's order."""
        feats = dict(cols)
        feats.update(zip(schema.ANGLES, angles.T))
        feats.update(self.secondary.transform(feats))
        out = {}
        for stage in ("detection", "coarse", "motor"):
            if stage in self.fdd.monitors_:
                out[stage] = np.column_stack([np.asarray(feats[v], dtype=float) for v in self.fdd.variables_[stage]])
        return out


def _long_runs(mask: np.ndarray, n: int) -> np.ndarray:
    """`mask` kept only on its runs of at least `n` consecutive True values: a reader's short repairs (a gap
    of a few samples bridged) stay in training, so that they do not cut its stretches into pieces too
    short to learn from or to calibrate on; longer ones are left out."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    out = np.zeros_like(mask)
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if b - a >= n:
            out[a:b] = True
    return out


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
        The airborne span scored (start_s, stop_s).
    scored_from_s, scored_to_s : float
        Time span of the airborne samples.
    n_scored : int
        Samples the rules scored (airborne, inside the envelope, not repaired).
    train : str
        How the monitors were trained.
    onset_s : float or None
        Labelled fault onset.
    detected : bool
        Whether any rule alarmed (or the vehicle lost control).
    first_alarm_s : float or None
        Start of the first alarm episode.
    first_rule : str or None
        The rule of the first episode: ``fast``, ``slow``, ``motor`` or ``loss of control``.
    episodes : list of dict
        Every alarm episode (rule, start_s, confirmed_s, stop_s, peak, explanation).
    detected_after_onset : bool or None
        Whether an episode starts at or after the onset, or less than `EARLY_ALARM_S` (0.5 s) before it
        (label timing; None without a label).
    delay_s : float or None
        Onset to the first such episode (negative when the data move before the label).
    pre_onset_alarm_share : float or None
        Share of the scored samples more than `EARLY_ALARM_S` before the onset where the detection
        statistic is over its calibrated limit (None without an onset or without samples before it).
    false_alarm_before_onset : bool or None
        Whether an episode starts more than `EARLY_ALARM_S` before the onset.
    alarm_rate : float
        Share of the scored samples over the detection stage's calibrated limit.
    alarms_per_minute : float
        Alarm episodes per minute of scored flight (on a healthy log: the false alarms per
        flight-minute the budget bounds).
    outside_share, repaired_share : float
        Shares of the airborne samples outside the model's operating envelope, and repaired by the reader.
    loss_of_control : dict or None
        When and how the vehicle lost control (time, channel, pinned motors).
    counts : dict
        Samples seen, unusable (non-finite), without setpoint, grounded, airborne, outside, repaired, scored.
    calibration : dict
        The limits the rules used (scale, its bootstrap interval, the held-out minutes behind it).
    verdict : str
    channels : list of str
    component_type : str
    components : list of int
    component_names : list of str
    status, reason : str
        ``fault`` / ``no fault`` / ``inconclusive`` at the model's false-alarm budget, and why.
    components_after_onset : list of int or None
        Evaluation only, for a labelled log: the components named by the episode that starts at or
        after the onset (the log's own verdict explains its first episode, which may be a false one).
    stages : list of str
    notes : list of str
    evidence : list of str
    diagnosis : Diagnosis
        The scored samples' statistics per stage, for the charts (not in `to_dict` unless asked).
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
    pre_onset_alarm_share: float | None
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
    first_rule: str | None = None
    episodes: list = field(default_factory=list)
    outside_share: float = 0.0
    repaired_share: float = 0.0
    loss_of_control: dict | None = None
    counts: dict = field(default_factory=dict)
    calibration: dict = field(default_factory=dict)
    components_after_onset: list | None = None
    diagnosis: object = field(repr=False, default=None)
    frame: object = field(repr=False, default=None)

    @classmethod
    def from_result(cls, meta, result: dict, scorer, train: str, notes, frame) -> LogScore:
        """The summary of a `FlightScorer.finish` result (`scorer` holds the scored series)."""
        series = scorer.series
        t = np.asarray(series["t"], dtype=float)
        over = np.asarray(series["ratio"], dtype=float) > scorer.fast_scale
        onset = meta.get("fault_onset")
        episodes = result["episodes"]
        share = pre_alarm = after = delay = None
        after_onset = None
        if onset is not None:
            # episodes up to EARLY_ALARM_S before the label are label timing (at 20 Hz the commands move a
            # sample before it), not false alarms: they count as detections with a negative delay
            pre = t < onset - EARLY_ALARM_S - 1e-9
            if pre.any():
                share = float(np.mean(over[pre]))
            pre_alarm = any(e["start_s"] < onset - EARLY_ALARM_S - 1e-9 for e in episodes)
            late = [e for e in episodes if e["start_s"] >= onset - EARLY_ALARM_S - 1e-9]
            after = bool(late)
            delay = float(late[0]["start_s"] - onset) if late else None
            if late and late[0].get("explanation"):
                after_onset = list(late[0]["explanation"]["components"])
        status = result["status"]
        diag = _charted_diagnosis(scorer, result)
        lost = result["loss_of_control"]
        if status == "inconclusive":
            verdict = f"inconclusive: {result['reason']}"
        elif lost is not None:
            verdict = (f"fault: loss of control at {lost['t']:.2f} s in channel {lost['channel']}; components: "
                       + (", ".join(result["component_names"]) or "none named"))
        else:
            verdict = diag.verdict()
        cal = scorer.fdd.calibration_ or {}
        calib = {k: cal.get(k) for k in ("status", "method", "budget", "budget_share", "n_groups", "held_out_minutes",
                                         "minutes_to_count", "scale", "slow_limit", "motor_scale")}
        calib["rules"] = {name: {k: r.get(k) for k in ("scale", "scale_point", "scale_interval", "ar_order", "floored")}
                          for name, r in cal.get("rules", {}).items()}
        span = result["scored_from_s"], result["scored_to_s"]
        minutes = t.size * scorer.dt / 60.0
        return cls(source=meta["source"], format=meta["format"], rate_hz=float(meta["rate_hz"]),
                   segment={"start_s": span[0], "stop_s": span[1]},
                   scored_from_s=float(span[0]) if span[0] is not None else float("nan"),
                   scored_to_s=float(span[1]) if span[1] is not None else float("nan"), n_scored=int(t.size),
                   train=train, onset_s=onset, detected=bool(result["detected"] or lost is not None),
                   first_alarm_s=result["first_alarm_s"] if lost is None or result["first_alarm_s"] is not None
                   else lost["t"], first_rule=result["first_rule"], episodes=episodes,
                   detected_after_onset=after, delay_s=delay, pre_onset_alarm_share=share,
                   false_alarm_before_onset=pre_alarm,
                   alarm_rate=float(np.mean(over)) if over.size else 0.0,
                   alarms_per_minute=(len(episodes) / minutes) if minutes > 0 else 0.0,
                   verdict=verdict, channels=list(result["channels"]), component_type=result["component_type"],
                   components=list(result["components"]), component_names=list(result["component_names"]),
                   stages=list(scorer.fdd.monitors_), notes=list(dict.fromkeys(notes)), evidence=list(result["evidence"]),
                   status=status, reason=result["reason"], outside_share=float(result["outside_share"]),
                   repaired_share=float(result["repaired_share"]), loss_of_control=lost, counts=result["counts"],
                   calibration=calib, components_after_onset=after_onset, diagnosis=diag,
                   frame=frame[np.isin(frame[schema.TIME].to_numpy(), t)].reset_index(drop=True))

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


def _charted_diagnosis(scorer, result: dict):
    """A `Diagnosis` holding the scored samples' statistics per stage and the lead episode's explanation."""
    from quadfdd.diagnosis.result import Diagnosis, StageResult

    series, fdd = scorer.series, scorer.fdd
    t = list(series["t"])
    first = result["first_alarm_s"]
    first_idx = int(np.searchsorted(np.asarray(t), first)) if first is not None and t else None
    lead = next((e for e in result["episodes"] if e["start_s"] == first), None) if first is not None else None
    exp = (lead or {}).get("explanation") or {}
    stages = {}
    for s in scorer.stages:
        mon = fdd.monitors_[s]
        stages[s] = StageResult(variables=list(fdd.variables_[s]), t2=list(series[f"{s}_t2"]),
                                spe=list(series[f"{s}_spe"]), t2_limit=float(mon.t2_limit_),
                                spe_limit=float(mon.spe_limit_), alarmed=first is not None,
                                first_alarm=first_idx if s == "detection" else None, strength=float("nan"),
                                statistic=exp.get("statistics", {}).get(s, "t2"),
                                contributions=dict(exp.get("contributions", {}).get(s, {})))
    det = stages["detection"]
    if scorer.slow_limit is not None:
        det.slow, det.slow_limit = list(series["slow"]), float(scorer.slow_limit)
    diag = Diagnosis(run=0, label=None, detected=bool(result["detected"]), first_alarm=first_idx, delay=None,
                     stages=stages, channels=list(result["channels"]),
                     channel_by_type=dict(exp.get("channel_by_type", {})), physics_channel=exp.get("physics_channel"),
                     component_type=result["component_type"], components=list(result["components"]),
                     component_names=list(result["component_names"]), evidence=list(result["evidence"]), t=t,
                     status=result["status"], reason=result["reason"])
    return diag


def summary_row(score: dict) -> dict:
    """One line of the per-log summary table from a `LogScore.to_dict()`."""
    def _s(v):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.1f}"

    return {"log": score["source"], "scored_s": f"{_s(score['scored_from_s'])}-{_s(score['scored_to_s'])}",
            "onset_s": score["onset_s"], "first_alarm_s": score["first_alarm_s"], "rule": score.get("first_rule") or "-",
            "delay_s": score["delay_s"], "pre_onset_alarm_share": score["pre_onset_alarm_share"],
            "outside": f"{100 * score.get('outside_share', 0):.0f} %", "alarm_rate": score["alarm_rate"],
            "verdict": score.get("status") or ("fault" if score["detected"] else "no fault"),
            "type": score["component_type"] if score["detected"] else "-",
            "motors": ",".join(str(c) for c in score["components"]) or "-"}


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
