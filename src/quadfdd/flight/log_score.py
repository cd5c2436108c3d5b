"""What scoring one flight log found (`LogScore`), against its fault label when it has one."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from quadfdd.core import schema
from quadfdd.core.display import Display
from quadfdd.fdd.rules import count_episodes
from quadfdd.flight.scoring.verdict import Verdict
from quadfdd.monitoring.limits import limit_ratio

#: a first alarm this long (s) before a labelled onset is a false one (not label timing)
EARLY_ALARM_S = 0.5


# ------------------------------------------------------------------------------- results
@dataclass(kw_only=True, repr=False)
class LogScore(Display, Verdict):
    """What scoring one log found: the flight's `Verdict` (status, reason, episodes, the first episode's
    channels and components, counts, shares, loss of control), with what the log adds and the
    evaluation against its fault label when it has one.

    Attributes
    ----------
    source, format : str
    rate_hz : float
    segment : dict
        The airborne span scored (start_s, stop_s).
    n_scored : int
        Samples the rules scored (airborne, inside the envelope, not repaired).
    train : str
        How the monitors were trained.
    onset_s : float or None
        Labelled fault onset.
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
    calibration : dict
        The limits the rules used (scale, its bootstrap interval, the held-out minutes behind it).
    verdict : str
        The verdict in words.
    components_after_onset : list of int or None
        Evaluation only, for a labelled log: the components named by the episode that starts at or
        after the onset (the log's own verdict explains its first episode, which may be a false one).
    stages : list of str
    notes : list of str
    diagnosis : Diagnosis
        The scored samples' statistics per stage, for the charts (not in `to_dict` unless asked).
    frame : DataFrame
        The scored rows (for the charts; never serialised).
    """

    source: str
    format: str
    rate_hz: float
    segment: dict
    n_scored: int
    train: str
    onset_s: float | None
    detected_after_onset: bool | None
    delay_s: float | None
    pre_onset_alarm_share: float | None
    false_alarm_before_onset: bool | None
    alarm_rate: float
    verdict: str
    stages: list
    notes: list
    calibration: dict = field(default_factory=dict)
    components_after_onset: list | None = None
    diagnosis: object = field(repr=False, default=None)
    frame: object = field(repr=False, default=None)
    evidence_series: dict | None = field(repr=False, default=None)

    @classmethod
    def from_verdict(cls, meta, verdict: Verdict, scorer, train: str, notes, frame) -> LogScore:
        """The log's result from the `Verdict` of its `FlightScorer` (`scorer` holds the scored series)."""
        series = scorer.series
        t = np.asarray(series["t"], dtype=float)
        over = scorer.limits.fast_ratio(np.asarray(series["ratio"], dtype=float)) > 1.0
        onset = meta.get("fault_onset")
        episodes = verdict.episodes
        share = pre_alarm = after = delay = None
        after_onset = None
        if onset is not None:
            # episodes up to EARLY_ALARM_S before the label are label timing (at 20 Hz the commands move a
            # sample before it), not false alarms: they count as detections with a negative delay
            pre = t < onset - EARLY_ALARM_S - 1e-9
            if pre.any():
                share = float(np.mean(over[pre]))
            pre_alarm = any(e.start_s < onset - EARLY_ALARM_S - 1e-9 for e in episodes)
            late = [e for e in episodes if e.start_s >= onset - EARLY_ALARM_S - 1e-9]
            after = bool(late)
            delay = float(late[0].start_s - onset) if late else None
            if late and late[0].explanation:
                after_onset = list(late[0].explanation["components"])
        diag = _diagnosis_shell(scorer, verdict)  # its stages' series are built when the diagnosis is read
        lost = verdict.loss_of_control
        if verdict.status == "inconclusive":
            text = f"inconclusive: {verdict.reason}"
        elif lost is not None:
            text = (f"fault: loss of control at {lost.t:.2f} s in channel {lost.channel}; components: "
                    + (", ".join(verdict.component_names) or "none named"))
        elif verdict.first_rule == "plausibility" and verdict.component_type != "motor":
            found = next(e for e in verdict.episodes if e.rule == "plausibility").explanation
            text = f"fault: {found['verdict']} from {verdict.first_alarm_s:.2f} s (a {found['component_type']} fault)"
        else:
            text = diag.verdict()
        cal = scorer.fdd.calibration_ or {}
        calib = {k: cal.get(k) for k in ("status", "method", "budget", "budget_share", "n_groups", "held_out_minutes",
                                         "minutes_to_count", "scale", "slow_limit", "motor_scale")}
        calib["rules"] = {name: {k: r.get(k) for k in ("scale", "scale_point", "scale_interval", "ar_order", "floored")}
                          for name, r in cal.get("rules", {}).items()}
        span = verdict.scored_from_s, verdict.scored_to_s
        return cls(**verdict.verdict_fields() | {
                       "scored_from_s": float(span[0]) if span[0] is not None else float("nan"),
                       "scored_to_s": float(span[1]) if span[1] is not None else float("nan")},
                   source=meta["source"], format=meta["format"], rate_hz=float(meta["rate_hz"]),
                   segment={"start_s": span[0], "stop_s": span[1]}, n_scored=int(t.size), train=train, onset_s=onset,
                   detected_after_onset=after, delay_s=delay, pre_onset_alarm_share=share,
                   false_alarm_before_onset=pre_alarm, alarm_rate=float(np.mean(over)) if over.size else 0.0,
                   verdict=text, stages=list(scorer.fdd.monitors_), notes=list(dict.fromkeys(notes)),
                   calibration=calib, components_after_onset=after_onset,
                   diagnosis=_Deferred(_charted_stages, diag, scorer.series, _StageInputs.of(scorer), verdict),
                   evidence_series=LazySeries(_evidence_series, _EvidenceInputs.of(scorer)),
                   frame=_Deferred(_scored_rows, frame, t))

    def to_dict(self, diagnosis: bool = False) -> dict:
        """A JSON-able dict: the log's fields, then the verdict's (with the full diagnosis when `diagnosis`)."""
        from quadfdd.core.jsonutil import jsonable

        shared = [f.name for f in fields(Verdict)]
        own = [f.name for f in fields(self) if f.name not in shared]
        d = {k: getattr(self, k) for k in [*own, *shared] if k not in ("diagnosis", "frame", "evidence_series")}
        if diagnosis and self.diagnosis is not None:
            d["diagnosis"] = self.diagnosis.to_dict()
        return jsonable(d)

    def summary(self) -> dict:
        return {"source": self.source, "verdict": self.verdict, "first_alarm_s": self.first_alarm_s,
                "onset_s": self.onset_s, "delay_s": self.delay_s, "scored": f"{self.n_scored} samples",
                "train": self.train}

    def to_frame(self):
        """The evidence per scored sample: ``t``, the detection statistic and the slow mean over the limits
        the verdict used (``fast``, ``slow``), each motor-stage variable."""
        import pandas as pd

        ev = self.evidence_series or {}
        cols = {"t": ev.get("t", []), "fast": ev.get("fast", [])}
        if ev.get("slow") is not None:
            cols["slow"] = ev["slow"]
        cols.update({name: v[0] for name, v in (ev.get("motor") or {}).items()})
        return pd.DataFrame(cols)

    def _html_frame(self):
        import pandas as pd

        return pd.DataFrame([{k: e[k] for k in ("rule", "start_s", "confirmed_s", "stop_s", "peak")}
                             for e in self.episodes])

    def row(self) -> dict:
        """One line of the per-log summary table (`summary_row`)."""
        return summary_row(self.to_dict())

    def plot(self):
        """Stage statistics against their limits and the log's signals on one time axis; returns the figure."""
        from quadfdd.report.flight_charts import log_chart

        return log_chart(self)


class LazySeries(Mapping):
    """A dict of chart series computed on first use (`make(inputs)`): scoring a log does not pay for charts
    nobody draws. Pickled, it is the dict."""

    def __init__(self, make, inputs):
        self._make, self._inputs, self._data = make, inputs, None

    def _get(self) -> dict:
        if self._data is None:
            self._data, self._make, self._inputs = self._make(self._inputs), None, None
        return self._data

    def __getitem__(self, key):
        return self._get()[key]

    def __iter__(self):
        return iter(self._get())

    def __len__(self) -> int:
        return len(self._get())

    def __reduce__(self):
        return dict, (self._get(),)


@dataclass(frozen=True)
class _EvidenceInputs:
    """What `_evidence_series` reads of a closed scorer (not the scorer itself, which holds its buffers)."""

    series: dict
    fdd: object
    limits: object
    rules: object
    dt: float

    @classmethod
    def of(cls, scorer) -> _EvidenceInputs:
        return cls(scorer.series, scorer.fdd, scorer.limits, scorer.rules, scorer.dt)


def _evidence_series(scorer) -> dict:
    """What the log page draws as evidence: the detection ratio and the slow mean over their calibrated
    limits, and each motor-stage variable against its healthy band (training mean ± 3 std)."""
    series, fdd, limits = scorer.series, scorer.fdd, scorer.limits
    out = {"t": np.asarray(series["t"], dtype=float),
           "fast": limits.fast_ratio(np.asarray(series["ratio"], dtype=float)),
           "fast_scale": limits.fast, "slow": None, "motor": {}}
    if limits.slow is not None:
        out["slow"] = np.asarray(series["slow"], dtype=float) / limits.slow
    motor_rule = scorer.rules.means.get("motor")
    if motor_rule is not None and len(series.get("motor_ratio", [])) == len(out["t"]):
        # the motor rule's own mean, recomputed over the scored samples (any chunking gives the same means)
        from quadfdd.flight.scoring.episodes import MeanRule

        mean, _ = MeanRule("motor", motor_rule.window_s, motor_rule.limit, scorer.dt).run(
            out["t"], np.asarray(series["motor_ratio"], dtype=float))
        out["motor_mean"], out["motor_limit"] = mean / motor_rule.limit, motor_rule.limit
    if scorer.rules.motors and len(series.get("motor_x", ())):  # each motor's own mean against its own limit
        from quadfdd.fdd.motor_evidence import motor_groups, own_evidence
        from quadfdd.flight.scoring.episodes import MeanRule

        own = own_evidence(np.vstack(series["motor_x"]), motor_groups(fdd.variables_["motor"]))
        out["motor_means"] = {c: MeanRule("motor", r.window_s, r.limit, scorer.dt).run(out["t"], own[c])[0] / r.limit
                              for c, r in scorer.rules.motors.items() if c in own}
    if len(series.get("motor_x", ())) and "motor" in fdd.monitors_:
        mon, x = fdd.monitors_["motor"], np.vstack(series["motor_x"])
        for j, name in enumerate(fdd.variables_["motor"]):
            out["motor"][name] = (x[:, j], float(mon.mean_[j] + 3 * mon.scale_[j]))
    return out


def _lead_explanation(verdict: Verdict) -> dict:
    """The explanation of the episode the verdict's evidence explains: the first one with an explanation (a
    plausibility finding at the same time has none); empty without one."""
    first = verdict.first_alarm_s
    lead = None if first is None else next(
        (e for e in verdict.episodes if e.start_s == first and "contributions" in (e.explanation or {})), None)
    return (lead.explanation if lead is not None else None) or {}


def _diagnosis_shell(scorer, verdict: Verdict):
    """The `Diagnosis` of the charts without its stages (`_charted_stages` adds them): what its verdict line reads."""
    from quadfdd.fdd.result import Diagnosis

    t = np.asarray(scorer.series["t"], dtype=float)
    first = verdict.first_alarm_s
    first_idx = int(np.searchsorted(t, first)) if first is not None and t.size else None
    exp = _lead_explanation(verdict)
    return Diagnosis(run=str(scorer.source), label=None, detected=bool(verdict.detected), first_alarm=first_idx,
                     delay=None, stages={}, channels=list(verdict.channels),
                     channel_by_type=dict(exp.get("channel_by_type", {})), physics_channel=exp.get("physics_channel"),
                     component_type=verdict.component_type if verdict.component_type in ("motor", "rotor") else "none",
                     components=list(verdict.components),
                     component_names=list(verdict.component_names), evidence=list(verdict.evidence), t=[],
                     status=verdict.status, reason=verdict.reason)


@dataclass(frozen=True)
class _StageInputs:
    """What `_charted_stages` reads of a closed scorer (not the scorer itself, which holds its buffers)."""

    stages: list
    fdd: object
    limits: object

    @classmethod
    def of(cls, scorer) -> _StageInputs:
        return cls(list(scorer.stages), scorer.fdd, scorer.limits)


def _charted_stages(diag, series: dict, inputs: _StageInputs, verdict: Verdict):
    """`diag` (a `_diagnosis_shell`) with the scored samples' times and each stage's statistics."""
    from quadfdd.fdd.result import StageResult

    fdd, limits = inputs.fdd, inputs.limits
    diag.t = np.asarray(series["t"], dtype=float).tolist()
    first, first_idx = verdict.first_alarm_s, diag.first_alarm
    exp = _lead_explanation(verdict)
    for s in inputs.stages:
        mon = fdd.monitors_[s]
        # the detection stage at the limits its fast rule applies, the others at their α-limits
        t2_limit, spe_limit = (limits.detection_limits(mon) if s == "detection"
                               else (float(mon.t2_limit_), float(mon.spe_limit_)))
        t2, spe = np.asarray(series[f"{s}_t2"], dtype=float), np.asarray(series[f"{s}_spe"], dtype=float)
        ratio = limit_ratio(t2, spe, t2_limit, spe_limit)
        # mean x limit from the first alarm on (the whole flight without one), as a run's stage reports it
        from_ = ratio[first_idx:] if first_idx is not None else ratio
        # the lead episode's explanation measured a stage's strength over its window: the same number here,
        # so that a chart's title and the evidence beside it say one thing
        strength = exp.get("strengths", {}).get(s, float(np.mean(from_)) if from_.size else 0.0)
        diag.stages[s] = StageResult(variables=list(fdd.variables_[s]), t2=t2.tolist(), spe=spe.tolist(),
                                     t2_limit=float(t2_limit), spe_limit=float(spe_limit),
                                     alarmed=exp.get("alarmed", {}).get(s, first is not None),
                                     first_alarm=first_idx if s == "detection" else None, strength=float(strength),
                                     statistic=exp.get("statistics", {}).get(s, "t2"),
                                     contributions=dict(exp.get("contributions", {}).get(s, {})))
    det = diag.stages["detection"]
    if limits.slow is not None:
        det.slow, det.slow_limit = np.asarray(series["slow"], dtype=float).tolist(), limits.slow
    return diag


def _scored_rows(frame, t):
    """The rows of the log's `frame` the scorer scored (times `t`), renumbered."""
    return frame[np.isin(frame[schema.TIME].to_numpy(), t)].reset_index(drop=True)


class _Deferred:
    """A `LogScore` field's value computed at its first read (``make(*inputs)``): scoring a log does not pay
    for the charts' frame and statistics nobody reads. Pickled, it is the value."""

    __slots__ = ("make", "inputs")

    def __init__(self, make, *inputs):
        self.make, self.inputs = make, inputs

    def __reduce__(self):
        return _value, (self.make(*self.inputs),)


def _value(v):
    return v


def _deferred_field(name: str) -> property:
    """The `LogScore` field `name` as a property: a `_Deferred` value is computed at its first read, then kept."""
    key = "_" + name

    def get(self):
        v = self.__dict__.get(key)
        if isinstance(v, _Deferred):
            v = self.__dict__[key] = v.make(*v.inputs)
        return v

    def put(self, value):
        self.__dict__[key] = value

    return property(get, put, doc=f"`{name}`, computed at its first read")


for _name in ("diagnosis", "frame"):
    setattr(LogScore, _name, _deferred_field(_name))


def summary_row(score: dict) -> dict:
    """One line of the per-log summary table from a `LogScore.to_dict()`."""
    verdict = score.get("status") or ("fault" if score["detected"] else "no fault")
    motors = ",".join(str(c) for c in score["components"]) or "-"
    if verdict == "inconclusive" and motors != "-":  # named by an uncalibrated alarm: a candidate, not a fault
        motors = f"candidate {motors}"

    def _s(v):
        return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.1f}"

    return {"log": score["source"], "scored_s": f"{_s(score['scored_from_s'])}-{_s(score['scored_to_s'])}",
            "onset_s": score["onset_s"], "first_alarm_s": score["first_alarm_s"], "rule": score.get("first_rule") or "-",
            "delay_s": score["delay_s"], "pre_onset_alarm_share": score["pre_onset_alarm_share"],
            "outside": f"{100 * score.get('outside_share', 0):.0f} %", "alarm_rate": score["alarm_rate"],
            "verdict": verdict, "type": score["component_type"] if score["detected"] else "-", "motors": motors}


#: how many times k consecutive samples over a limit start anew (the name flight scoring has always offered)
alarm_episodes = count_episodes


def detection_over_limit(diag) -> np.ndarray:
    """Per scored sample: is the detection T² or SPE over its limit."""
    return diag.stages["detection"].over_limit()
