"""The verdict's names: the channel from the coarse stage, the component type and the components
from the fine stages.

`Namer` is a part of `DoubleGranularityFDD`: its parameters say how contributions are computed and
which statistic they explain, over how long a stretch after the first alarm, and how much of the fine
statistic the named components must explain (`quadfdd.fdd.isolation.name_components`).

Where a fine stage's per-sample residual space cannot rank its components (`isolation.degenerate`:
fewer residual directions than components, or residual loadings within 10 % of each other), its run
means can (`quadfdd.fdd.run_level`): ``fine_rule="run-shift"`` ranks the components by the signed
shift of their run means in the direction a lost effectiveness moves them (`variables.LOSS_SIGN`),
``"run-t2"`` by their Eq. 12 contributions to the run-level T²; the type is the run-alarmed stage whose
top component scores highest, and the named components are those scoring at least `run_share` of the
top one (ties and several components alike). ``"auto"`` uses the run rule where every fine stage is
degenerate and the per-sample rule elsewhere. `benchmarks/naming_rules.py` compares the rules.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.estimator import LONGEST_WINDOW_S, Interval, Options, ParamsMixin
from quadfdd.data.dataset import sample_period
from quadfdd.fdd.isolation import degenerate, name_components
from quadfdd.fdd.result import Diagnosis
from quadfdd.fdd.variables import CHANNEL_OF_ANGLE, TYPE_LABELS, channel_of, component_of, loss_sign, type_of

CONTRIBUTION_METHODS = ("paper", "complete", "rbc")
STATISTIC_RULES = ("larger", "isolating")
FINE_RULES = ("sample", "run-shift", "run-t2", "auto")
#: what ``fine_rule="auto"`` uses on a degenerate stage (`benchmarks/naming_rules.py` chose it by
#: leave-one-seed-out cross-validation over the rules and shares)
AUTO_RUN_RULE = "run-shift"
#: contributions this close (relative) are a tie: no component is named from them
CONTRIBUTION_TIE = 1e-9


class Namer(ParamsMixin):
    """Names the channel and the components of an alarmed run.

    Parameters
    ----------
    contribution : {"paper", "rbc", "complete"}
        Contribution method for the plots and the ranking: the paper's Eq. 12/13 (the default: against
        the physical channel truth it isolates the channel more often than reconstruction-based
        contributions, with the same component accuracy; the README's evaluation tables), the
        reconstruction-based contributions, or the complete decomposition.
    statistic_rule : {"larger", "isolating"}
        Which statistic's contributions explain a stage (see `quadfdd.fdd.stages.score_stage`);
        ``"larger"`` is the procedure of the paper and of `quadfdd reproduce`.
    explain_s : float or None
        Contributions explain at most this many seconds from a stage's first alarm (None: to the end
        of the run): the verdict is made on the fault's first effect (flight logs: 0.05 s).
    name_share : float or None
        The fine level names the smallest ranked set of components whose reconstruction brings the
        stage back in control or, with `name_share`, removes that share of its median statistic
        (`isolation.name_components`; flight logs: 0.95).
    fine_rule : {"sample", "run-shift", "run-t2", "auto"}
        How the fine level is explained (module docstring): per sample (the default, the procedure
        above), by the run means' signed shifts or Eq. 12 contributions, or ``"auto"``. A pipeline
        without run-level limits (fewer training runs than directions) explains per sample.
    run_share : float
        The run rules name every component scoring at least this share of the top one.
    """

    _parameter_constraints = {"contribution": [Options(*CONTRIBUTION_METHODS)],
                              "statistic_rule": [Options(*STATISTIC_RULES)],
                              "explain_s": [None, Interval(0, LONGEST_WINDOW_S, closed="right")],
                              "name_share": [None, Interval(0, 1, closed="neither")],
                              "fine_rule": [Options(*FINE_RULES)], "run_share": [Interval(0, 1, closed="right")]}

    def __init__(self, contribution="paper", statistic_rule="larger", explain_s=None, name_share=None,
                 fine_rule="sample", run_share=0.2):
        self.contribution = contribution
        self.statistic_rule = statistic_rule
        self.explain_s = explain_s
        self.name_share = name_share
        self.fine_rule = fine_rule
        self.run_share = run_share

    def window(self, run: pd.DataFrame) -> int | None:
        """`explain_s` in samples of `run` (None: to the end of the run)."""
        if self.explain_s is None or len(run) < 2:
            return None
        dt = sample_period(run)
        return max(1, int(round(self.explain_s / dt))) if dt else None

    @staticmethod
    def angles_direct(fdd) -> bool:
        """Whether `coarse` reads the run's angles as they are (the coarse monitor has them), so a caller may
        pass them as an array (`coarse`'s `angles`) instead of a frame."""
        mon = fdd.monitors_.get("coarse")
        return mon is not None and set(schema.ANGLES) <= set(mon.feature_names_in_)

    def coarse(self, fdd, diag: Diagnosis, run: pd.DataFrame | None, angles=None) -> None:
        """The channel: the coarse stage's contributions per variable type, and the angle offsets. `angles`:
        the run's `schema.ANGLES` as an (n, 3) float array instead of the frame `run` (where `angles_direct`)."""
        # offsets against the global healthy mean and spread (the coarse monitor's when it has the angles)
        if self.angles_direct(fdd):
            mon = fdd.monitors_["coarse"]
        else:
            mon, run, angles = fdd.monitors_["detection"], fdd.detection_features(run), None
        names = list(mon.feature_names_in_)
        cols = [names.index(a) for a in schema.ANGLES]
        mean = (run[schema.ANGLES].iloc[diag.first_alarm:].mean().to_numpy() if angles is None
                else _nan_mean(np.asarray(angles, dtype=float)[diag.first_alarm:]))
        z = (mean - mon.mean_[cols]) / mon.scale_[cols]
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

    def fine(self, fdd, diag: Diagnosis, run: pd.DataFrame, arrays: dict, window: int | None = None) -> None:
        """Component type and named components (`window`: samples explained from the stage's first alarm;
        default `explain_s`)."""
        fine = {k: diag.stages[k] for k in ("motor", "rotor") if k in diag.stages}
        rule = self.rule_for(fdd, fine)
        diag.naming = rule if fine else ""
        if rule != "sample":
            return self.fine_by_run(fdd, diag, fine, rule)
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
        mon = fdd.monitors_[chosen]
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
        window = self.window(run) if window is None else window
        if window is not None:
            sel = sel[sel < stage.first_alarm + window]
        z = (arrays[chosen][sel] - mon.mean_) / mon.scale_
        named, explained, trace = name_components(mon, z, ranking, comp_vars, share=self.name_share)
        names = fdd.params_.airframe.motor_names
        diag.components = named
        diag.component_names = [f"{names[c - 1]} {chosen} ({c})" for c in named]
        diag.explained = explained
        diag.evidence.append(
            f"fine: contributions rank {', '.join(str(c) for c in ranking)}; reconstructing "
            f"{', '.join(str(c) for c in named)} brings the median statistic from {trace[0]:.3g} to {trace[-1]:.3g} x limit"
            + ("" if explained else " (not back in control: the named set is the best found)"))

    def rule_for(self, fdd, fine: dict) -> str:
        """The rule that explains these fine stages: `fine_rule`, ``"auto"`` resolved (module docstring)."""
        if self.fine_rule == "sample" or not fine or any(s.run_t2 is None for s in fine.values()):
            return "sample"
        if self.fine_rule != "auto":
            return self.fine_rule
        return AUTO_RUN_RULE if all(degenerate(fdd.monitors_[k], s.variables, component_of)
                                    for k, s in fine.items()) else "sample"

    @staticmethod
    def run_scores(stage, rule: str) -> dict:
        """Each component's score in one stage under a run rule: its variables' mean loss-signed shift
        (``"run-shift"``; variables without a `LOSS_SIGN` are left out) or their summed Eq. 12
        contributions to the run-level T², over its limit (``"run-t2"``)."""
        parts: dict = {}
        for var in stage.variables:
            c, sign = component_of(var), loss_sign(var)
            if c is None:
                continue
            if rule == "run-shift":
                if sign is not None:
                    parts.setdefault(c, []).append(sign * stage.run_shift[var])
            else:
                parts.setdefault(c, []).append(stage.run_contributions[var] / stage.run_t2_limit)
        return {c: float(np.mean(v)) if rule == "run-shift" else float(np.sum(v)) for c, v in parts.items()}

    def fine_by_run(self, fdd, diag: Diagnosis, fine: dict, rule: str) -> None:
        """Component type and components from the fine stages' run means (`rule`: run-shift or run-t2)."""
        out = [k for k, s in fine.items() if s.run_alarmed]
        summary = "; ".join(f"{k} {s.run_t2:.3g} (limit {s.run_t2_limit:.3g})" for k, s in fine.items())
        if not out:
            diag.component_type = "none"
            diag.evidence.append(f"fine (run means): neither stage's run-level T² exceeds its limit ({summary}): no "
                                 "actuator fault (a sensor or a disturbance, or too small to isolate)")
            return
        scores = {k: self.run_scores(fine[k], rule) for k in out}
        chosen = max(out, key=lambda k: max(scores[k].values(), default=-np.inf))
        diag.component_type = chosen
        score = scores[chosen]
        what = ("signed run-mean shift in the direction of a lost effectiveness (healthy run-to-run std)"
                if rule == "run-shift" else "Eq. 12 contribution to the run-level T² (x its limit)")
        diag.evidence.append(f"fine (run means, {rule}): run-level T² {summary}; the {chosen} stage's top component "
                             f"scores highest ({max(score.values(), default=float('nan')):.3g})")
        ranking = sorted(score, key=score.get, reverse=True)
        if not ranking or score[ranking[0]] <= 0:
            diag.evidence.append(f"fine: no {chosen} component moved in the direction of a lost effectiveness: none "
                                 "is named")
            return
        top = score[ranking[0]]
        named = [c for c in ranking if score[c] >= self.run_share * top]
        names = fdd.params_.airframe.motor_names
        diag.components = named
        diag.component_names = [f"{names[c - 1]} {chosen} ({c})" for c in named]
        diag.explained = True
        diag.evidence.append(f"fine: {what}: " + ", ".join(f"{c} {score[c]:+.3g}" for c in ranking)
                             + f"; named: those scoring at least {self.run_share:g} of the top "
                             f"({', '.join(map(str, named))})")


def _nan_mean(x: np.ndarray) -> np.ndarray:
    """Each column's mean over its non-NaN rows, as `DataFrame.mean` computes it (without bottleneck: NaN
    filled with 0, the column summed, over the count), to the bit."""
    out = np.empty(x.shape[1])
    for j in range(x.shape[1]):
        col = np.ascontiguousarray(x[:, j])
        nan = np.isnan(col)
        count = col.size - int(nan.sum())
        out[j] = np.where(nan, 0.0, col).sum() / count if count else np.nan
    return out
