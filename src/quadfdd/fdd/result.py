"""The result of diagnosing one run: statistics per stage, contributions, verdict and evidence."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

from quadfdd.core.display import Display
from quadfdd.core.jsonutil import jsonable

#: a stage's per-sample lists (left out of `Diagnosis.to_dict(series=False)`)
SERIES = ("t2", "spe", "slow")


@dataclass(repr=False)
class StageResult(Display):
    """One monitor's statistics over a run.

    Attributes
    ----------
    variables : list of str
    t2, spe : list of float, one per sample
    t2_limit, spe_limit : float
    alarmed : bool
        The run-level verdict of this stage (`persistence` consecutive samples over a limit).
    first_alarm : int or None
        Sample index where the first such stretch starts.
    strength : float
        Mean over the samples from the first alarm on of max(T²/limit, SPE/limit).
    contributions : dict str -> float
        Mean contribution of each variable over the alarmed samples (empty if none).
    slow, slow_limit : list of float and float, or None
        Detection stage with a slow window (`DoubleGranularityFDD.slow_s`): the trailing mean of
        max(T²/limit, SPE/limit) against the α-limits, and its calibrated limit (a small persistent
        shift sits in it long after every single sample is back under the fast limits).
    """

    variables: list
    t2: list
    spe: list
    t2_limit: float
    spe_limit: float
    alarmed: bool
    first_alarm: int | None
    strength: float
    statistic: str = "t2"
    contributions: dict = field(default_factory=dict)
    slow: list | None = None
    slow_limit: float | None = None
    run_t2: float | None = None
    run_t2_limit: float | None = None
    run_shift: dict = field(default_factory=dict)
    run_contributions: dict = field(default_factory=dict)

    @property
    def run_alarmed(self) -> bool:
        """Whether the run's means are over the run-level limit (False without a run-level stage)."""
        return self.run_t2 is not None and self.run_t2 > self.run_t2_limit

    def summary(self) -> dict:
        return {"variables": len(self.variables), "samples": len(self.t2), "alarmed": self.alarmed,
                "first_alarm": self.first_alarm, "strength": self.strength}

    def over_limit(self):
        """Per sample: is T² or SPE over its limit, or the slow mean over its own (bool ndarray; without a
        slow window what `PCAMonitor.alarms` calls "any")."""
        import numpy as np

        t2, spe = np.asarray(self.t2, dtype=float), np.asarray(self.spe, dtype=float)
        over = (t2 > self.t2_limit) | (spe > self.spe_limit)
        if self.slow is not None and self.slow_limit is not None:
            slow = np.asarray(self.slow, dtype=float)
            over |= np.nan_to_num(slow, nan=-np.inf) > self.slow_limit
        return over


@dataclass(repr=False)
class Diagnosis(Display):
    """What the double-granularity procedure found in one run.

    Attributes
    ----------
    run : int
    label : str or None
        The dataset's fault label, if any (never used by the procedure).
    detected : bool
    first_alarm : int or None
        Sample index of the detection.
    delay : int or None
        Samples from the fault onset (when labelled; else from the first sample) to the detection.
    stages : dict str -> StageResult
        ``detection``, ``coarse``, ``motor``, ``rotor``.
    channels : list of str
        Candidate faulty channels, most supported first (kept when the variable types disagree).
    channel_by_type : dict str -> str
        The channel each variable type ranks first (angles, tau_a, tau_b).
    physics_channel : str or None
        The channel whose mean angle offset from healthy (in healthy standard deviations) is largest.
    angle_offsets : dict str -> float
    component_type : str
        ``motor``, ``rotor`` or ``none`` (no fine-level monitor leaves its limits).
    components : list of int
        Named components (1-based motor / rotor numbers).
    component_names : list of str
    explained : bool
        Whether reconstructing the named components brings the fine monitor back in control.
    naming : str
        The rule the fine level named the components by: ``sample`` (the per-sample contributions from the
        stage's first alarm), ``run-shift`` or ``run-t2`` (the run means: `Namer.run_scores`); empty when no
        fine stage was asked.
    evidence : list of str
        One sentence per step of the reasoning.
    status : {"fault", "no fault", "inconclusive", ""}
        The run's verdict at the model's false-alarm budget: ``inconclusive`` when the budget could
        not be calibrated (too little healthy data) or no stage can say more; ``reason`` says why.
    reason : str
    """

    run: int
    label: str | None
    detected: bool
    first_alarm: int | None
    delay: int | None
    stages: dict
    channels: list = field(default_factory=list)
    channel_by_type: dict = field(default_factory=dict)
    physics_channel: str | None = None
    angle_offsets: dict = field(default_factory=dict)
    component_type: str = "none"
    components: list = field(default_factory=list)
    component_names: list = field(default_factory=list)
    explained: bool = False
    naming: str = ""
    evidence: list = field(default_factory=list)
    t: list = field(default_factory=list)
    status: str = ""
    reason: str = ""

    def to_dict(self, series: bool = True) -> dict:
        """A JSON-able dict; without `series` the per-sample lists (``t``, each stage's ``t2``, ``spe`` and
        ``slow``) are left out, which keeps a run's document a few hundred bytes."""
        d = asdict(self)
        if not series:
            d.pop("t")
            for stage in d["stages"].values():
                for key in SERIES:
                    stage.pop(key)
        return jsonable(d)

    def summary(self) -> dict:
        return {"run": self.run, "label": self.label, "verdict": self.verdict(), "first_alarm": self.first_alarm,
                "delay": self.delay, "samples": len(self.t), "stages": ", ".join(self.stages)}

    def to_frame(self):
        """The per-sample statistics as a DataFrame: ``t``, then per stage its T², SPE and whether either is
        over its limit (``detection_t2``, ``detection_spe``, ``detection_over``, ...)."""
        import pandas as pd

        cols = {"t": list(self.t)} if self.t else {}
        for name, st in self.stages.items():
            cols.update({f"{name}_t2": st.t2, f"{name}_spe": st.spe, f"{name}_over": st.over_limit()})
        return pd.DataFrame(cols)

    def stages_frame(self):
        """One row per stage: variables, limits, whether it alarmed, from which sample, how strongly."""
        import pandas as pd

        return pd.DataFrame([{"stage": k, "variables": len(v.variables), "t2_limit": v.t2_limit,
                              "spe_limit": v.spe_limit, "alarmed": v.alarmed, "first_alarm": v.first_alarm,
                              "strength": v.strength} for k, v in self.stages.items()])

    def _html_frame(self):
        return self.stages_frame()

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, data: dict) -> Diagnosis:
        data = dict(data)  # a document written without its series reads back with empty ones
        data["stages"] = {k: StageResult(**{"t2": [], "spe": [], **v}) for k, v in data["stages"].items()}
        return cls(**data)

    @classmethod
    def from_json(cls, text: str) -> Diagnosis:
        return cls.from_dict(json.loads(text))

    def verdict(self) -> str:
        """One line: the status (fault / no fault / inconclusive), channels, component type, components."""
        if self.status == "inconclusive":
            return f"inconclusive: {self.reason}"
        if not self.detected:
            return "no fault"
        comps = ", ".join(self.component_names) or "none named"
        kind = "no actuator fault isolated" if self.component_type == "none" else f"{self.component_type} fault"
        where = f" in channel(s) {'/'.join(self.channels)}" if self.channels else ""  # a motor rule names no channel
        return f"fault{where}; {kind}; components: {comps}"

    def plot(self, stages=("detection", "coarse", "motor", "rotor")):
        """T² and SPE of each stage with their limits, one row per stage; returns the figure."""
        from quadfdd.report.charts import stage_charts

        return stage_charts(self, stages)
