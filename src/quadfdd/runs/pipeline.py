"""`DoubleGranularityFDD`: the paper's double-granularity procedure (paper Section 4.4), composed of parts.

fit(healthy) learns the secondary-variable models and four PCA monitors; diagnose(data) returns one
`Diagnosis` per run. The fault labels of the data are carried into the result but never used.

The parts, each with its own parameters (declared in its `_parameter_constraints`) and its own job:

- the stage variables (`quadfdd.fdd.stages.StageVariables`): which secondary variables are
  computed, which variables each stage monitors;
- the monitor (`quadfdd.monitoring.PCAMonitor`, a template cloned for every stage);
- the run window (`quadfdd.fdd.run_window.RunWindow`): settling, decimation, shortest run;
- the alarm rule (`quadfdd.fdd.alarm.AlarmRule`): persistence and the slow mean;
- the calibrator (`quadfdd.fdd.budget.calibrator.Calibrator`): the false-alarm budget;
- the namer (`quadfdd.fdd.namer.Namer`): channel, component type and components.

`quadfdd.flight.model.FlightFDD` configures the same parts for flight logs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import DamagedModelError, OutdatedModelError, QuadfddError
from quadfdd.core.estimator import Instance, Options, ParamsMixin, check_is_fitted
from quadfdd.core.jsonutil import all_finite
from quadfdd.core.persist import Saved, nest, unnest
from quadfdd.data.dataset import (
    check_dataset,
    default_params,
    is_simulated,
    labelled_faults_note,
    positions_in_runs,
    run_order,
    run_rows,
    sample_period,
)
from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.budget.calibrator import Calibrator, check_record
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.parts import PARTS, options_of, parts_from_options
from quadfdd.fdd.result import Diagnosis, StageResult
from quadfdd.fdd.rules import RuleLimits
from quadfdd.fdd.run_level import fit_run_monitors, score_run
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import FINE_STAGES, STAGES, StageVariables, score_stage
from quadfdd.monitoring.batch import RunMeanMonitor
from quadfdd.monitoring.pca import PCAMonitor
from quadfdd.monitoring.trajectory import TrajectoryCentering
from quadfdd.vehicle.params import HoverParams, params_from_dict, params_to_dict

CENTERINGS = ("trajectory", "global")
#: what to do with a damaged model file
REFIT = "refit it with 'quadfdd fit'"

class DoubleGranularityFDD(Saved, ParamsMixin):
    """Double-granularity fault detection and diagnosis.

    Parameters
    ----------
    params : HoverParams, optional
        Vehicle constants for the secondary variables. Default (None): paper Table 5, with the motor
        order of the training data (`default_params`, as ``quadfdd fit --airframe auto``): the Quanser
        stand's for simulated data (with the ``*_true`` columns), quad-x for anything else (a flight log
        written by ``quadfdd export``); `params_` is the one used.
    monitor : PCAMonitor, optional
        The monitor every stage clones (its parameters, not a fitted state). Default:
        ``PCAMonitor(n_components=0.90, alpha=0.99, t2_limit="empirical", spe_limit="empirical")``: the
        empirical α-quantiles of the training statistics. Closed-loop hover data (a deterministic start
        transient, quantised angles, products of rates) are far from the i.i.d. Gaussian samples the F
        and Jackson–Mudholkar limits assume: with those limits held-out healthy runs alarm on several
        times the α share of samples (the README's false-alarm table, `quadfdd evaluate`);
        ``t2_limit="f-paper", spe_limit="jackson-mudholkar"`` gives the paper's limits.
    variables : StageVariables, optional
        The fine-level variable set and where the secondary variables come from (default
        ``StageVariables()``: the per-actuator residuals where the data give them, the physics torques).
    centering : {"trajectory", "global"}
        ``"trajectory"`` (default): every variable is monitored as its deviation from the healthy
        runs' time-indexed mean, scaled by their time-indexed spread (`TrajectoryCentering`, multiway
        PCA): the rig's runs start alike, so the start transient is modelled rather than alarmed.
        ``"global"``: one mean per variable (the paper's PCA; flight logs, runs that do not start alike).
    window : RunWindow, optional
        Settling time, decimation and the shortest run (default ``RunWindow()``: from the first
        sample, down to 50 Hz from the training data's rate as ``quadfdd fit`` does, at least 10).
    alarm : AlarmRule, optional
        Persistence of an alarm and the slow mean (default ``AlarmRule()``: 3 samples, no slow mean).
    calibrator : Calibrator, optional
        The false-alarm budget (default ``Calibrator()``: 1 % of healthy runs).
    namer : Namer, optional
        How the channel and the components are named (default ``Namer()``: the paper's contributions).

    Parts left at None are the defaults above, built in the constructor; ``get_params()`` shows each
    part's parameters as ``part__name`` and ``set_params(namer__contribution="rbc")`` sets one.

    Attributes
    ----------
    variables_ : dict str -> list of str
        The variables of each fitted stage.
    monitors_ : dict str -> PCAMonitor
    skipped_ : dict str -> str
        Why a stage was not fitted.
    fine_used_ : dict str -> str
        The variable set (``"paper"`` or ``"residual"``) each fitted fine stage uses.
    decimate_ : int
        The decimation factor used (``RunWindow.decimate``, or the one ``"auto"`` chose).
    centering_ : TrajectoryCentering or None
    calibration_ : dict
        The false-alarm calibration (`Calibrator.calibrate`): status, scale, reason, held-out peaks.
        The monitors keep their α-limits; the fast rule applies the detection monitor's times ``scale``
        (`rule_limits`, `quadfdd.fdd.rules.RuleLimits`).
    """

    BUNDLE_KIND = "double-granularity-fdd"
    _parameter_constraints = {"params": [None, Instance(HoverParams)], "centering": [Options(*CENTERINGS)],
                              **{name: [Instance(part)] for name, part in PARTS.items()}}

    _fitted_attribute = "monitors_"
    _fit_hint = "call fit(healthy) or load a model file first"

    def __init__(self, params: HoverParams | None = None, monitor=None, variables=None, centering="trajectory",
                 window=None, alarm=None, calibrator=None, namer=None):
        self.params = params
        self.monitor = PCAMonitor(t2_limit="empirical", spe_limit="empirical") if monitor is None else monitor
        self.variables = StageVariables() if variables is None else variables
        self.centering = centering
        self.window = RunWindow() if window is None else window
        self.alarm = AlarmRule() if alarm is None else alarm
        self.calibrator = Calibrator() if calibrator is None else calibrator
        self.namer = Namer() if namer is None else namer

    # ------------------------------------------------------------------------------ fit
    @property
    def params_(self) -> HoverParams:
        """The vehicle constants in use: `params`, else those `fit` chose from the data (`default_params`)."""
        if self.params is not None:
            return self.params
        return getattr(self, "chosen_params_", None) or HoverParams()

    def new_monitor(self) -> PCAMonitor:
        """An unfitted monitor with the template's parameters."""
        return PCAMonitor(**self.monitor.get_params(deep=False))

    def fit(self, healthy: pd.DataFrame, flights=None) -> DoubleGranularityFDD:
        """Fit the secondary-variable models and the four stage monitors on healthy runs.

        `flights` (optional, one id per row of `healthy`): which flight each row comes from. With the
        calibrator's ``unit="minute"`` and two flights or more, a held-out block is scored by monitors
        fitted on the *other* flights only, so that the calibrated limits hold the flight-to-flight
        differences a new flight will show, not only the variation within one flight."""
        self._validate_params()
        if self.alarm.persistence_s is not None:
            raise QuadfddError("DoubleGranularityFDD: give the alarm's persistence in samples (alarm__persistence); "
                               "alarm__persistence_s is for flight logs (FlightFDD)")
        self._check_input(healthy)
        self.chosen_params_ = None if self.params is not None else default_params(healthy)
        min_samples = self.window.min_samples
        sizes = healthy.groupby(schema.RUN).size() if schema.RUN in healthy.columns else pd.Series({0: len(healthy)})
        short = sizes[sizes < max(2, min_samples)]
        if len(short):
            raise QuadfddError(f"training run(s) {', '.join(f'{r} ({n} samples)' for r, n in short.head(5).items())} "
                               f"are too short: at least {max(2, min_samples)} samples are needed per run")
        self.sample_period_ = sample_period(healthy)
        rate = 1.0 / self.sample_period_ if self.sample_period_ else float("nan")
        self.fit_notes_ = labelled_faults_note(healthy) + self.variables.rate_check(healthy.columns, rate,
                                                                                   is_simulated(healthy))
        self.decimate_ = self.window.factor(rate)
        self.secondary_ = self.variables.fit_secondary(self.params_, healthy)
        self.centering_ = None
        raw = feats = self._raw_features(healthy)
        self.variables_, self.skipped_, self.fine_used_ = self.variables.choose(
            self.params_.n_motors, feats.columns, lambda: self.secondary_.missing_reasons(healthy),
            aliased=self.variables.aliases(healthy.columns, rate))
        self.monitors_ = {}
        for stage, have in self.variables_.items():
            if stage == "detection" and self.centering == "trajectory" and raw[schema.RUN].nunique() >= 3:
                self.centering_ = TrajectoryCentering().fit(raw[[schema.RUN, *have]])
            x = self._center(feats) if stage == "detection" else feats
            self.monitors_[stage] = self.new_monitor().fit(x[have])
        if "detection" not in self.monitors_:
            raise QuadfddError(f"cannot monitor: {self.skipped_['detection']}")
        fine = self.variables.fine
        if fine != "auto" and not any(s in self.monitors_ for s in FINE_STAGES):
            raise QuadfddError(f"the fine set '{fine}' gives no fine stage on these data ("
                               + "; ".join(f"{s} stage: {self.skipped_.get(s, 'absent')}" for s in FINE_STAGES)
                               + "): no component could be named; use --fine auto (each stage from the set the "
                               "data give) or a set these data hold")
        # the fine stages' run-level limits (too few training runs: none, and the namer explains per sample)
        self.run_monitors_, self.run_skipped_ = fit_run_monitors(feats, self.variables_)
        self.n_train_runs_ = int(healthy[schema.RUN].nunique()) if schema.RUN in healthy.columns else 1
        fl = None if flights is None else np.asarray(flights)
        if fl is not None and len(fl) != len(raw):
            raise QuadfddError(f"flights holds {len(fl)} ids for {len(raw)} training rows")
        self.calibration_ = self.calibrator.calibrate(self, raw, fl)
        return self

    def rule_limits(self) -> RuleLimits:
        """The limits the alarm rules apply: the monitors' α-limits times the calibrated scales."""
        return RuleLimits.from_calibration(getattr(self, "calibration_", None))

    def _center(self, raw: pd.DataFrame) -> pd.DataFrame:
        return raw if self.centering_ is None else self.centering_.transform(raw)

    def _check_input(self, frame):
        check_dataset(frame, self.params_.n_motors)

    def features(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Primary and secondary variables, settled and decimated, with run, t and label columns.

        The detection stage sees them as deviations from the healthy trajectory
        (``centering="trajectory"``, `detection_features`); the other stages as they are.
        """
        check_is_fitted(self, "secondary_")
        return self._raw_features(frame)

    def detection_features(self, features: pd.DataFrame) -> pd.DataFrame:
        """The frame the detection stage monitors: `features` centred on the healthy trajectory (if any)."""
        return self._center(features)

    def _raw_features(self, frame: pd.DataFrame, keep_short: bool = False):
        """Primary and secondary variables, settled and decimated; with `keep_short`, (those, {run: samples}
        of the runs too short to monitor) instead of refusing such runs."""
        self._check_input(frame)
        sec = self.secondary_.transform(frame)
        keep = [c for c in [schema.RUN, schema.TIME, *schema.LABEL_COLUMNS] if c in frame.columns]
        n = self.params_.n_motors
        commanded = [c for c in schema.commanded(n) if c in frame.columns]  # the paper's fine set monitors them
        base = frame[keep + schema.ANGLES + schema.voltages(n) + commanded]
        full = pd.concat([base, sec], axis=1)
        if schema.RUN not in full.columns:
            full.insert(0, schema.RUN, 0)
        pos = positions_in_runs(full[schema.RUN].to_numpy())
        mask = self.window.keep(pos, full[schema.TIME].to_numpy(), self.decimate_)
        out = full[mask].reset_index(drop=True)
        counts = out.groupby(schema.RUN).size()
        all_runs = full[schema.RUN].unique()
        short = {r: int(counts.get(r, 0)) for r in all_runs if counts.get(r, 0) < self.window.min_samples}
        if keep_short:
            return out, short
        if short:
            raise QuadfddError(self._too_short(short) + "; give longer runs or lower --settle")
        return out

    def _too_short(self, short: dict) -> str:
        return (f"run(s) {', '.join(f'{r} ({n} samples)' for r, n in list(short.items())[:5])} are too short: "
                + self._samples_needed())

    def _samples_needed(self) -> str:
        return self.window.samples_needed(self.decimate_)

    def notes(self) -> list[str]:
        """Sentences on what this fitted model could not monitor and why (absent data)."""
        self._check_fitted()
        out = list(getattr(self, "fit_notes_", []))
        out += [f"stage '{stage}' is absent: it {why}" for stage, why in self.skipped_.items()]
        if self.centering == "trajectory" and self.centering_ is None:
            out.append("the detection stage uses one global mean: trajectory centering needs at least 3 healthy "
                       "training runs that start alike")
        return out

    # ------------------------------------------------------------------------- diagnose
    def diagnose(self, data: pd.DataFrame, progress=None) -> list[Diagnosis]:
        """Diagnose every run of `data`; returns one `Diagnosis` per run, in run order (a run too short to
        monitor is `inconclusive`, with the reason; when every run is, the data are refused)."""
        self._check_fitted()
        self._check_rate(data)
        feats, short = self._raw_features(data, keep_short=True)
        if short and len(short) == (data[schema.RUN].nunique() if schema.RUN in data.columns else 1):
            raise QuadfddError(self._too_short(short) + "; give longer runs or lower --settle")
        wanted = [v for stage in self.monitors_ for v in self.variables_[stage]]
        missing = [v for v in dict.fromkeys(wanted) if v not in feats.columns]
        if missing:
            why = "; ".join(f"{k} {v}" for k, v in self.secondary_.missing_reasons(data).items())
            raise QuadfddError(f"the data lack the variable(s) {', '.join(missing)} this model monitors"
                               + (f" ({why})" if why else "") + "; give data with the columns the model was fitted on")
        # every monitored variable as one float array, sliced per run and stage: selecting columns of a
        # pandas frame per run and stage cost more than the statistics
        wanted = list(dict.fromkeys(wanted))
        values, column = feats[wanted].to_numpy(dtype=float), {v: j for j, v in enumerate(wanted)}
        out = [self._refused(run_id, feats.iloc[:0], n) for run_id, n in short.items() if n == 0]
        for run_id, rows in run_rows(feats):
            if run_id in short:
                out.append(self._refused(run_id, feats.iloc[rows], short[run_id]))
                continue
            block = values[rows]
            arrays = {stage: block[:, [column[v] for v in names]] for stage, names in self.variables_.items()}
            out.append(self._diagnose_run(_run_id(run_id), feats.iloc[rows], arrays))
            if progress is not None:
                progress(1)
        if short:  # in run order, as the others
            order = {r: i for i, r in enumerate(run_order(data[schema.RUN].to_numpy())[2])}
            out.sort(key=lambda d: order.get(d.run, -1))
        return out

    def _refused(self, run_id, run: pd.DataFrame, n: int) -> Diagnosis:
        """The diagnosis of a run too short to monitor: inconclusive, saying why."""
        label = str(run[schema.FAULT].iloc[0]) if schema.FAULT in run.columns and len(run) else None
        return Diagnosis(run=_run_id(run_id), label=label, detected=False, first_alarm=None, delay=None, stages={},
                         status="inconclusive", reason=f"the run is too short to monitor ({n} samples): "
                         + self._samples_needed())

    def _stage(self, stage: str, run: pd.DataFrame, x: np.ndarray, start: int | None, explain=None) -> StageResult:
        """Score one stage on `x`, its variables of the one run `run` as a float array."""
        names = self.variables_[stage]
        if stage == "detection" and self.centering_ is not None:
            # the centring holds the detection variables in their order (fit, `_check_loaded`); in one
            # run each row's position is its row number
            x = self.centering_.transform_array(x, np.arange(len(run)))
        limits = self.rule_limits().detection_limits(self.monitors_[stage]) if stage == "detection" else None
        return score_stage(self.monitors_[stage], x, start, self.alarm.persistence, self.namer.contribution, explain,
                           self.namer.statistic_rule, self.namer.window(run), names=names, limits=limits)

    def _diagnose_run(self, run_id, run: pd.DataFrame, arrays: dict) -> Diagnosis:
        """One run; `arrays` holds each stage's variables of `run` as a float array."""
        label = str(run[schema.FAULT].iloc[0]) if schema.FAULT in run.columns else None
        onset_idx = 0
        onset = _onset_of(run)
        if onset is not None:
            after = np.flatnonzero(run[schema.TIME].to_numpy() >= onset - 1e-9)
            onset_idx = int(after[0]) if len(after) else len(run)
        det = self._stage("detection", run, arrays["detection"], None)
        cal = getattr(self, "calibration_", {}) or {}
        slow_at = self.alarm.slow_detection(det, run, cal)
        slow_first = slow_at is not None and (det.first_alarm is None or slow_at < det.first_alarm)
        if slow_first:
            det.alarmed, det.first_alarm = True, slow_at
        stages = {"detection": det}
        diag = Diagnosis(run=run_id, label=label, detected=det.alarmed, first_alarm=det.first_alarm,
                         delay=None if det.first_alarm is None else det.first_alarm - onset_idx,
                         stages=stages, t=run[schema.TIME].tolist())
        if cal.get("status") == "inconclusive":
            diag.status, diag.reason = "inconclusive", f"the false-alarm budget cannot be calibrated: {cal['reason']}"
        else:
            diag.status = "fault" if det.alarmed else "no fault"
        if cal.get("scale") is not None:
            diag.evidence.append(f"budget: detection limits scaled by {cal['scale']:.2f} to meet "
                                 f"{cal['budget']:g} false alarms per {cal['unit']} on held-out healthy data "
                                 f"({cal['n_groups']} groups)")
        if not det.alarmed:
            diag.evidence.append(f"detection: T² and SPE of {', '.join(det.variables)} never exceed their limits "
                                 f"for {self.alarm.persistence} consecutive samples")
            return diag
        if slow_first:
            diag.evidence.append(f"detection: the {self.alarm.slow_s:g} s mean of the primary variables' statistic leaves "
                                 f"its limit ({det.slow_limit:.2f} x the {self.monitor.alpha:g} limits, calibrated) at sample "
                                 f"{det.first_alarm} (t = {run[schema.TIME].iloc[det.first_alarm]:.2f} s): a "
                                 "persistent shift")
        else:
            diag.evidence.append(f"detection: {det.statistic.upper()} of the primary variables leaves its limit at "
                                 f"sample {det.first_alarm} (t = {run[schema.TIME].iloc[det.first_alarm]:.2f} s)")
        det_mask = np.zeros(len(run), dtype=bool)
        det_mask[det.first_alarm:] = True
        det_mask &= det.over_limit()
        for stage in ("coarse", "motor", "rotor"):
            if stage in self.monitors_:
                # the coarse diagnosis explains the detection alarms (paper Fig. 2); the fine monitors
                # explain their own
                stages[stage] = self._stage(stage, run, arrays[stage], det.first_alarm,
                                            det_mask if stage == "coarse" else None)
                score_run(stages[stage], self.run_monitors_.get(stage), arrays[stage])
        self.namer.coarse(self, diag, run)
        self.namer.fine(self, diag, run, arrays)
        return diag

    # ---------------------------------------------------------------------- persistence
    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of a bundle (see `quadfdd.core.persist`), for models that nest this one."""
        self._check_fitted()
        meta = {"params": params_to_dict(self.params_), "options": options_of(self),
                "variables": self.variables_, "skipped": self.skipped_, "n_train_runs": self.n_train_runs_,
                "fine_used": getattr(self, "fine_used_", {}),
                "run_skipped": getattr(self, "run_skipped_", {}),
                "calibration": self.calibration_, "sample_period": getattr(self, "sample_period_", None),
                "decimate": int(self.decimate_), "fit_notes": list(getattr(self, "fit_notes_", []))}
        parts = {f"monitors/{stage}": mon.to_bundle() for stage, mon in self.monitors_.items()}
        parts.update({f"run_monitors/{stage}": mon.to_bundle() for stage, mon in self.run_monitors_.items()})
        parts["secondary"] = self.secondary_.to_bundle()
        if self.centering_ is not None:
            parts["centering"] = self.centering_.to_bundle()
        return nest(meta, {}, parts)

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> DoubleGranularityFDD:
        """The model from the (meta, arrays) of `to_bundle`, every value checked as `fit` leaves it
        (`DamagedModelError` otherwise; `load` names the file)."""
        try:
            self = cls(params=params_from_dict(meta["params"]), **parts_from_options(meta["options"]))
            decimate = meta["decimate"]
            if not (_is_whole(decimate) and decimate >= 1):
                raise ValueError(f"decimate is {decimate!r}, not a whole number >= 1")
            self.decimate_ = int(decimate)
            self.fit_notes_ = [str(n) for n in meta["fit_notes"]]
            self.variables_ = {k: list(v) for k, v in meta["variables"].items()}
            self.skipped_ = meta["skipped"]
            self.fine_used_ = dict(meta.get("fine_used", {}))
            self.run_skipped_ = {str(k): str(v) for k, v in meta.get("run_skipped", {}).items()}
            self.n_train_runs_ = meta["n_train_runs"]
            period = meta.get("sample_period")
            if period is not None and not (_is_real(period) and np.isfinite(period) and period > 0):
                raise ValueError(f"sample_period is {period!r}, not a positive number")
            self.sample_period_ = period
            self.monitors_ = {stage: PCAMonitor.from_bundle(*unnest(f"monitors/{stage}", meta, arrays))
                              for stage in meta["monitors"]}
            self.run_monitors_ = {stage: RunMeanMonitor.from_bundle(*unnest(f"run_monitors/{stage}", meta, arrays))
                                  for stage in meta.get("run_monitors", {})}
            self._validate_params()
            self.secondary_ = type(self.variables.secondary_part(self.params_)).from_bundle(
                *unnest("secondary", meta, arrays))
            if self.secondary_.params_ != self.params_:
                raise QuadfddError("its secondary variables hold other vehicle parameters than the pipeline")
            self.centering_ = None
            if "centering" in meta:
                self.centering_ = TrajectoryCentering.from_bundle(*unnest("centering", meta, arrays))
            self.calibration_ = meta["calibration"]  # fit always leaves one (status "off" without a budget)
            self._check_loaded()
        except OutdatedModelError:
            raise
        except (QuadfddError, KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise DamagedModelError(str(exc), REFIT) from None
        return self

    def _check_rate(self, data) -> None:
        """Refuse data sampled at another rate than the training data: every statistic, persistence and
        time-indexed mean is in samples (training data without a known rate leave nothing to check)."""
        trained = getattr(self, "sample_period_", None)
        got = sample_period(data) if isinstance(data, pd.DataFrame) else None
        if trained and got and abs(got - trained) > 1e-3 * trained:
            raise QuadfddError(f"the data are sampled every {got:g} s ({1 / got:.4g} Hz) but the model was fitted on "
                               f"data sampled every {trained:g} s ({1 / trained:.4g} Hz); resample the data or refit")

    def _check_loaded(self) -> None:
        """Refuse a loaded model whose parts `fit` could not have produced together."""
        self._validate_params()
        if not all_finite(params_to_dict(self.params_)):
            raise QuadfddError("its vehicle parameters hold a value that is not a finite number")
        if "detection" not in self.monitors_:
            raise QuadfddError("it has no detection monitor")
        if self.centering_ is not None and list(self.centering_.columns_) != self.variables_["detection"]:
            raise QuadfddError("its trajectory centring does not hold the detection variables")
        if set(self.monitors_) != set(self.variables_) or not set(self.monitors_) <= set(STAGES):
            raise QuadfddError(f"its monitors {sorted(self.monitors_)} do not match its stages {sorted(self.variables_)}")
        for stage, mon in [*self.monitors_.items(), *self.run_monitors_.items()]:
            names = getattr(mon, "feature_names_in_", None)
            if names is None or list(names) != self.variables_.get(stage):
                raise QuadfddError(f"the {stage} monitor's variables do not match the stage's")
        if not (_is_whole(self.n_train_runs_) and self.n_train_runs_ >= 1):
            raise QuadfddError(f"n_train_runs is {self.n_train_runs_!r}")
        if not (isinstance(self.skipped_, dict) and all(isinstance(v, str) for v in self.skipped_.values())):
            raise QuadfddError("its skipped stages are not text")
        if self.sample_period_ and self.decimate_ != self.window.factor(1.0 / self.sample_period_):
            raise QuadfddError(f"its decimation {self.decimate_} is not the one its window "
                               f"(decimate={self.window.decimate!r}) gives at its training rate")
        self._check_calibration()

    def _check_calibration(self) -> None:
        check_record(self.calibration_, self.calibrator.false_alarm_rate)


def _is_whole(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _run_id(run_id):
    """A run id as data give it: a whole float becomes an int, a fractional one or a string stays."""
    if isinstance(run_id, (float, np.floating)) and float(run_id).is_integer():
        return int(run_id)
    return run_id.item() if isinstance(run_id, np.generic) else run_id


def _onset_of(run: pd.DataFrame):
    """The labelled fault onset (s) of a run, or None when absent, not a number or not finite."""
    if schema.FAULT_ONSET not in run.columns:
        return None
    value = pd.to_numeric(pd.Series([run[schema.FAULT_ONSET].iloc[0]]), errors="coerce").iloc[0]
    return float(value) if np.isfinite(value) else None
