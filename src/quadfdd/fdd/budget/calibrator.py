"""The false-alarm budget a user states, and the detection limits that meet it on held-out healthy data.

`Calibrator` is a part of `DoubleGranularityFDD`. It holds the budget and what it counts; given the
fitted pipeline and its training features it leaves each held-out group out in turn (runs, or blocks
of `block_s` seconds), scores it with monitors fitted on the rest, and calibrates every alarm rule on
the held-out series (`quadfdd.fdd.budget.peak_limits`: a Gumbel tail of run peaks, or for
flight-minutes the AR simulation of `ar_calibrate`).
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import LONGEST_WINDOW_S, Interval, Options, ParamsMixin
from quadfdd.core.jsonutil import all_finite
from quadfdd.data.dataset import positions_in_runs, sample_period
from quadfdd.fdd.budget import between_flights as between
from quadfdd.fdd.budget.peak_limits import MIN_GROUPS, UNITS, ar_calibrate, calibrate
from quadfdd.fdd.motor_evidence import calibrate_motors, motor_groups, motor_window
from quadfdd.fdd.rules import monitor_ratio, persistent_peak, trailing_mean
from quadfdd.monitoring.trajectory import TrajectoryCentering

#: the smallest budget: below it a rule's share per held-out group rounds 1 - share to 1 (no quantile)
MIN_FALSE_ALARM_RATE = 1e-9


class Calibrator(ParamsMixin):
    """The false-alarm budget and its calibration.

    Parameters
    ----------
    false_alarm_rate : float or None
        The budget (default 0.01: 1 % of healthy runs, or 0.01 alarms per flight-minute with
        ``unit="minute"``). The detection limits are scaled so that the budget is met on held-out
        healthy training data; None keeps the plain α-limits (no budget, no calibration).
    unit : {"run", "minute"}
        What the budget counts: runs (the held-out groups are the training runs) or flight-minutes
        (blocks of `block_s` seconds of the training data). With ``"minute"`` the budget is split
        between the rules that can alarm on a flight (the fast and slow detection rules and the motor
        stage), each calibrated by `calibration.ar_calibrate`; the result's ``"rules"`` holds each
        rule's limit.
    block_s : float
        Length of a held-out block (s) for ``unit="minute"``.
    """

    _parameter_constraints = {"false_alarm_rate": [None, Interval(MIN_FALSE_ALARM_RATE, 1, closed="left")],
                              "unit": [Options(*UNITS)], "block_s": [Interval(0, None, closed="neither")]}

    def __init__(self, false_alarm_rate=0.01, unit="run", block_s=10.0):
        self.false_alarm_rate = false_alarm_rate
        self.unit = unit
        self.block_s = block_s

    def groups(self, raw) -> tuple[np.ndarray, float | None]:
        """Held-out group of every row (runs, or blocks of `block_s` s) and a block's length in minutes."""
        runs = raw[schema.RUN].to_numpy()
        if self.unit == "run":
            return runs, None
        t = raw[schema.TIME].to_numpy(dtype=float)
        t0 = raw.groupby(schema.RUN)[schema.TIME].transform("min").to_numpy(dtype=float)
        block = np.floor((t - t0) / self.block_s).astype(int)
        _, groups = np.unique(np.stack([runs.astype(float), block.astype(float)]), axis=1, return_inverse=True)
        return groups.ravel(), self.block_s / 60.0

    def calibrate(self, fdd, raw, flights=None) -> dict:
        """The calibration of the fitted pipeline `fdd` on its training features `raw` (`flights`: one
        flight id per row, so that a held-out block is scored by monitors fitted on the other flights)."""
        if self.false_alarm_rate is None:
            return {"status": "off", "scale": None, "reason": "no false-alarm budget (false_alarm_rate=None)"}
        persistence = int(fdd.alarm.persistence)
        groups, minutes = self.groups(raw)
        names, sizes = np.unique(groups, return_counts=True)
        need = max(fdd.window.min_samples, 2 * persistence)
        if self.unit == "minute":  # a block shorter than half its length is not a block
            rate = 1.0 / max(sample_period(raw) or 0.0, 1e-9)
            need = max(need, int(0.5 * self.block_s * rate))
        names = names[sizes >= need]
        window = fdd.alarm.slow_window(raw)
        # it would size the simulation's buffers, never be full (with too few blocks nothing is simulated: the
        # calibration says so and the verdicts read inconclusive)
        if window is not None and window > len(raw) and len(names) >= MIN_GROUPS:
            raise QuadfddError(f"the slow window slow_s = {fdd.alarm.slow_s:g} s is {window} samples, more than the "
                               f"{len(raw)} of the healthy training data: its trailing mean can never be calibrated; "
                               "give a slow window (--slow-s) shorter than the training flights")
        stages = ["detection"] + (["motor"] if self.unit == "minute" and "motor" in fdd.monitors_ else [])
        held: dict = {stage: [] for stage in stages}
        across_held: dict = {stage: [] for stage in stages}
        fl = None if flights is None else np.asarray(flights)
        across = fl is not None and self.unit == "minute" and len(np.unique(fl)) >= 2
        block_flight = []
        if len(names) >= MIN_GROUPS:
            # on arrays: the held-out group's and the rest's rows, positions within their runs as the
            # frames' would be (a held-out block leaves a gap in its run's rest)
            runs = raw[schema.RUN].to_numpy() if schema.RUN in raw.columns else np.zeros(len(raw))
            block_flight = [fl[groups == g][0] if fl is not None else 0 for g in names]
            for stage in stages:
                x_all = raw[fdd.variables_[stage]].to_numpy(dtype=float)
                for g in names:
                    inside = groups == g
                    held[stage].append(self._held_out(fdd, stage, x_all, runs, inside, ~inside))
                    if across:  # the same block scored by monitors of the other flights only
                        others = ~np.isin(fl, np.unique(fl[inside]))
                        across_held[stage].append(self._held_out(fdd, stage, x_all, runs, inside, others))
        if self.unit == "minute":
            models = {stage: between.model(_logs(held[stage]), _logs(across_held[stage]) if across else None,
                                           block_flight) for stage in stages} if len(names) >= MIN_GROUPS else {}
            # per-motor limits replace the motor stage's one limit (`motor_evidence`): it is not simulated
            per_motor = "motor" in fdd.monitors_ and bool(motor_groups(fdd.variables_["motor"]))
            out = self._per_minute(held, raw, names, minutes, window, persistence, fdd.alarm.slow_s, models,
                                   per_motor)
            out["held_out_across_flights"] = bool(across)
            out["between_flights"] = self._flights_summary(fdd, raw, fl, models)
            self.calibrate_motors(fdd, raw, fl, out)
        else:
            peaks = [persistent_peak(r, persistence) for r in held["detection"]]
            out = calibrate(peaks, float(self.false_alarm_rate), self.unit, minutes)
            if window is not None and out["status"] == "calibrated":
                # a group shorter than the window: its mean over the whole group
                slow_peaks = [float(np.nanmax(trailing_mean(r, min(window, len(r))))) for r in held["detection"]]
                slow = calibrate(slow_peaks, float(self.false_alarm_rate), self.unit, minutes)
                out.update(slow_s=float(fdd.alarm.slow_s), slow_limit=slow["scale"], slow_peaks=slow["peaks"])
        out["n_groups"] = max(out["n_groups"], len(names))
        if out["status"] == "inconclusive" and self.unit == "minute":
            out["reason"] += f" blocks of {self.block_s:g} s (at least {MIN_GROUPS * self.block_s:g} s of steady healthy flight)"
        elif out["status"] == "inconclusive":
            out["reason"] += " healthy runs"
        return out

    @staticmethod
    def _held_out(fdd, stage: str, x_all, runs, inside, others) -> np.ndarray:
        """The rows `inside` scored by a monitor of `stage` fitted on the rows `others`: max(T²/limit, SPE/limit)."""
        h, rest = x_all[inside], x_all[others]
        if stage == "detection" and fdd.centering_ is not None:
            cols = fdd.variables_[stage]
            cen = TrajectoryCentering().fit_array(rest, runs[others], cols)
            h = cen.transform_array(h, positions_in_runs(runs[inside]))
            rest = cen.transform_array(rest, positions_in_runs(runs[others]))
        mon = fdd.new_monitor().fit(rest)
        return monitor_ratio(mon, *mon.statistics(h))

    @staticmethod
    def _flights_summary(fdd, raw, flights, models: dict) -> dict:
        """Each stage's between-flight model, the unusual flights (any stage) and the evidence: the
        variables whose mean moved most."""
        out = {"stages": {s: m.to_dict() for s, m in models.items()}, "unusual": [], "evidence": {}}
        odd = list(dict.fromkeys(f for m in models.values() for f in m.unusual))
        for f in odd:
            cols = list(dict.fromkeys(v for s in models for v in fdd.variables_[s]))
            ev = between.departure_evidence(raw[cols].to_numpy(dtype=float), cols, flights, f)
            why = [s for s, m in models.items() if f in m.unusual]
            out["unusual"].append(int(f))
            out["evidence"][str(int(f))] = {
                "stages": why, "offsets": {s: models[s].offsets[f] for s in why},
                "variables": [{"name": n, "z": z} for n, z in ev]}
        return out

    def _per_minute(self, held: dict, raw, names, minutes, window, persistence: int, slow_s, models=None,
                    per_motor: bool = False) -> dict:
        """Each flight rule's limit at its share of the per-minute budget (`calibration.ar_calibrate`);
        with `per_motor` the motor rule's share goes to each motor's own limit (`calibrate_motors`), and the
        motor stage's statistic is not simulated."""
        dt = sample_period(raw)
        # the motor stage (trim, effectiveness) moves slowly by construction: its rule is a trailing mean
        rules = [("fast", "detection", None)] + ([("slow", "detection", window)] if window is not None else []) + (
            [("motor", "motor", window)] if window is not None and held.get("motor") else [])
        share = float(self.false_alarm_rate) / len(rules)
        out = {"budget": float(self.false_alarm_rate), "unit": "minute", "method": "ar-simulation",
               "n_groups": len(names), "budget_share": share, "rules": {}}
        for i, (rule, stage, win) in enumerate(rules):
            # the slow rule averages each ratio clipped at the fast rule's limit (`RuleLimits.slow_input`)
            clip = out["rules"]["fast"].get("scale") if rule == "slow" else None
            if rule == "motor" and per_motor:
                out["rules"]["motor"] = {"status": "calibrated", "method": "per-motor limits", "scale": None,
                                         "stage": stage}
                continue
            m = (models or {}).get(stage)
            res = ar_calibrate(held[stage], share, dt, persistence, win, minutes, seed=i, clip=clip,
                               between=None if m is None or not len(m.usual()) else (m.usual(), m.floor))
            out["rules"][rule] = {k: v for k, v in res.items() if k not in ("budget", "unit")} | {"stage": stage}
        fast = out["rules"]["fast"]
        out.update(status=fast["status"], reason=fast.get("reason", ""), scale=fast.get("scale"),
                   held_out_minutes=fast["held_out_minutes"], minutes_to_count=3.0 / float(self.false_alarm_rate))
        if fast["status"] == "calibrated" and "slow" in out["rules"]:
            out.update(slow_s=float(slow_s), slow_limit=out["rules"]["slow"]["scale"])
        if fast["status"] == "calibrated" and out["rules"].get("motor", {}).get("scale") is not None:
            out["motor_scale"] = out["rules"]["motor"]["scale"]
        return out

    def calibrate_motors(self, fdd, raw, flights, out: dict) -> None:
        """Each motor's own limit (`motor_evidence.calibrate_motors`) into ``out["motors"]``, at an equal
        part of the motor rule's share of the budget."""
        if out.get("status") != "calibrated" or "motor" not in out.get("rules", {}) or not out.get("slow_s"):
            return
        # the spread of the rule's own windows: blocks as long as its window, whatever `block_s`
        window = float(motor_window(out["slow_s"]))
        groups, _ = Calibrator(unit="minute", block_s=window).groups(raw)
        fl = np.zeros(len(raw)) if flights is None else np.asarray(flights)
        out["motors"] = {str(c): r for c, r in calibrate_motors(
            raw[fdd.variables_["motor"]].to_numpy(dtype=float), fdd.variables_["motor"], groups, fl,
            float(out["budget_share"]), window).items()}


def _logs(series: list) -> list:
    """Each held-out series' logarithm, its non-finite values dropped."""
    out = [np.log(np.maximum(np.asarray(r, dtype=float), 1e-9)) for r in series]
    return [y[np.isfinite(y)] for y in out]


def check_record(cal, false_alarm_rate) -> None:
    """Refuse a loaded calibration `Calibrator.calibrate` could not have left for a budget of
    `false_alarm_rate`: its status, no scale below 1 (the plain limits) or missing when calibrated, windows
    of at most `LONGEST_WINDOW_S` and each motor's spreads a share of thrust (one sentence each)."""
    if not (isinstance(cal, dict) and all_finite(cal)):
        raise QuadfddError("its false-alarm calibration holds a value that is not a finite number")
    status = cal.get("status")
    if status not in ("off", "calibrated", "inconclusive"):
        raise QuadfddError(f"its false-alarm calibration's status is {status!r}")
    if (status == "off") != (false_alarm_rate is None):
        raise QuadfddError(f"its false-alarm calibration is {status!r} for a budget of {false_alarm_rate!r}")
    for key in ("scale", "slow_limit", "motor_scale"):
        value = cal.get(key)
        if value is not None and not Interval(0, None, closed="neither").accepts(value):
            raise QuadfddError(f"its false-alarm calibration {key} is {value!r}, not a positive number")
        if key != "slow_limit" and value is not None and value < 1:
            raise QuadfddError(f"its false-alarm calibration {key} is {value!r}: no calibrated scale is below 1 "
                               "(the plain limits)")
    if status == "calibrated" and cal.get("scale") is None:
        raise QuadfddError("its false-alarm calibration says calibrated but holds no scale")
    windows = [("slow_s", cal.get("slow_s"))]
    for motor, record in (cal.get("motors") or {}).items():
        if not isinstance(record, dict):
            raise QuadfddError(f"its motor {motor} calibration is not a record")
        windows.append((f"motor {motor} window_s", record.get("window_s")))
        for key in ("within_sd", "between_sd"):  # spreads of a share of thrust (squared where they are used)
            value = record.get(key)
            if not Interval(0, 1).accepts(value):
                raise QuadfddError(f"its motor {motor} calibration {key} is {value!r}, not a spread of a share of "
                                   "thrust (0..1)")
        # the motor's loss is a share of thrust, never below 0, and its limit lies over its healthy mean
        mean, limit = record.get("mean"), record.get("limit")
        if not (Interval(0, 1).accepts(mean) and Interval(0, None).accepts(limit) and limit >= mean):
            raise QuadfddError(f"its motor {motor} calibration has the mean {mean!r} and the limit {limit!r}: a share "
                               "of thrust lost (0..1) and a limit over it")
    for name, value in windows:
        if value is not None and not Interval(0, LONGEST_WINDOW_S, closed="right").accepts(value):
            raise QuadfddError(f"its false-alarm calibration {name} is {value!r}, not a window of at most "
                               f"{LONGEST_WINDOW_S:g} s")
