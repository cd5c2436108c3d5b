"""Baselines the double-granularity procedure is compared with in `quadfdd evaluate`.

Both return `Diagnosis` objects (a ``detection`` stage only), so one scoring code serves every method.

- `SingleLevelPCA`: one PCA monitor on the pipeline's whole feature frame (the 7 primary variables
  and the aerodynamic, body and rotor gyroscopic torques the data give), no hierarchy. Its verdict is
  read off the contributions averaged over the alarmed samples: the channel is that of the
  top-ranked variable that belongs to a channel (an angle or a torque); the component type and
  component come from the top-ranked variable overall: a voltage ``Vi`` names motor i, a rotor
  gyroscopic torque names the rotor type without a component, anything else names no component.
- `PriorResidualDetector`: the residual between the measured angular acceleration (the time
  derivative of the measured Euler-angle rates ``psi_dot, theta_dot, phi_dot``, the prior model's
  state, at the log rate) and the prior model's B·V prediction, per
  channel, smoothed by a causal moving mean (`window` samples, default 10 = 0.2 s) and standardised
  by its healthy mean and standard deviation; a sample alarms when the largest |standardised
  residual| exceeds its α-quantile over the healthy training samples. It names the channel with the
  largest mean |residual| over the alarmed samples and cannot name a component type or component
  (B has more columns than rows: volts cannot be recovered from three torques). Driven by the
  measured terminal voltages, it cannot see a drive (motor) fault at all: the prior model then
  matches the motion.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import check_is_fitted
from quadfdd.data.dataset import check_columns, runs_of
from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.budget.calibrator import Calibrator
from quadfdd.fdd.result import Diagnosis, StageResult
from quadfdd.fdd.rules import first_persistent
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import score_stage
from quadfdd.fdd.variables import channel_of, component_of
from quadfdd.model.secondary import AXES, per_run_gradient, tau_names
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.vehicle.params import HoverParams


def _label(run: pd.DataFrame):
    return str(run[schema.FAULT].iloc[0]) if schema.FAULT in run.columns else None


def _onset_index(run: pd.DataFrame) -> int:
    """Index of the first sample at or after the labelled fault onset (0 when unlabelled)."""
    if schema.FAULT_ONSET in run.columns and np.isfinite(run[schema.FAULT_ONSET].iloc[0]):
        after = np.flatnonzero(run[schema.TIME].to_numpy() >= run[schema.FAULT_ONSET].iloc[0] - 1e-9)
        return int(after[0]) if len(after) else len(run)
    return 0


class SingleLevelPCA:
    """One PCA monitor on all primary variables and torques, top contribution as the verdict.

    Parameters
    ----------
    params : HoverParams, optional
    decimate, persistence, alpha, n_components, contribution
        As in `DoubleGranularityFDD` (empirical limits).

    Attributes
    ----------
    features_ : DoubleGranularityFDD
        Fitted only to compute the feature frame (secondary variables, decimation).
    variables_ : list of str
        The monitored variables (those of the 16 candidates the data give).
    monitor_ : PCAMonitor
    """

    _fitted_attribute = "monitor_"
    _fit_hint = "call fit(healthy) first"

    def __init__(self, params: HoverParams | None = None, decimate=1, persistence=3, alpha=0.99,
                 n_components=0.90, contribution="paper"):
        self.params = params
        self.decimate = decimate
        self.persistence = persistence
        self.alpha = alpha
        self.n_components = n_components
        self.contribution = contribution

    def fit(self, healthy: pd.DataFrame) -> SingleLevelPCA:
        """Fit the feature frame and the monitor on healthy runs."""
        from quadfdd.monitoring import PCAMonitor

        self.features_ = DoubleGranularityFDD(
            params=self.params, monitor=PCAMonitor(alpha=self.alpha, t2_limit="empirical", spe_limit="empirical"),
            centering="global", window=RunWindow(decimate=self.decimate), alarm=AlarmRule(self.persistence),
            calibrator=Calibrator(false_alarm_rate=None)).fit(healthy)
        feats = self.features_.features(healthy)
        n = self.features_.params_.n_motors
        candidates = schema.ANGLES + schema.voltages(n) + tau_names("a") + tau_names("b") + tau_names("r")
        self.variables_ = [v for v in candidates if v in feats.columns]
        self.monitor_ = PCAMonitor(n_components=self.n_components, alpha=self.alpha, t2_limit="empirical",
                                   spe_limit="empirical").fit(feats[self.variables_])
        return self

    def diagnose(self, data: pd.DataFrame) -> list[Diagnosis]:
        """One `Diagnosis` per run: detection stage, channel, component type and component."""
        check_is_fitted(self)
        feats = self.features_.features(data)
        return [self._diagnose_run(int(r), run) for r, run in runs_of(feats)]

    def _diagnose_run(self, run_id: int, run: pd.DataFrame) -> Diagnosis:
        st = score_stage(self.monitor_, run[self.variables_], None, self.persistence, self.contribution)
        diag = Diagnosis(run=run_id, label=_label(run), detected=st.alarmed, first_alarm=st.first_alarm,
                         delay=None if st.first_alarm is None else st.first_alarm - _onset_index(run),
                         stages={"detection": st}, t=run[schema.TIME].tolist())
        if not st.alarmed:
            return diag
        ranked = sorted(st.contributions, key=st.contributions.get, reverse=True)
        chan = next((channel_of(v) for v in ranked if channel_of(v)), None)
        diag.channels = [chan] if chan else []
        top = ranked[0]
        if top in schema.voltages(self.features_.params_.n_motors):
            diag.component_type, diag.components = "motor", [component_of(top)]
        elif top.startswith("tau_r_"):
            diag.component_type = "rotor"
        diag.evidence.append(f"single-level PCA: {st.statistic.upper()} alarm at sample {st.first_alarm}; "
                             f"top contributions {', '.join(ranked[:3])}")
        return diag


class PriorResidualDetector:
    """Threshold on the prior-model residual: measured angular acceleration minus B·V.

    Parameters
    ----------
    params : HoverParams, optional
    decimate : int
        Keep every `decimate`-th sample before differentiating the rates (the log rate).
    window : int
        Length (samples at the log rate) of the causal moving mean applied to the residual.
    alpha : float
        Quantile of the healthy training statistic used as the threshold.
    persistence : int

    Attributes
    ----------
    input_matrix_ : ndarray of shape (3, n_motors)
        Angular acceleration per volt (rows yaw, pitch, roll), the prior model's B.
    center_, scale_ : ndarray of shape (3,)
        Healthy mean and standard deviation of the residual per channel.
    limit_ : float
        α-quantile over healthy training samples of max |standardised residual|.
    """

    _fitted_attribute = "limit_"
    _fit_hint = "call fit(healthy) first"

    def __init__(self, params: HoverParams | None = None, decimate=1, window=10, alpha=0.99, persistence=3):
        self.params = params
        self.window = window
        self.decimate = decimate
        self.alpha = alpha
        self.persistence = persistence

    def _residual(self, frame: pd.DataFrame) -> pd.DataFrame:
        if not isinstance(frame, pd.DataFrame):
            raise QuadfddError("the data must be a pandas DataFrame with the dataset columns (see the README)")
        n = (self.params or HoverParams()).n_motors
        check_columns(frame, [schema.TIME] + schema.EULER_RATES + schema.voltages(n))
        runs = frame[schema.RUN].to_numpy() if schema.RUN in frame.columns else np.zeros(len(frame), int)
        pos = pd.Series(runs).groupby(runs).cumcount().to_numpy()
        sub = frame[pos % int(self.decimate) == 0].reset_index(drop=True)
        sub_runs = runs[pos % int(self.decimate) == 0]
        acc = per_run_gradient(sub[schema.EULER_RATES].to_numpy(float), sub_runs, sub[schema.TIME].to_numpy(float))
        resid = acc - sub[schema.voltages(n)].to_numpy(float) @ self.input_matrix_.T
        # causal moving mean: differentiated rates are noise-dominated sample by sample
        resid = (pd.DataFrame(resid).groupby(sub_runs).rolling(int(self.window), min_periods=1).mean()
                 .reset_index(level=0, drop=True).sort_index().to_numpy())
        keep = [c for c in [schema.TIME, *schema.LABEL_COLUMNS] if c in sub.columns]
        out = sub[keep].copy()
        out.insert(0, schema.RUN, sub_runs)
        for k, ax in enumerate(AXES):
            out[f"r_{ax}"] = resid[:, k]
        return out

    def fit(self, healthy: pd.DataFrame) -> PriorResidualDetector:
        """Learn the residual's healthy mean, spread and threshold."""
        from quadfdd.plant.prior import prior_model

        self.input_matrix_ = prior_model(self.params)[1][3:]
        r = self._residual(healthy)[[f"r_{ax}" for ax in AXES]].to_numpy()
        self.center_, self.scale_ = r.mean(axis=0), r.std(axis=0, ddof=1)
        self.limit_ = float(np.quantile(np.abs((r - self.center_) / self.scale_).max(axis=1), self.alpha))
        return self

    def diagnose(self, data: pd.DataFrame) -> list[Diagnosis]:
        """One `Diagnosis` per run: detection and channel only."""
        check_is_fitted(self)
        res = self._residual(data)
        return [self._diagnose_run(int(r), run) for r, run in runs_of(res)]

    def _diagnose_run(self, run_id: int, run: pd.DataFrame) -> Diagnosis:
        z = np.abs((run[[f"r_{ax}" for ax in AXES]].to_numpy() - self.center_) / self.scale_)
        stat = z.max(axis=1)
        first = first_persistent(stat > self.limit_, self.persistence)
        st = StageResult(variables=[f"r_{ax}" for ax in AXES], t2=stat.tolist(), spe=[0.0] * len(stat),
                         t2_limit=self.limit_, spe_limit=0.0, alarmed=first is not None, first_alarm=first,
                         strength=float(np.mean(stat[first or 0:]) / self.limit_), statistic="t2")
        diag = Diagnosis(run=run_id, label=_label(run), detected=first is not None, first_alarm=first,
                         delay=None if first is None else first - _onset_index(run), stages={"detection": st},
                         t=run[schema.TIME].tolist())
        if first is not None:
            sel = np.flatnonzero(stat > self.limit_)
            mean = z[sel[sel >= first]].mean(axis=0)
            st.contributions = {f"r_{ax}": float(v) for ax, v in zip(AXES, mean)}
            diag.channels = [AXES[int(np.argmax(mean))]]
        return diag
