"""The double-granularity procedure on real flight logs: train on healthy flights, score, summarise.

Scoring is the causal `quadfdd.flight.scoring.scorer.FlightScorer` over every sample of a log (the same
object `quadfdd live` feeds one sample at a time). Training turns healthy logs
(`quadfdd.logs.flight_log.FlightLog`) into the pipeline's input in four documented steps:

1. **Segment**: the best analysable segment (`quadfdd.logs.timeline.segments.select_segment`: armed, airborne,
   enough steady flight; thresholds configurable). Its steady hover (take-off climb and landing
   descent trimmed) sets the operating envelope (`envelope.Envelope`); training then takes the rows the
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

from pathlib import Path

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import DamagedModelError, OutdatedModelError, QuadfddError
from quadfdd.core.estimator import Instance, Interval, Options, ParamsMixin, check_is_fitted
from quadfdd.core.persist import Saved, nest, unnest
from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.budget.calibrator import Calibrator
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.parts import PARTS
from quadfdd.fdd.run_window import RunWindow
from quadfdd.flight.columns import Overlay
from quadfdd.flight.log_score import LogScore
from quadfdd.flight.prep import (
    ANGLE_MODES,
    BUNDLE_KIND,
    ENVELOPE_MARGIN,
    EXPLAIN_S,
    HEADING_TAU_S,
    MIN_STRETCH,
    NAME_SHARE,
    SLOW_S,
    HeadingHighPass,
    angle_inputs,
    flight_params,
    long_runs,
    monitor_frame,
    prepare_log,
    steady_stretches,
)
from quadfdd.flight.training_flights import calibration_notes, mixed_vehicles, one_rate, unusual, unusual_notes
from quadfdd.monitoring.pca import PCAMonitor
from quadfdd.vehicle.params import airframe_from_dict, airframe_to_dict

#: the parts of `DoubleGranularityFDD` a flight model configures (the variables and centring are the flights')
FLIGHT_PARTS = ("monitor", "alarm", "calibrator", "namer")
#: without a model fitted on other flights, a log trains on its own first seconds (s)
SELF_TRAIN_S = 10.0


class FlightFDD(ParamsMixin, Saved):
    """Double-granularity FDD fitted on flight logs, scored by one causal scorer
    (`quadfdd.flight.scoring.scorer.FlightScorer`, the same for a log and a live stream).

    Parameters
    ----------
    angles : {"auto", "error", "raw"}
        How the angles enter (module docstring, step 2).
    heading_tau : float
        Time constant (s) of the moving mean of a heading without setpoint.
    segment : dict, optional
        Thresholds passed to `select_segment` (min_throttle, max_tilt, max_rate, min_duration, skip_start).
    envelope_margin : float
        How far (a share) the operating envelope reaches past what the training flight covered
        (`quadfdd.flight.scoring.envelope.Envelope`).
    train_seconds : float or None
        Train on the first seconds of each log's segment only (its steady rows); None: on the whole
        segment past the take-off transient.
    keep_unusual : bool
        Keep a training flight the others call unusual in the model and its limits (default: left out,
        and named in the notes).
    monitor : PCAMonitor, optional
        The monitor every stage clones; default ``PCAMonitor(n_components=0.90, alpha=0.99,
        t2_limit="empirical", spe_limit="empirical")``.
    alarm : AlarmRule, optional
        Default ``AlarmRule(persistence_s=0.1, slow_s=SLOW_S)``: 0.1 s over a limit (at least 2
        samples, turned into samples at the training logs' rate) make an alarm; the slow rule's window
        (None: no slow rule).
    calibrator : Calibrator, optional
        Default ``Calibrator(false_alarm_rate=0.01, unit="minute", block_s=5.0)``: false alarms per
        flight-minute the verdict may make, shared between the fast, slow and motor rules, each
        calibrated on blocks of `block_s` seconds of the healthy training flight
        (`quadfdd.fdd.budget.peak_limits.ar_calibrate`); with too little healthy flight the verdict is
        ``inconclusive`` and says how much is needed. The unit is always ``"minute"``.
    namer : Namer, optional
        Default ``Namer(contribution="paper", statistic_rule="isolating", explain_s=EXPLAIN_S,
        name_share=NAME_SHARE)``: the contributions explain `explain_s` s from the first alarm (four
        motor voltages leave the motor monitor one residual dimension, where SPE contributions cannot
        name a motor: the isolating statistic).

    The parts are those of `DoubleGranularityFDD`, configured the same way: ``get_params()`` shows each
    part's parameters as ``part__name`` and ``set_params(calibrator__block_s=10)`` sets one.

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
    left_out_ : list of str
        Training logs left out as unusual (`keep_unusual`).
    notes_ : list of str
    """

    _parameter_constraints = {
        "angles": [Options(*ANGLE_MODES)], "heading_tau": [Interval(0, None, closed="neither")],
        "segment": [None, Instance(dict)], "envelope_margin": [Interval(0, 1, closed="left")],
        "train_seconds": [None, Interval(0, None, closed="neither")],
        "keep_unusual": [Instance(bool)], **{name: [Instance(PARTS[name])] for name in FLIGHT_PARTS}}
    _fitted_attribute = "fdd_"
    _fit_hint = "call fit(logs) or load a model file first"

    def __init__(self, angles="auto", heading_tau=HEADING_TAU_S, segment=None, envelope_margin=ENVELOPE_MARGIN,
                 train_seconds=None, monitor=None, alarm=None, calibrator=None, namer=None, keep_unusual=False):
        self.angles = angles
        self.heading_tau = heading_tau
        self.segment = segment
        self.envelope_margin = envelope_margin
        self.train_seconds = train_seconds
        self.monitor = PCAMonitor(n_components=0.90, alpha=0.99, t2_limit="empirical",
                                  spe_limit="empirical") if monitor is None else monitor
        self.alarm = AlarmRule(persistence_s=0.1, slow_s=SLOW_S) if alarm is None else alarm
        self.calibrator = Calibrator(false_alarm_rate=0.01, unit="minute", block_s=5.0) if calibrator is None \
            else calibrator
        self.namer = Namer(contribution="paper", statistic_rule="isolating", explain_s=EXPLAIN_S,
                           name_share=NAME_SHARE) if namer is None else namer
        self.keep_unusual = keep_unusual

    BUNDLE_KIND = BUNDLE_KIND
    #: the model's own parameters (the parts' are saved by part)
    OPTIONS = ("angles", "heading_tau", "segment", "envelope_margin", "train_seconds", "keep_unusual")

    def _pipeline(self, airframe, rate_hz):
        """The pipeline of the model's parts for flight logs: the flight variables (the set each fine stage's
        data give, computed causally), one global mean, the alarm rule in samples at `rate_hz`, and copies
        of the monitor, the per-minute calibrator and the namer."""
        from quadfdd.fdd.stages import StageVariables
        from quadfdd.runs.pipeline import DoubleGranularityFDD

        return DoubleGranularityFDD(
            params=flight_params(airframe), monitor=_clone(self.monitor),
            variables=StageVariables(fine="auto", causal=True), centering="global", window=RunWindow(decimate=1),
            alarm=self.alarm.at_rate(rate_hz), calibrator=_clone(self.calibrator), namer=_clone(self.namer))

    def fit(self, logs) -> FlightFDD:
        """Fit on the steady rows of each log's best segment (or of its first `train_seconds` s).

        Logs of different rates are resampled to the lowest, with a note. Every training flight is scored
        by monitors of the others first; one the others call unusual is named in the notes and, unless
        `keep_unusual`, the model is fitted without it (`quadfdd.flight.training_flights`).

        Parameters
        ----------
        logs : list of FlightLog
            Healthy logs of one airframe.
        """
        if not logs:
            raise QuadfddError("give at least one healthy log to train on")
        self._validate_params()
        if self.calibrator.unit != "minute":
            raise QuadfddError("FlightFDD: calibrator__unit must be 'minute' (a flight's budget is per flight-minute)")
        frames = {log.airframe.name for log in logs}
        if len(frames) > 1:
            raise QuadfddError(f"the training logs differ in airframe ({sorted(frames)}); train on logs of one airframe")
        logs, first = one_rate(logs)
        sources = [log.meta["source"] for log in logs]
        mixed = mixed_vehicles(logs)
        try:
            self._fit(logs)
        except QuadfddError as exc:
            if mixed:
                exc.args = (f"{exc}; {mixed[0]}",)
            raise
        first = mixed + first
        odd = unusual(self.fdd_.calibration_, len(logs)) if not self.keep_unusual else []
        first += unusual_notes(self.fdd_.calibration_, sources, bool(self.keep_unusual))
        if odd:
            self._fit([log for i, log in enumerate(logs) if i not in odd])
        self.left_out_ = [sources[i] for i in odd]
        self.notes_ = first + self.notes_
        return self

    def _fit(self, logs) -> None:
        from quadfdd.flight.scoring.envelope import Envelope, Settling, condition
        from quadfdd.logs.timeline.segments import split_train

        rates = {float(log.meta["rate_hz"]) for log in logs}
        used = {}
        for log in logs:  # the angle transform must be one that every training log supports
            mine = angle_inputs(log.frame.columns, self.angles)
            used = mine if not used else {a: (u if u == mine[a] else _weaker(u, mine[a])) for a, u in used.items()}
        train_seconds = self.train_seconds
        preps, windows, steady = [], [], []
        for log in logs:
            # the envelope comes from the steady hover (take-off climb and landing descent trimmed); the
            # training rows from the segment past the take-off transient as the scorer sees it
            drop = float(self.envelope_margin)  # the landing bound of the scorer's envelope
            hover = prepare_log(log, used, self.heading_tau, self.segment, drop=drop).frame
            prep = prepare_log(log, used, self.heading_tau, self.segment, trim=False, drop=drop)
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
        self.notes_ = notes + calibration_notes(self.fdd_, healthy_s, len(logs), self.calibrator.block_s)
        return self


    def segment_stream(self) -> SegmentStream:
        """The stateful transform of one airborne segment: angles and every stage's variables."""
        return SegmentStream(self)

    def scorer(self, **options):
        """A fresh causal `FlightScorer` of one flight with this model."""
        from quadfdd.flight.scoring.scorer import FlightScorer

        self._check_fitted()
        return FlightScorer(self, **options)

    def diagnose(self, log, start: float | None = None, train: str = "", use_core: bool | None = None) -> LogScore:
        """Diagnose every airborne sample of `log` (from `start` s on) with the causal scorer and score the
        result against the log's fault label.

        Parameters
        ----------
        log : FlightLog
        start : float, optional
            Score only rows at t >= start (the rows after a training window).
        train : str
            How the model was trained, for the summary.
        use_core : bool, optional
            Score with the compiled sample core (`FlightScorer`'s `use_core`; None: where it pays).
        """
        self._check_fitted()
        source = log.meta["source"]
        if log.airframe.n_motors != self.airframe_.n_motors:
            raise QuadfddError(f"{source}: the log has {log.airframe.n_motors} motors, the model {self.airframe_.n_motors}")
        frame = log.frame
        if start is not None:
            frame = frame[frame[schema.TIME].to_numpy() >= start - 1e-9]
        from quadfdd.core.output import printable
        from quadfdd.flight.columns import FrameColumns

        cols = FrameColumns(frame)  # the columns the model reads, converted as read
        missing = [r for a, r in zip(schema.ANGLES, schema.REFS) if self.angles_used_[a] == "error" and r not in cols]
        if missing:
            raise QuadfddError(f"{source}: the model uses the angle errors, but the log has no setpoint "
                               f"{', '.join(missing)}; fit a model with angles='raw' for logs without setpoints")
        scorer = self.scorer(source=printable(Path(str(source)).name), use_core=use_core)  # a name need not be UTF-8
        scorer.update(cols)
        scorer.close()
        verdict = scorer.verdict
        if verdict.counts.scored < 2 and verdict.status != "fault":
            raise QuadfddError(f"{source}: only {verdict.counts.scored} airborne samples inside the model's "
                               f"envelope to score; {self._why_nothing_scored(scorer.gate, cols, len(frame))}")
        reader = [n for n in log.meta.get("notes", []) if n]
        notes = [*reader, *[n for n in self.notes_ if n not in reader]]
        return LogScore.from_verdict(log.meta, verdict, scorer, train, notes, frame)

    def _why_nothing_scored(self, gate, cols, n: int) -> str:
        """What a flight with nothing scored did against the model's envelope, over the samples the scorer's
        `gate` calls airborne (its own rule, counted apart), or the advice for a short one."""
        from quadfdd.flight.scoring.gate import SampleGate
        from quadfdd.flight.scoring.verdict import Counts

        kinds, throttle, tilt = SampleGate(gate.need, gate.refs, gate.n_motors, gate.min_throttle, Counts()).kinds(cols, n)
        return self.envelope_.miss(throttle, tilt, kinds == 1) or "give a longer flight or train on fewer seconds"

    # ---------------------------------------------------------------------- persistence
    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the fitted model (see `quadfdd.core.persist`); `save` writes them to a file."""
        self._check_fitted()
        options = {**{k: getattr(self, k) for k in self.OPTIONS},
                   **{name: getattr(self, name).get_params(deep=False) for name in FLIGHT_PARTS}}
        meta = {"options": options, "healthy_s": getattr(self, "healthy_s_", None),
                "angles_used": self.angles_used_, "rate_hz": self.rate_hz_, "airframe": airframe_to_dict(self.airframe_),
                "trained_on": self.trained_on_, "notes": self.notes_}
        return nest(meta, {}, {"envelope": self.envelope_.to_bundle(), "pipeline": self.fdd_.to_bundle()})

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> FlightFDD:
        """The model from the (meta, arrays) of `to_bundle`, every value checked as `fit` leaves it."""
        from quadfdd.core.jsonutil import all_finite
        from quadfdd.flight.scoring.envelope import Envelope
        from quadfdd.runs.pipeline import DoubleGranularityFDD

        try:
            options = dict(meta["options"])
            unknown = sorted(set(options) - {*cls.OPTIONS, *FLIGHT_PARTS})
            if unknown:
                raise ValueError(f"unknown option(s) {unknown}")
            self = cls(**{k: options[k] for k in cls.OPTIONS},
                       **{name: PARTS[name](**options[name]) for name in FLIGHT_PARTS})
            self.angles_used_ = dict(meta["angles_used"])
            self.rate_hz_ = float(meta["rate_hz"])
            self.airframe_ = airframe_from_dict(meta["airframe"])
            self.trained_on_, self.notes_ = meta["trained_on"], meta["notes"]
            self.healthy_s_ = meta.get("healthy_s")
            self.envelope_ = Envelope.from_bundle(*unnest("envelope", meta, arrays))
            try:
                self.fdd_ = DoubleGranularityFDD.from_bundle(*unnest("pipeline", meta, arrays))
            except DamagedModelError as exc:
                raise ValueError(f"its pipeline: {exc.reason}") from None
            if not self.fdd_.variables.causal:
                raise ValueError("its pipeline is not causal")
            if not (np.isfinite(self.rate_hz_) and self.rate_hz_ > 0):
                raise ValueError(f"rate_hz is {self.rate_hz_}, not a positive number")
            self._validate_params()
            if not all_finite(meta["options"]) or not set(self.angles_used_.values()) <= {"error", "raw", "highpass"}:
                raise ValueError("its options hold a value fit never writes (not finite, or an unknown angle input)")
            if set(self.angles_used_) != set(schema.ANGLES):
                raise ValueError(f"its angle inputs {sorted(self.angles_used_)} are not psi, theta, phi")
        except OutdatedModelError:
            raise
        except (QuadfddError, KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise DamagedModelError(str(exc), "refit it with 'quadfdd log --train ... --save'") from None
        return self


class SegmentStream:
    """The stateful transform of one airborne segment for the causal scorer: the angles as the model
    monitors them (the heading's high-pass filter carried from sample to sample) and each scored stage's
    variables (the secondary variables' causal stream, `SecondaryStream`). `update` takes the segment's
    next samples, as every stream object does."""

    def __init__(self, model: FlightFDD):
        self.model = model
        self.fdd = model.fdd_
        self.heading = HeadingHighPass(model.heading_tau)
        self.secondary = self.fdd.secondary_.stream()

    def update(self, cols) -> tuple[np.ndarray, dict]:
        """The next samples (a mapping of column -> 1-D array, in time order) as the model monitors them:
        (n, 3) angles psi, theta, phi, and each scored stage's variables, (n, m_stage) in the stage's order."""
        angles = self._angles(cols)
        feats = Overlay(cols, zip(schema.ANGLES, angles.T))  # (a column read where a variable is one)
        feats.update(self.secondary.update(feats))
        out = {}
        for stage in ("detection", "coarse", "motor"):
            if stage in self.fdd.monitors_:
                out[stage] = np.column_stack([np.asarray(feats[v], dtype=float) for v in self.fdd.variables_[stage]])
        return angles, out

    def _angles(self, cols) -> np.ndarray:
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


def _long_runs(mask: np.ndarray, n: int) -> np.ndarray:
    """`mask` kept only on its runs of at least `n` consecutive True values: a reader's short repairs (a gap
    of a few samples bridged) stay in training, so that they do not cut its stretches into pieces too
    short to learn from or to calibrate on; longer ones are left out."""
    out = np.zeros(len(mask), dtype=bool)
    for a, b in long_runs(mask, n):
        out[a:b] = True
    return out


def _clone(part):
    """An unfitted copy of a part, with its parameters."""
    return type(part)(**part.get_params(deep=False))


def _weaker(a: str, b: str) -> str:
    """The angle input two logs both support: an error only when both have the setpoint."""
    return a if a == b else ("highpass" if "highpass" in (a, b) else "raw")


def read_options(rate_hz=None, airframe=None, battery_voltage=None) -> dict:
    """Keyword arguments of `read_log` that a scoring job passes on (None values and airframe "auto" dropped)."""
    return {k: v for k, v in {"rate_hz": rate_hz, "airframe": airframe, "battery_voltage": battery_voltage}.items()
            if v is not None and not (k == "airframe" and v == "auto")}


def diagnose_log(path, model: FlightFDD | None = None, train_seconds: float = SELF_TRAIN_S, *, read=None,
                 **options) -> LogScore:
    """Diagnose one log file and score it against its label: with a fitted `model`, its whole best
    segment; without, train a fresh ``FlightFDD(train_seconds=train_seconds).set_params(**options)`` on
    the first `train_seconds` of the segment and diagnose the rest (`options`: FlightFDD parameters,
    ``part__name`` for a part's).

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
    from quadfdd.logs.read import read_log

    read = dict(read or {})
    if model is not None:
        check_is_fitted(model)
        read["rate_hz"] = model.rate_hz_
        read.setdefault("airframe", model.airframe_)
        log = read_log(path, **read)
        names = ", ".join(p["source"] for p in model.trained_on_)
        return model.diagnose(log, train=f"the healthy log(s) {names}")
    log = read_log(path, **read)
    fresh = FlightFDD(train_seconds=train_seconds).set_params(**options).fit([log])
    seg_start = fresh.trained_on_[0]["segment"]["start_s"]
    return fresh.diagnose(log, start=seg_start + float(train_seconds),
                          train=f"the first {float(train_seconds):g} s of its own segment (steady rows)")
