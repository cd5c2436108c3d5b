"""What scoring one flight log found (`LogScore`), against its fault label when it has one."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from quadfdd import schema

#: a first alarm this long (s) before a labelled onset is a false one (not label timing)
EARLY_ALARM_S = 0.5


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
    evidence_series: dict | None = field(repr=False, default=None)

    @classmethod
    def from_result(cls, meta, result: dict, scorer, train: str, notes, frame) -> LogScore:
        """The summary of a `FlightScorer.verdict` (`scorer` holds the scored series)."""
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
                   evidence_series=_evidence_series(scorer),
                   frame=frame[np.isin(frame[schema.TIME].to_numpy(), t)].reset_index(drop=True))

    def to_dict(self, diagnosis: bool = False) -> dict:
        """A JSON-able dict (with the full diagnosis when `diagnosis`)."""
        from quadfdd.jsonutil import jsonable

        d = {k: v for k, v in asdict(self).items() if k not in ("diagnosis", "frame", "evidence_series")}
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


def _evidence_series(scorer) -> dict:
    """What the log page draws as evidence: the detection ratio and the slow mean over their calibrated
    limits, and each motor-stage variable against its healthy band (training mean ± 3 std)."""
    series, fdd = scorer.series, scorer.fdd
    out = {"t": np.asarray(series["t"], dtype=float),
           "fast": np.asarray(series["ratio"], dtype=float) / scorer.fast_scale,
           "fast_scale": scorer.fast_scale, "slow": None, "motor": {}}
    if scorer.slow_limit is not None:
        out["slow"] = np.asarray(series["slow"], dtype=float) / float(scorer.slow_limit)
    if series.get("motor_x") and "motor" in fdd.monitors_:
        mon, x = fdd.monitors_["motor"], np.vstack(series["motor_x"])
        for j, name in enumerate(fdd.variables_["motor"]):
            out["motor"][name] = (x[:, j], float(mon.mean_[j] + 3 * mon.scale_[j]))
    return out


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
        t2, spe = np.asarray(series[f"{s}_t2"], dtype=float), np.asarray(series[f"{s}_spe"], dtype=float)
        ratio = np.maximum(t2 / mon.t2_limit_, spe / mon.spe_limit_ if mon.spe_limit_ > 0 else 0.0)
        # mean x limit from the first alarm on (the whole flight without one), as a run's stage reports it
        from_ = ratio[first_idx:] if first_idx is not None else ratio
        stages[s] = StageResult(variables=list(fdd.variables_[s]), t2=t2.tolist(), spe=spe.tolist(),
                                t2_limit=float(mon.t2_limit_), spe_limit=float(mon.spe_limit_),
                                alarmed=first is not None, first_alarm=first_idx if s == "detection" else None,
                                strength=float(np.mean(from_)) if from_.size else 0.0,
                                statistic=exp.get("statistics", {}).get(s, "t2"),
                                contributions=dict(exp.get("contributions", {}).get(s, {})))
    det = stages["detection"]
    if scorer.slow_limit is not None:
        det.slow, det.slow_limit = list(series["slow"]), float(scorer.slow_limit)
    diag = Diagnosis(run=str(scorer.source), label=None, detected=bool(result["detected"]), first_alarm=first_idx,
                     delay=None,
                     stages=stages, channels=list(result["channels"]),
                     channel_by_type=dict(exp.get("channel_by_type", {})), physics_channel=exp.get("physics_channel"),
                     component_type=result["component_type"], components=list(result["components"]),
                     component_names=list(result["component_names"]), evidence=list(result["evidence"]), t=t,
                     status=result["status"], reason=result["reason"])
    return diag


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
