"""`DoubleGranularityFDD`: the paper's double-granularity procedure (paper Section 4.4), with options beyond it.

fit(healthy) learns the secondary-variable models and four PCA monitors; diagnose(data) returns one
`Diagnosis` per run. The fault labels of the data are carried into the result but never used.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.diagnosis.calibration import (
    MIN_GROUPS,
    UNITS,
    ar_calibrate,
    calibrate,
    persistent_peak,
    trailing_mean,
)
from quadfdd.diagnosis.isolation import limit_ratios, name_components
from quadfdd.diagnosis.result import Diagnosis, StageResult
from quadfdd.diagnosis.variables import (
    CHANNEL_OF_ANGLE,
    TYPE_LABELS,
    channel_of,
    component_of,
    stage_variables,
    type_of,
)
from quadfdd.errors import NotFittedError, OutdatedModelError, QuadfddError
from quadfdd.estimator import ParamsMixin
from quadfdd.io.dataset import check_columns, positions_in_runs, run_order, run_rows, sample_period
from quadfdd.io.persist import nest, unnest
from quadfdd.jsonutil import all_finite
from quadfdd.model.secondary import SecondaryVariables
from quadfdd.monitoring.trajectory import TrajectoryCentering
from quadfdd.vehicle.params import HoverParams, params_from_dict, params_to_dict

STAGES = ("detection", "coarse", "motor", "rotor")
CONTRIBUTION_METHODS = ("paper", "complete", "rbc")
STATISTIC_RULES = ("larger", "isolating")
CENTERINGS = ("trajectory", "global")
SECONDARY = ("physics", "hybrid")
#: contributions this close (relative) are a tie: no component is named from them
CONTRIBUTION_TIE = 1e-9
FINE_STAGES = ("motor", "rotor")
#: which secondary variables' missing reasons explain an absent fine stage
STAGE_REASONS = {"motor": ("r_drive", "r_eff"), "rotor": ("tau_r", "r_omega", "h")}
BUNDLE_KIND = "double-granularity-fdd"


def first_stretch(mask: np.ndarray, k: int) -> int | None:
    """Index where the first run of `k` consecutive True values starts, or None."""
    if k <= 1:
        idx = np.flatnonzero(mask)
        return int(idx[0]) if len(idx) else None
    run = np.convolve(mask.astype(int), np.ones(k, dtype=int), mode="valid")
    idx = np.flatnonzero(run == k)
    return int(idx[0]) if len(idx) else None


def score_stage(mon, x, start: int | None, persistence: int, contribution: str,
                explain=None, statistic_rule: str = "larger", explain_window: int | None = None,
                names: list | None = None) -> StageResult:
    """Statistics, run-level alarm and mean contributions of one fitted monitor over one run.

    The alarm is the first stretch of `persistence` samples over a limit at or after `start`; the
    contributions (method `contribution`) are averaged, for the statistic (T² or SPE) that is further
    over its limit, over the samples where `explain` is True from the alarm on: by default this
    monitor's own alarms; the coarse diagnosis passes the detection stage's alarms (from `start` on,
    whether or not the coarse monitor itself alarms), as the paper's Fig. 2 runs diagnosis on an alarm.

    `statistic_rule` ``"larger"`` explains the statistic further over its limit; ``"isolating"`` does
    the same except that it uses T² whenever the residual space has fewer than 2 dimensions: there
    every SPE share e_j²/SPE is the squared loading of the one residual direction, the same for
    every sample, so SPE contributions cannot tell variables apart.

    `explain_window` (samples) bounds the explained samples to those within `window` of the first one
    explained: the verdict is made on the fault's first effect, not on what follows (a landing, a
    loss of control).

    `x` is a DataFrame of the monitor's variables, or a float array of them in the monitor's order
    with their `names` (the pipeline's path: no frame per run and stage).
    """
    if names is None:
        names = list(x.columns)
        x = x.to_numpy(dtype=float)
    t2, spe = mon.statistics(x)
    mask = (t2 > mon.t2_limit_) | (spe > mon.spe_limit_)
    from_ = 0 if start is None else start
    first = first_stretch(mask[from_:], persistence)
    first = None if first is None else first + from_
    t2r, sper = limit_ratios(mon, t2, spe)
    window = slice(first if first is not None else from_, None)
    strength = float(np.mean(np.maximum(t2r, sper)[window]))
    statistic = "t2" if np.mean(t2r[window]) >= np.mean(sper[window]) else "spe"
    if statistic_rule == "isolating" and len(names) - int(mon.n_components_) < 2:
        statistic = "t2"
    contrib = {}
    begin = first if explain is None else from_
    explain = mask if explain is None else explain
    if begin is not None:
        sel = np.flatnonzero(explain)
        sel = sel[sel >= begin]
        if explain_window is not None:
            sel = sel[sel < begin + explain_window]
        c = mon.contributions(x[sel], statistic=statistic, method=contribution)
        contrib = {k: float(v) for k, v in c.abs().mean().items()}
    return StageResult(variables=names, t2=t2.tolist(), spe=spe.tolist(),
                       t2_limit=float(mon.t2_limit_), spe_limit=float(mon.spe_limit_),
                       alarmed=first is not None, first_alarm=first, strength=strength,
                       statistic=statistic, contributions=contrib)


class DoubleGranularityFDD(ParamsMixin):
    """Double-granularity fault detection and diagnosis.

    Parameters
    ----------
    params : HoverParams, optional
        Vehicle constants for the secondary variables (default: paper Table 5).
    n_components, alpha, t2_limit, spe_limit
        Passed to every `PCAMonitor`. The limits default to the empirical α-quantiles of the
        training statistics: closed-loop hover data (a deterministic start transient, quantised
        angles, products of rates) are far from the i.i.d. Gaussian samples the F and
        Jackson–Mudholkar limits assume, and with those limits held-out healthy runs alarmed on
        5.8 % of samples (T²) instead of 1 %; ``t2_limit="f", spe_limit="jackson-mudholkar"`` gives
        the paper's limits.
    fine : {"residual", "paper", "effectiveness", "auto"}
        Fine-level variable set: the per-actuator residuals (drive residual; rotor-speed residual),
        the default; the paper's (motor voltages; rotor gyroscopic torques and per-rotor momenta); or
        the effectiveness residuals of `quadfdd.model.effectiveness` (body rates and motor commands
        only; a motor stage, no rotor stage). The numbers of each on every fault class are in the
        README (`quadfdd evaluate`). ``"auto"`` chooses per fine stage: the residuals where the
        training data give them (commanded voltages ``Vc*`` for the drive residual, measured rotor
        speeds for the rotor-speed residual), else the effectiveness residuals (motor stage), else the
        paper's variables; `fine_used_` records the choice and `skipped_` why a stage is absent (flight
        logs have no ``Vc*``, and often no measured rotor speed).
    contribution : {"paper", "rbc", "complete"}
        Contribution method for the plots and the ranking: the paper's Eq. 12/13 (the default: against
        the physical channel truth it isolates the channel more often than reconstruction-based
        contributions, with the same component accuracy; the README's evaluation tables), the
        reconstruction-based contributions, or the complete decomposition.
    settle : float
        Seconds skipped at the start of every run (training and scoring): the settled window. 0
        keeps the paper's procedure (faults from the first sample).
    persistence : int
        A stage alarms on a run when this many consecutive samples exceed a limit.
    decimate : int
        Secondary variables are computed at the data's rate, then every `decimate`-th sample is kept
        (simulate at the control rate and decimate to the log rate, so the rotor-speed residual is not
        aliased).
    min_samples : int
        Runs shorter than this (after settling and decimation) are refused.
    statistic_rule : {"larger", "isolating"}
        Which statistic's contributions explain a stage (see `score_stage`); ``"larger"`` is the
        procedure of the paper and of `quadfdd reproduce`.
    centering : {"trajectory", "global"}
        ``"trajectory"`` (default): every variable is monitored as its deviation from the healthy
        runs' time-indexed mean, scaled by their time-indexed spread (`TrajectoryCentering`, multiway
        PCA): the rig's runs start alike, so the start transient is modelled rather than alarmed.
        ``"global"``: one mean per variable (the paper's PCA; flight logs, runs that do not start alike).
    false_alarm_rate : float or None
        The run-level false-alarm budget (default 0.01: 1 % of healthy runs, or 0.01 alarms per
        flight-minute with ``false_alarm_unit="minute"``). The detection limits are scaled so that the
        budget is met on held-out healthy training data (`quadfdd.diagnosis.calibration`); None keeps
        the plain α-limits (no budget, no calibration).
    false_alarm_unit : {"run", "minute"}
        What the budget counts: runs (the held-out groups are the training runs) or flight-minutes
        (blocks of `block_s` seconds of the training data).
    block_s : float
        Length of a held-out block (s) for ``false_alarm_unit="minute"``.
    explain_s : float or None
        Contributions explain at most this many seconds from a stage's first alarm (None: to the end
        of the run): the verdict is made on the fault's first effect (flight logs: 0.1 s).
    name_share : float or None
        The fine level names the smallest ranked set of components whose reconstruction brings the
        stage back in control or, with `name_share`, removes that share of its median statistic
        (`isolation.name_components`; flight logs: 0.95).
    slow_s : float or None
        A second, slow detection: the trailing mean over `slow_s` seconds of the detection stage's
        max(T²/limit, SPE/limit) against the α-limits, with its own limit calibrated to the same
        budget on the same held-out groups (each group's largest trailing mean). It catches a small
        persistent shift (a cut propeller in hover) that the fast rule, calibrated against gusts, lets
        pass. None (default): the fast rule alone, as in the paper. Needs a calibrated budget.
    secondary : {"physics", "hybrid"}
        Where the secondary variables come from. ``"physics"`` (default): the plant's torque formulas
        with the vehicle constants (`SecondaryVariables`). ``"hybrid"``: the paper's hybrid model,
        fitted on the healthy training runs (`HybridSecondaryVariables`: the prior model's
        aerodynamic torques, the gyroscopic torques of the term models Table 3's selection chose);
        it needs the simulator's ``*_true`` columns or measured rotor speeds in the training data.
    causal : bool, default False
        Secondary variables computed causally (`SecondaryVariables.causal`): what a flight scorer fed
        one sample at a time needs (`quadfdd.diagnosis.scorer`).

    With ``false_alarm_unit="minute"`` the budget is split between the rules that can alarm on a
    flight (the fast and slow detection rules and the motor stage), each calibrated on the held-out
    blocks by `calibration.ar_calibrate`; ``calibration_["rules"]`` holds each rule's limit.

    Attributes
    ----------
    variables_ : dict str -> list of str
        The variables of each fitted stage.
    monitors_ : dict str -> PCAMonitor
    skipped_ : dict str -> str
        Why a stage was not fitted.
    fine_used_ : dict str -> str
        The variable set (``"paper"`` or ``"residual"``) each fitted fine stage uses.
    centering_ : TrajectoryCentering or None
    calibration_ : dict
        The false-alarm calibration (`quadfdd.diagnosis.calibration.calibrate`): status, scale,
        reason, held-out peaks. The detection limits are the α-limits times ``scale``.
    """

    def __init__(self, params: HoverParams | None = None, n_components=0.90, alpha=0.99, t2_limit="empirical",
                 spe_limit="empirical", fine="residual", contribution="paper", settle=0.0,
                 persistence=3, decimate=1, min_samples=10, statistic_rule="larger", centering="trajectory",
                 false_alarm_rate=0.01, false_alarm_unit="run", block_s=10.0, explain_s=None, name_share=None,
                 slow_s=None, secondary="physics", causal=False):
        self.params = params
        self.n_components = n_components
        self.alpha = alpha
        self.t2_limit = t2_limit
        self.spe_limit = spe_limit
        self.fine = fine
        self.contribution = contribution
        self.settle = settle
        self.persistence = persistence
        self.decimate = decimate
        self.min_samples = min_samples
        self.statistic_rule = statistic_rule
        self.centering = centering
        self.false_alarm_rate = false_alarm_rate
        self.false_alarm_unit = false_alarm_unit
        self.block_s = block_s
        self.explain_s = explain_s
        self.name_share = name_share
        self.slow_s = slow_s
        self.secondary = secondary
        self.causal = causal

    # ------------------------------------------------------------------------------ fit
    def _check_params(self):
        if self.contribution not in CONTRIBUTION_METHODS:
            raise QuadfddError(f"unknown contribution method {self.contribution!r}; choose one of {CONTRIBUTION_METHODS}")
        if self.fine != "auto":
            stage_variables(4, self.fine)  # validates `fine`
        if self.statistic_rule not in STATISTIC_RULES:
            raise QuadfddError(f"unknown statistic rule {self.statistic_rule!r}; choose one of {STATISTIC_RULES}")
        for name in ("decimate", "persistence", "min_samples"):
            value = getattr(self, name)
            if not (_is_whole(value) and value >= 1):
                raise QuadfddError(f"{name} must be a whole number >= 1, got {value!r}")
        if not (_is_real(self.settle) and np.isfinite(self.settle) and self.settle >= 0):
            raise QuadfddError(f"settle must be a finite number >= 0 s, got {self.settle!r}")
        nc = self.n_components
        if not (isinstance(nc, str) or (_is_real(nc) and np.isfinite(nc) and nc > 0)):
            raise QuadfddError(f"n_components must be a share in (0, 1], a whole number or 'pa', got {nc!r}")
        if not (_is_real(self.alpha) and 0 < self.alpha < 1):
            raise QuadfddError(f"alpha must be a confidence level in (0, 1), got {self.alpha!r}")
        if self.secondary not in SECONDARY:
            raise QuadfddError(f"unknown secondary variables {self.secondary!r}; choose one of {SECONDARY}")
        if self.centering not in CENTERINGS:
            raise QuadfddError(f"unknown centering {self.centering!r}; choose one of {CENTERINGS}")
        far = self.false_alarm_rate
        if far is not None and not (isinstance(far, (int, float)) and 0 < far < 1):
            raise QuadfddError(f"false_alarm_rate must be a number between 0 and 1 (or None), got {far!r}")
        if self.false_alarm_unit not in UNITS:
            raise QuadfddError(f"unknown false-alarm unit {self.false_alarm_unit!r}; choose one of {UNITS}")
        if not (_is_real(self.block_s) and np.isfinite(self.block_s) and self.block_s > 0):
            raise QuadfddError(f"block_s must be a positive number of seconds, got {self.block_s!r}")
        if self.explain_s is not None and not (_is_real(self.explain_s) and np.isfinite(self.explain_s)
                                               and self.explain_s > 0):
            raise QuadfddError(f"explain_s must be None or a positive number of seconds, got {self.explain_s!r}")
        if self.name_share is not None and not (_is_real(self.name_share) and 0 < self.name_share < 1):
            raise QuadfddError(f"name_share must be None or a share in (0, 1), got {self.name_share!r}")
        if self.slow_s is not None and not (_is_real(self.slow_s) and np.isfinite(self.slow_s) and self.slow_s > 0):
            raise QuadfddError(f"slow_s must be None or a positive number of seconds, got {self.slow_s!r}")

    @property
    def params_(self) -> HoverParams:
        return self.params or HoverParams()

    def _secondary_part(self):
        """The unfitted secondary variables of `secondary`."""
        if self.secondary == "hybrid":
            from quadfdd.model.hybrid_secondary import HybridSecondaryVariables

            return HybridSecondaryVariables(self.params_)
        return SecondaryVariables(self.params_, causal=bool(self.causal))

    def _monitor(self):
        from quadfdd.monitoring import PCAMonitor

        return PCAMonitor(n_components=self.n_components, alpha=self.alpha, t2_limit=self.t2_limit,
                          spe_limit=self.spe_limit)

    def fit(self, healthy: pd.DataFrame, flights=None) -> DoubleGranularityFDD:
        """Fit the secondary-variable models and the four stage monitors on healthy runs.

        `flights` (optional, one id per row of `healthy`): which flight each row comes from. With
        ``false_alarm_unit="minute"`` and two flights or more, a held-out block is scored by monitors
        fitted on the *other* flights only, so that the calibrated limits hold the flight-to-flight
        differences a new flight will show, not only the variation within one flight."""
        self._check_params()
        self._check_input(healthy)
        sizes = healthy.groupby(schema.RUN).size() if schema.RUN in healthy.columns else pd.Series({0: len(healthy)})
        short = sizes[sizes < max(2, self.min_samples)]
        if len(short):
            raise QuadfddError(f"training run(s) {', '.join(f'{r} ({n} samples)' for r, n in short.head(5).items())} "
                               f"are too short: at least {max(2, self.min_samples)} samples are needed per run")
        try:
            self.secondary_ = self._secondary_part().fit(healthy)
        except QuadfddError:
            if self.fine != "auto" or self.secondary == "hybrid":
                raise
            # "auto" falls back to the paper's rotor variables when the motor model cannot be fitted:
            # the physics variables alone, no learned residual
            self.secondary_ = SecondaryVariables(self.params_, residuals=(), causal=bool(self.causal)).fit(healthy)
        self.centering_ = None
        raw = feats = self._raw_features(healthy)
        self.variables_, self.monitors_, self.skipped_, self.fine_used_ = {}, {}, {}, {}
        sets = ("residual", "effectiveness", "paper") if self.fine == "auto" else (self.fine,)
        options = [stage_variables(self.params_.n_motors, f) for f in sets]
        for stage in STAGES:
            tried, have = [], []
            for fine_set, candidates in zip(sets, options):
                if not candidates[stage]:
                    continue  # this set has no such stage (effectiveness: no rotor stage)
                have = [v for v in candidates[stage] if v in feats.columns]
                if len(have) >= 2:
                    break
                tried.append(f"at least 2 of {', '.join(candidates[stage])}")
            else:
                if not tried:  # no set asked for has this stage (effectiveness: no rotor stage)
                    self.skipped_[stage] = f"is not part of the {' or '.join(sets)} variable set"
                    continue
                mine = STAGE_REASONS.get(stage)
                why = "; ".join(f"{k} {v}" for k, v in self.secondary_.missing_reasons(healthy).items()
                                if mine is None or k.startswith(mine))
                self.skipped_[stage] = (f"needs {' or '.join(dict.fromkeys(tried))}; the data give "
                                        f"{', '.join(have) or 'none'}" + (f" ({why})" if why else ""))
                continue
            if stage in FINE_STAGES:
                self.fine_used_[stage] = fine_set
            self.variables_[stage] = have
            if stage == "detection" and self.centering == "trajectory" and raw[schema.RUN].nunique() >= 3:
                self.centering_ = TrajectoryCentering().fit(raw, have)
            x = self._center(feats) if stage == "detection" else feats
            self.monitors_[stage] = self._monitor().fit(x[have])
        if "detection" not in self.monitors_:
            raise QuadfddError(f"cannot monitor: {self.skipped_['detection']}")
        self.n_train_runs_ = int(healthy[schema.RUN].nunique()) if schema.RUN in healthy.columns else 1
        self.sample_period_ = sample_period(healthy)
        fl = None if flights is None else np.asarray(flights)
        if fl is not None and len(fl) != len(raw):
            raise QuadfddError(f"flights holds {len(fl)} ids for {len(raw)} training rows")
        self.calibration_ = self._calibrate(raw, fl)
        if self.calibration_.get("scale") is not None:
            det = self.monitors_["detection"]
            det.t2_limit_ = float(det.t2_limit_ * self.calibration_["scale"])
            det.spe_limit_ = float(det.spe_limit_ * self.calibration_["scale"])
        return self

    @staticmethod
    def _feature_columns(frame) -> list:
        return [c for c in frame.columns if c not in (schema.RUN, schema.TIME, *schema.LABEL_COLUMNS)]

    def _center(self, raw: pd.DataFrame) -> pd.DataFrame:
        return raw if self.centering_ is None else self.centering_.transform(raw)

    def _groups(self, raw: pd.DataFrame) -> tuple[np.ndarray, float | None]:
        """Held-out group of every row (runs, or blocks of `block_s` s) and a block's length in minutes."""
        runs = raw[schema.RUN].to_numpy()
        if self.false_alarm_unit == "run":
            return runs, None
        t = raw[schema.TIME].to_numpy(dtype=float)
        t0 = raw.groupby(schema.RUN)[schema.TIME].transform("min").to_numpy(dtype=float)
        block = np.floor((t - t0) / self.block_s).astype(int)
        _, groups = np.unique(np.stack([runs.astype(float), block.astype(float)]), axis=1, return_inverse=True)
        return groups.ravel(), self.block_s / 60.0

    def _calibrate(self, raw: pd.DataFrame, flights=None) -> dict:
        """Scale of the detection limits meeting the false-alarm budget (module `calibration`)."""
        if self.false_alarm_rate is None:
            return {"status": "off", "scale": None, "reason": "no false-alarm budget (false_alarm_rate=None)"}
        groups, minutes = self._groups(raw)
        names, sizes = np.unique(groups, return_counts=True)
        need = max(self.min_samples, 2 * int(self.persistence))
        if self.false_alarm_unit == "minute":  # a block shorter than half its length is not a block
            rate = 1.0 / max(float(np.median(np.diff(raw[schema.TIME].to_numpy(dtype=float)))), 1e-9)
            need = max(need, int(0.5 * self.block_s * rate))
        names = names[sizes >= need]
        window = self._slow_window(raw)
        stages = ["detection"] + (["motor"] if self.false_alarm_unit == "minute" and "motor" in self.monitors_ else [])
        held: dict = {stage: [] for stage in stages}
        if len(names) >= MIN_GROUPS:
            # on arrays: the held-out group's and the rest's rows, positions within their runs as the
            # frames' would be (a held-out block leaves a gap in its run's rest)
            runs = raw[schema.RUN].to_numpy() if schema.RUN in raw.columns else np.zeros(len(raw))
            for stage in stages:
                cols = self.variables_[stage]
                x_all = raw[cols].to_numpy(dtype=float)
                across = (flights is not None and self.false_alarm_unit == "minute"
                          and len(np.unique(flights)) >= 2)
                for g in names:
                    inside = groups == g
                    others = ~inside if not across else ~np.isin(flights, np.unique(flights[inside]))
                    h, rest = x_all[inside], x_all[others]
                    if stage == "detection" and self.centering_ is not None:
                        cen = TrajectoryCentering().fit_array(rest, runs[others], cols)
                        h = cen.transform_array(h, positions_in_runs(runs[inside]))
                        rest = cen.transform_array(rest, positions_in_runs(runs[others]))
                    mon = self._monitor().fit(rest)
                    held[stage].append(np.maximum(*limit_ratios(mon, *mon.statistics(h))))
        if self.false_alarm_unit == "minute":
            out = self._calibrate_minutes(held, raw, names, minutes, window)
            out["held_out_across_flights"] = bool(flights is not None and len(np.unique(flights)) >= 2)
        else:
            peaks = [persistent_peak(r, self.persistence) for r in held["detection"]]
            out = calibrate(peaks, float(self.false_alarm_rate), self.false_alarm_unit, minutes)
            if window is not None and out["status"] == "calibrated":
                # a group shorter than the window: its mean over the whole group
                slow_peaks = [float(np.nanmax(trailing_mean(r, min(window, len(r))))) for r in held["detection"]]
                slow = calibrate(slow_peaks, float(self.false_alarm_rate), self.false_alarm_unit, minutes)
                out.update(slow_s=float(self.slow_s), slow_limit=slow["scale"], slow_peaks=slow["peaks"])
        out["n_groups"] = max(out["n_groups"], len(names))
        if out["status"] == "inconclusive" and self.false_alarm_unit == "minute":
            out["reason"] += f" blocks of {self.block_s:g} s (at least {MIN_GROUPS * self.block_s:g} s of steady healthy flight)"
        elif out["status"] == "inconclusive":
            out["reason"] += " healthy runs"
        return out

    def _calibrate_minutes(self, held: dict, raw, names, minutes, window) -> dict:
        """Each flight rule's limit at its share of the per-minute budget (`calibration.ar_calibrate`)."""
        dt = float(np.median(np.diff(raw[schema.TIME].to_numpy(dtype=float))))
        # the motor stage (trim, effectiveness) moves slowly by construction: its rule is a trailing mean
        rules = [("fast", "detection", None)] + ([("slow", "detection", window)] if window is not None else []) + (
            [("motor", "motor", window)] if window is not None and held.get("motor") else [])
        share = float(self.false_alarm_rate) / len(rules)
        out = {"budget": float(self.false_alarm_rate), "unit": "minute", "method": "ar-simulation",
               "n_groups": len(names), "budget_share": share, "rules": {}}
        for i, (rule, stage, win) in enumerate(rules):
            # the slow rule averages each ratio clipped at the fast rule's limit (`FlightScorer` does the same)
            clip = out["rules"]["fast"].get("scale") if rule == "slow" else None
            res = ar_calibrate(held[stage], share, dt, self.persistence, win, minutes, seed=i, clip=clip)
            out["rules"][rule] = {k: v for k, v in res.items() if k not in ("budget", "unit")} | {"stage": stage}
        fast = out["rules"]["fast"]
        out.update(status=fast["status"], reason=fast.get("reason", ""), scale=fast.get("scale"),
                   held_out_minutes=fast["held_out_minutes"], minutes_to_count=3.0 / float(self.false_alarm_rate))
        if fast["status"] == "calibrated" and "slow" in out["rules"]:
            out.update(slow_s=float(self.slow_s), slow_limit=out["rules"]["slow"]["scale"])
        if fast["status"] == "calibrated" and "motor" in out["rules"]:
            out["motor_scale"] = out["rules"]["motor"]["scale"]
        return out

    def _slow_window(self, frame) -> int | None:
        """`slow_s` in samples of `frame` (None without a slow window)."""
        if self.slow_s is None or len(frame) < 2:
            return None
        dt = float(np.median(np.diff(frame[schema.TIME].to_numpy(dtype=float))))
        return max(1, int(round(self.slow_s / dt))) if dt > 0 else None

    def _slow_detection(self, det: StageResult, run: pd.DataFrame) -> int | None:
        """Attach the slow mean to the detection result; the sample where it first exceeds its limit."""
        cal = getattr(self, "calibration_", {}) or {}
        limit, window = cal.get("slow_limit"), self._slow_window(run)
        if limit is None or window is None or window > len(run):
            return None
        scale = cal.get("scale") or 1.0  # the slow mean is against the α-limits, before the fast scaling
        ratio = np.maximum(np.asarray(det.t2, dtype=float) / det.t2_limit,
                           np.asarray(det.spe, dtype=float) / det.spe_limit if det.spe_limit > 0 else 0.0) * scale
        det.slow, det.slow_limit = trailing_mean(ratio, window).tolist(), float(limit)
        hit = np.flatnonzero(np.nan_to_num(np.asarray(det.slow), nan=-np.inf) > limit)
        return int(hit[0]) if hit.size else None

    def _check_input(self, frame):
        if not isinstance(frame, pd.DataFrame):
            raise QuadfddError("the data must be a pandas DataFrame with the dataset columns (see the README)")
        if len(frame) == 0:
            raise QuadfddError("the data have no rows; give at least one run of samples")
        check_columns(frame, [schema.TIME] + schema.ANGLES + schema.voltages(self.params_.n_motors))
        m = self.params_.n_motors
        used = [schema.TIME, *schema.ANGLES, *schema.EULER_RATES, *schema.BODY_RATES, *schema.voltages(m), *schema.commanded(m),
                *schema.rotor_speeds(m)]
        present = [c for c in used if c in frame.columns]
        twice = sorted({str(c) for c in frame.columns[frame.columns.duplicated()] if c in present})
        if twice:
            raise QuadfddError(f"the column(s) {', '.join(twice)} appear more than once; keep one of each")
        dtypes = frame.dtypes
        nonnumeric = [c for c in present if not pd.api.types.is_numeric_dtype(dtypes[c])]
        if nonnumeric:
            raise QuadfddError(f"the column(s) {', '.join(nonnumeric)} hold non-numeric values; fix or drop those rows")
        # before any fit: NaN or inf reaching a least-squares solver fails deep in LAPACK (one pass over
        # the columns together; the bad ones named when there are any)
        finite = np.isfinite(frame[present].to_numpy(dtype=float)).all(axis=0)
        bad = [c for c, ok in zip(present, finite) if not ok]
        if bad:
            raise QuadfddError(f"the column(s) {', '.join(bad)} hold NaN or infinite values; clean or drop those rows")
        if schema.RUN in frame.columns and frame[schema.RUN].isna().any():
            raise QuadfddError(f"{int(frame[schema.RUN].isna().sum())} row(s) have no run id; fill or drop them")

    def features(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Primary and secondary variables, settled and decimated, with run, t and label columns.

        The detection stage sees them as deviations from the healthy trajectory
        (``centering="trajectory"``, `detection_features`); the other stages as they are.
        """
        self._check_fitted_secondary()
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
        base = frame[keep + schema.ANGLES + schema.voltages(self.params_.n_motors)]
        full = pd.concat([base, sec], axis=1)
        if schema.RUN not in full.columns:
            full.insert(0, schema.RUN, 0)
        pos = positions_in_runs(full[schema.RUN].to_numpy())
        mask = (pos % int(self.decimate) == 0) & (full[schema.TIME].to_numpy() >= self.settle - 1e-12)
        out = full[mask].reset_index(drop=True)
        counts = out.groupby(schema.RUN).size()
        all_runs = full[schema.RUN].unique()
        short = {r: int(counts.get(r, 0)) for r in all_runs if counts.get(r, 0) < self.min_samples}
        if keep_short:
            return out, short
        if short:
            raise QuadfddError(self._too_short(short) + "; give longer runs or lower --settle")
        return out

    def _too_short(self, short: dict) -> str:
        return (f"run(s) {', '.join(f'{r} ({n} samples)' for r, n in list(short.items())[:5])} are too short: "
                + self._samples_needed())

    def _samples_needed(self) -> str:
        return (f"at least {self.min_samples} samples are needed after skipping {self.settle} s and keeping every "
                f"{self.decimate}-th sample")

    def notes(self) -> list[str]:
        """Sentences on what this fitted model could not monitor and why (absent data)."""
        self._check_fitted()
        out = [f"stage '{stage}' is absent: it {why}" for stage, why in self.skipped_.items()]
        if self.centering == "trajectory" and self.centering_ is None:
            out.append("the detection stage uses one global mean: trajectory centering needs at least 3 healthy "
                       "training runs that start alike")
        return out

    def _check_fitted_secondary(self):
        if not hasattr(self, "secondary_"):
            raise NotFittedError("DoubleGranularityFDD is not fitted: call fit(healthy) or load a model file first")

    def _check_fitted(self):
        if not hasattr(self, "monitors_"):
            raise NotFittedError("DoubleGranularityFDD is not fitted: call fit(healthy) or load a model file first")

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
        return score_stage(self.monitors_[stage], x, start, self.persistence, self.contribution, explain,
                           self.statistic_rule, self._window(run), names=names)

    def _window(self, run: pd.DataFrame) -> int | None:
        """`explain_s` in samples of `run` (None: to the end of the run)."""
        if self.explain_s is None or len(run) < 2:
            return None
        dt = float(np.median(np.diff(run[schema.TIME].to_numpy(dtype=float))))
        return max(1, int(round(self.explain_s / dt))) if dt > 0 else None

    def _diagnose_run(self, run_id, run: pd.DataFrame, arrays: dict) -> Diagnosis:
        """One run; `arrays` holds each stage's variables of `run` as a float array."""
        label = str(run[schema.FAULT].iloc[0]) if schema.FAULT in run.columns else None
        onset_idx = 0
        onset = _onset_of(run)
        if onset is not None:
            after = np.flatnonzero(run[schema.TIME].to_numpy() >= onset - 1e-9)
            onset_idx = int(after[0]) if len(after) else len(run)
        det = self._stage("detection", run, arrays["detection"], None)
        slow_at = self._slow_detection(det, run)
        slow_first = slow_at is not None and (det.first_alarm is None or slow_at < det.first_alarm)
        if slow_first:
            det.alarmed, det.first_alarm = True, slow_at
        stages = {"detection": det}
        diag = Diagnosis(run=run_id, label=label, detected=det.alarmed, first_alarm=det.first_alarm,
                         delay=None if det.first_alarm is None else det.first_alarm - onset_idx,
                         stages=stages, t=run[schema.TIME].tolist())
        cal = getattr(self, "calibration_", {}) or {}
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
                                 f"for {self.persistence} consecutive samples")
            return diag
        if slow_first:
            diag.evidence.append(f"detection: the {self.slow_s:g} s mean of the primary variables' statistic leaves "
                                 f"its limit ({det.slow_limit:.2f} x the {self.alpha:g} limits, calibrated) at sample "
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
        self._coarse_verdict(diag, run)
        self._fine_verdict(diag, run, arrays)
        return diag

    def _coarse_verdict(self, diag: Diagnosis, run: pd.DataFrame) -> None:
        # offsets against the global healthy mean and spread (the coarse monitor's when it has the angles)
        mon = self.monitors_.get("coarse")
        if mon is None or not set(schema.ANGLES) <= set(mon.feature_names_in_):
            mon, run = self.monitors_["detection"], self._center(run)
        names = list(mon.feature_names_in_)
        z = (run[schema.ANGLES].iloc[diag.first_alarm:].mean().to_numpy()
             - mon.mean_[[names.index(a) for a in schema.ANGLES]]) / mon.scale_[[names.index(a) for a in schema.ANGLES]]
        diag.angle_offsets = {CHANNEL_OF_ANGLE[a]: float(v) for a, v in zip(schema.ANGLES, z)}
        diag.physics_channel = max(diag.angle_offsets, key=lambda k: abs(diag.angle_offsets[k]))
        coarse = diag.stages.get("coarse")
        if coarse is None or not coarse.contributions:
            diag.channels = [diag.physics_channel]
            diag.evidence.append("coarse: no coarse-level alarm; the channel is the one whose angle moved most "
                                 f"({diag.physics_channel})")
            return
        by_type: dict = {}
        for var, val in coarse.contributions.items():
            typ, ch = type_of(var), channel_of(var)
            if typ and ch:
                by_type.setdefault(typ, {}).setdefault(ch, 0.0)
                by_type[typ][ch] += val
        totals: dict = {}
        for typ, chans in by_type.items():
            s = sum(chans.values()) or 1.0
            top = max(chans, key=chans.get)
            diag.channel_by_type[typ] = top
            for ch, v in chans.items():
                totals[ch] = totals.get(ch, 0.0) + v / s
        votes = {ch: sum(1 for t in diag.channel_by_type.values() if t == ch) for ch in totals}
        diag.channels = sorted({*diag.channel_by_type.values()}, key=lambda c: (-votes[c], -totals[c]))
        agree = len(diag.channels) == 1
        parts = ", ".join(f"{TYPE_LABELS[t]} -> {c}" for t, c in diag.channel_by_type.items())
        diag.evidence.append(f"coarse ({coarse.statistic.upper()} contributions, {self.contribution}): {parts}; "
                             + ("the types agree" if agree else "the types disagree, all candidates kept"))
        diag.evidence.append(f"physics: the largest mean angle offset from healthy is {diag.physics_channel} "
                             f"({diag.angle_offsets[diag.physics_channel]:+.1f} healthy std)")

    def _fine_verdict(self, diag: Diagnosis, run: pd.DataFrame, arrays: dict, window: int | None = None) -> None:
        """Component type and named components (`window`: samples explained from the stage's first alarm;
        default `explain_s`)."""
        fine = {k: diag.stages[k] for k in ("motor", "rotor") if k in diag.stages}
        out = [k for k, s in fine.items() if s.alarmed]
        if not out:
            diag.component_type = "none"
            diag.evidence.append("fine: neither the motor- nor the rotor-level statistics raise a persistent alarm: "
                                 "no actuator fault (a sensor or a disturbance, or too small to isolate)")
            return
        chosen = max(out, key=lambda k: fine[k].strength)
        diag.component_type = chosen
        others = [k for k in fine if k != chosen]
        diag.evidence.append(
            # "strength" is a mean from the first alarm on: it can sit below 1 after a short alarm, so the
            # sentence says what each number is rather than "leave their limits (0.3 x limit)"
            f"fine: the {chosen}-level statistics raise a persistent alarm (mean {fine[chosen].strength:.1f} x limit "
            "from the first alarm on)"
            + "".join(f"; the {o}-level ones {'also raise one' if o in out else 'raise none'} "
                      f"({fine[o].strength:.1f} x limit)" for o in others))
        stage = fine[chosen]
        mon = self.monitors_[chosen]
        comp_vars: dict = {}
        for j, var in enumerate(stage.variables):
            c = component_of(var)
            if c is not None:
                comp_vars.setdefault(c, []).append(j)
        if not comp_vars:
            return
        score = {c: sum(stage.contributions.get(stage.variables[j], 0.0) for j in js) for c, js in comp_vars.items()}
        ranking = sorted(score, key=score.get, reverse=True)
        top = score[ranking[0]]
        if len(ranking) > 1 and abs(top - score[ranking[1]]) <= CONTRIBUTION_TIE * max(abs(top), 1e-300):
            # equal contributions (e.g. one residual direction left, or a stage whose variables move together):
            # which component comes "first" would be the sort's accident, not evidence
            tied = [c for c in ranking if abs(score[c] - top) <= CONTRIBUTION_TIE * max(abs(top), 1e-300)]
            diag.evidence.append(f"fine: the contributions of {', '.join(map(str, tied))} are equal (within "
                                 f"{CONTRIBUTION_TIE:g}): no component can be named from them")
            return
        al = stage.over_limit()  # the stage's own T² and SPE against its limits
        sel = np.flatnonzero(al)
        sel = sel[sel >= stage.first_alarm]
        window = self._window(run) if window is None else window
        if window is not None:
            sel = sel[sel < stage.first_alarm + window]
        z = (arrays[chosen][sel] - mon.mean_) / mon.scale_
        named, explained, trace = name_components(mon, z, ranking, comp_vars, share=self.name_share)
        names = self.params_.airframe.motor_names
        diag.components = named
        diag.component_names = [f"{names[c - 1]} {chosen} ({c})" for c in named]
        diag.explained = explained
        diag.evidence.append(
            f"fine: contributions rank {', '.join(str(c) for c in ranking)}; reconstructing "
            f"{', '.join(str(c) for c in named)} brings the median statistic from {trace[0]:.3g} to {trace[-1]:.3g} x limit"
            + ("" if explained else " (not back in control: the named set is the best found)"))

    # ---------------------------------------------------------------------- persistence
    def save(self, path):
        """Save as a zip of JSON and .npz (no pickle)."""
        from quadfdd.io.persist import save_bundle

        meta, arrays = self.to_bundle()
        return save_bundle(path, BUNDLE_KIND, meta, arrays)

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of a bundle (see `quadfdd.io.persist`), for models that nest this one."""
        self._check_fitted()
        meta = {"params": params_to_dict(self.params_), "options": self._options(),
                "variables": self.variables_, "skipped": self.skipped_, "n_train_runs": self.n_train_runs_,
                "fine_used": getattr(self, "fine_used_", {}),
                "calibration": self.calibration_, "sample_period": getattr(self, "sample_period_", None)}
        parts = {f"monitors/{stage}": mon.to_bundle() for stage, mon in self.monitors_.items()}
        parts["secondary"] = self.secondary_.to_bundle()
        if self.centering_ is not None:
            parts["centering"] = self.centering_.to_bundle()
        return nest(meta, {}, parts)

    @classmethod
    def load(cls, path) -> DoubleGranularityFDD:
        """Load a model saved by `save`; refuses other formats and versions with a clear message."""
        from quadfdd.io.persist import load_bundle

        meta, arrays = load_bundle(path, BUNDLE_KIND)
        return cls.from_bundle(meta, arrays, path)

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict, path="the model") -> DoubleGranularityFDD:
        """The model from the (meta, arrays) of `to_bundle`; `path` names the source in errors."""
        from quadfdd.monitoring import PCAMonitor

        try:
            # older models: no centering or budget (before 0.2), physics secondary variables (no `secondary` option)
            options = {"centering": "global", "false_alarm_rate": None, "secondary": "physics", **meta["options"]}
            if not isinstance(options.get("causal", False), bool):
                raise ValueError(f"causal is {options['causal']!r}, not true or false")
            self = cls(params=params_from_dict(meta["params"]), **options)
            self.variables_ = {k: list(v) for k, v in meta["variables"].items()}
            self.skipped_ = meta["skipped"]
            self.fine_used_ = dict(meta.get("fine_used", {}))
            self.n_train_runs_ = meta["n_train_runs"]
            period = meta.get("sample_period")
            if period is not None and not (_is_real(period) and np.isfinite(period) and period > 0):
                raise ValueError(f"sample_period is {period!r}, not a positive number")
            self.sample_period_ = period
            self.monitors_ = {stage: PCAMonitor.from_bundle(*unnest(f"monitors/{stage}", meta, arrays))
                              for stage in meta["monitors"]}
            self._check_params()
            self.secondary_ = type(self._secondary_part()).from_bundle(*unnest("secondary", meta, arrays))
            if self.secondary_.params_ != self.params_:
                raise QuadfddError("its secondary variables hold other vehicle parameters than the pipeline")
            self.centering_ = None
            if "centering" in meta:
                self.centering_ = TrajectoryCentering.from_bundle(*unnest("centering", meta, arrays))
            self.calibration_ = dict(meta.get("calibration") or {"status": "off", "scale": None, "reason": ""})
            self._check_loaded(path)
        except OutdatedModelError as exc:
            raise OutdatedModelError(f"{path}: {exc}") from None
        except QuadfddError as exc:
            raise QuadfddError(f"{path}: the model file is damaged ({exc}); refit it with 'quadfdd fit'") from None
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            raise QuadfddError(f"{path}: the model file is incomplete or damaged ({exc}); refit it with "
                               "'quadfdd fit'") from exc
        return self

    def _check_rate(self, data) -> None:
        """Refuse data sampled at another rate than the training data: every statistic, persistence and
        time-indexed mean is in samples (models saved before 0.2 have no rate and are not checked)."""
        trained = getattr(self, "sample_period_", None)
        got = sample_period(data) if isinstance(data, pd.DataFrame) else None
        if trained and got and abs(got - trained) > 1e-3 * trained:
            raise QuadfddError(f"the data are sampled every {got:g} s ({1 / got:.4g} Hz) but the model was fitted on "
                               f"data sampled every {trained:g} s ({1 / trained:.4g} Hz); resample the data or refit")

    def _check_loaded(self, path) -> None:
        """Refuse a loaded model whose parts `fit` could not have produced together."""
        self._check_params()
        if not all_finite(params_to_dict(self.params_)):
            raise QuadfddError("its vehicle parameters hold a value that is not a finite number")
        if "detection" not in self.monitors_:
            raise QuadfddError("it has no detection monitor")
        if self.centering_ is not None and list(self.centering_.columns_) != self.variables_["detection"]:
            raise QuadfddError("its trajectory centring does not hold the detection variables")
        if set(self.monitors_) != set(self.variables_) or not set(self.monitors_) <= set(STAGES):
            raise QuadfddError(f"its monitors {sorted(self.monitors_)} do not match its stages {sorted(self.variables_)}")
        for stage, mon in self.monitors_.items():
            names = getattr(mon, "feature_names_in_", None)
            if names is None or list(names) != self.variables_[stage]:
                raise QuadfddError(f"the {stage} monitor's variables do not match the stage's")
        if not (_is_whole(self.n_train_runs_) and self.n_train_runs_ >= 1):
            raise QuadfddError(f"n_train_runs is {self.n_train_runs_!r}")
        if not (isinstance(self.skipped_, dict) and all(isinstance(v, str) for v in self.skipped_.values())):
            raise QuadfddError("its skipped stages are not text")
        cal = self.calibration_
        if not (isinstance(cal, dict) and all_finite(cal)):
            raise QuadfddError("its false-alarm calibration holds a value that is not a finite number")
        for key in ("scale", "slow_limit"):
            value = cal.get(key)
            if value is not None and not (_is_real(value) and value > 0):
                raise QuadfddError(f"its false-alarm calibration {key} is {value!r}, not a positive number")

    def _options(self) -> dict:
        return {k: getattr(self, k) for k in ("n_components", "alpha", "t2_limit", "spe_limit", "fine",
                                              "contribution", "settle", "persistence", "decimate", "min_samples",
                                              "statistic_rule", "centering", "false_alarm_rate", "false_alarm_unit",
                                              "block_s", "explain_s", "name_share", "slow_s", "secondary",
                                              "causal")}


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
