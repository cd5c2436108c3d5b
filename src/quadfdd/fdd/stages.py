"""The pipeline's stages with their variables: which secondary variables are computed, which of them
each stage monitors, and one stage scored over one run.

`StageVariables` is a part of `DoubleGranularityFDD`: its parameters say where the secondary
variables come from and which fine-level set is used; `choose` picks each stage's variables from what
the training data give (a stage the data cannot support is absent, with the reason), and
`rate_check` keeps the rotor-speed residual off data logged too slowly for it.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Options, ParamsMixin
from quadfdd.fdd.result import StageResult
from quadfdd.fdd.rules import first_persistent
from quadfdd.fdd.variables import FINE_SETS, present, stage_variables
from quadfdd.monitoring.limits import limit_ratios

STAGES = ("detection", "coarse", "motor", "rotor")
FINE_STAGES = ("motor", "rotor")
SECONDARY = ("physics", "hybrid")
#: which secondary variables' missing reasons explain an absent fine stage
STAGE_REASONS = {"motor": ("r_drive", "r_eff"), "rotor": ("tau_r", "r_omega", "h")}
#: the rotor-speed residual follows the motor lag (tau ~ 0.05 s): below this data rate it aliases
MIN_RESIDUAL_RATE_HZ = 200.0


class StageVariables(ParamsMixin):
    """Where the secondary variables come from and which variables each stage monitors.

    Parameters
    ----------
    fine : {"auto", "residual", "paper", "effectiveness"}
        Fine-level variable set: the per-actuator residuals (drive residual; rotor-speed residual);
        the paper's (motor voltages; rotor gyroscopic torques and per-rotor momenta); or the
        effectiveness residuals of `quadfdd.model.effectiveness` (body rates and motor commands only;
        a motor stage, no rotor stage). The numbers of each on every fault class are in the README
        (`quadfdd evaluate`). ``"auto"`` (the default, as ``quadfdd fit --fine``'s) chooses per fine
        stage: the residuals where the training data give them (commanded voltages ``Vc*`` for the
        drive residual, measured rotor speeds at >= 200 Hz for the rotor-speed residual: on simulated
        data at the control rate both, the model ``"residual"`` gives), else the effectiveness
        residuals (motor stage), else the paper's variables; the pipeline's `fine_used_` records the
        choice and `skipped_` why a stage is absent (flight logs have no ``Vc*``, and often no
        measured rotor speed). A named set is used alone: a stage it cannot build on the data is
        absent with the reason, and data on which it builds no fine stage at all are refused.
    secondary : {"physics", "hybrid"}
        ``"physics"`` (default): the plant's torque formulas with the vehicle constants
        (`SecondaryVariables`). ``"hybrid"``: the paper's hybrid model, fitted on the healthy training
        runs (`HybridSecondaryVariables`: the prior model's aerodynamic torques, the gyroscopic torques
        of the term models Table 3's selection chose); it needs the simulator's ``*_true`` columns or
        measured rotor speeds in the training data.
    causal : bool
        Secondary variables computed causally (`SecondaryVariables.causal`): what a flight scorer fed
        one sample at a time needs (`quadfdd.flight.scoring.scorer`). The rotor stage is then not fitted: its
        variables need the rotor speeds' history, which the causal stream does not carry
        (`SecondaryStream`), and a stage fitted but never scored would only look monitored.
    """

    _parameter_constraints = {"fine": [Options(*FINE_SETS, "auto")], "secondary": [Options(*SECONDARY)],
                              "causal": [bool]}

    def __init__(self, fine="auto", secondary="physics", causal=False):
        self.fine = fine
        self.secondary = secondary
        self.causal = causal

    def secondary_part(self, params, residuals=None):
        """The unfitted secondary variables (`residuals=()`: the physics variables alone)."""
        from quadfdd.model.secondary import SecondaryVariables

        if self.secondary == "hybrid":
            from quadfdd.model.hybrid_secondary import HybridSecondaryVariables

            return HybridSecondaryVariables(params)
        if residuals is not None:
            return SecondaryVariables(params, residuals=residuals, causal=self.causal)
        return SecondaryVariables(params, causal=self.causal)

    def fit_secondary(self, params, healthy):
        """The secondary variables fitted on `healthy`; ``"auto"`` falls back to the paper's rotor
        variables (the physics variables alone, no learned residual) when the motor model cannot be fitted."""
        try:
            return self.secondary_part(params).fit(healthy)
        except QuadfddError:
            if self.fine != "auto" or self.secondary == "hybrid":
                raise
            return self.secondary_part(params, residuals=()).fit(healthy)

    def rate_check(self, columns, rate_hz: float, simulated: bool) -> list[str]:
        """Notes on data logged too slowly for the rotor-speed residual, or its refusal.

        The residual follows the motor lag and aliases below `MIN_RESIDUAL_RATE_HZ`. With
        ``fine="residual"`` such data (measured rotor speeds) are refused with advice that fits their
        source (simulate faster; a log cannot be); with ``"auto"`` the rotor stage takes the next set
        the data give (the paper's rotor torques and momenta, which do not alias) and a note says why.
        """
        if not (self.aliases(columns, rate_hz) and self.fine in ("residual", "auto")):
            return []
        why = (f"the data are logged at {rate_hz:.0f} Hz: the rotor-speed residual follows the motor lag and "
               f"aliases below {MIN_RESIDUAL_RATE_HZ:.0f} Hz")
        if self.fine == "residual":
            advice = ("simulate with --log-rate 500 (the default) and decimate after the residuals, or use the "
                      "fine set 'auto' (--fine auto)" if simulated else
                      "a log cannot be resampled faster: use the fine set 'auto' (--fine auto: the effectiveness "
                      "residuals) or 'effectiveness'")
            raise QuadfddError(f"{why}; {advice}")
        return [f"{why}, so the rotor stage does not use it"]

    @staticmethod
    def aliases(columns, rate_hz: float) -> bool:
        """Whether measured rotor speeds are logged too slowly for the rotor-speed residual."""
        measured = any(str(c).startswith("Omega") and not str(c).endswith("_true") for c in columns)
        return measured and math.isfinite(rate_hz) and rate_hz < MIN_RESIDUAL_RATE_HZ

    def choose(self, n_motors: int, columns, missing_reasons, aliased: bool = False) -> tuple[dict, dict, dict]:
        """(variables, skipped, fine_used) of every stage from the feature `columns` the data give;
        `missing_reasons()` says why secondary variables are absent; `aliased`: the rotor-speed residual
        aliases at the data's rate (`aliases`), so ``"auto"`` does not choose it."""
        sets = ("residual", "effectiveness", "paper") if self.fine == "auto" else (self.fine,)
        options = [stage_variables(n_motors, f) for f in sets]
        if aliased and self.fine == "auto":
            options[0] = {**options[0], "rotor": []}
        variables, skipped, fine_used = {}, {}, {}
        for stage in STAGES:
            tried, have = [], []
            for fine_set, candidates in zip(sets, options):
                if not candidates[stage]:
                    continue  # this set has no such stage (effectiveness: no rotor stage)
                have = present(candidates[stage], columns)
                if len(have) >= 2:
                    break
                tried.append(f"at least 2 of {', '.join(candidates[stage])}")
            else:
                if not tried:  # no set asked for has this stage (effectiveness: no rotor stage)
                    skipped[stage] = f"is not part of the {' or '.join(sets)} variable set"
                    continue
                mine = STAGE_REASONS.get(stage)
                why = "; ".join(f"{k} {v}" for k, v in missing_reasons().items()
                                if mine is None or k.startswith(mine))
                skipped[stage] = (f"needs {' or '.join(dict.fromkeys(tried))}; the data give "
                                  f"{', '.join(have) or 'none'}" + (f" ({why})" if why else ""))
                continue
            if stage == "rotor" and self.causal:
                skipped[stage] = (f"is not scored causally: its variables ({', '.join(have)}) need the rotor speeds' "
                                  "history, which the causal flight scorer does not stream")
                continue
            if stage in FINE_STAGES:
                fine_used[stage] = fine_set
            variables[stage] = have
        return variables, skipped, fine_used


def score_stage(mon, x, start: int | None, persistence: int, contribution: str,
                explain=None, statistic_rule: str = "larger", explain_window: int | None = None,
                names: list | None = None, limits: tuple | None = None) -> StageResult:
    """Statistics, run-level alarm and mean contributions of one fitted monitor over one run.

    The alarm is the persistence rule's first episode (`rules.first_persistent`: `persistence`
    consecutive samples over a limit) at or after `start`, against `limits` (T², SPE; default the
    monitor's α-limits; the detection stage passes the calibrated ones, `RuleLimits`); the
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
    t2_limit, spe_limit = (float(mon.t2_limit_), float(mon.spe_limit_)) if limits is None else limits
    mask = (t2 > t2_limit) | (spe > spe_limit)
    from_ = 0 if start is None else start
    first = first_persistent(mask[from_:], persistence)
    first = None if first is None else first + from_
    t2r, sper = limit_ratios(t2, spe, t2_limit, spe_limit)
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
        contrib = mon.mean_abs_contributions(x[sel], statistic=statistic, method=contribution)
    return StageResult(variables=names, t2=t2.tolist(), spe=spe.tolist(),
                       t2_limit=float(t2_limit), spe_limit=float(spe_limit),
                       alarmed=first is not None, first_alarm=first, strength=strength,
                       statistic=statistic, contributions=contrib)
