"""Whether the data show the motor lag: a held-out test of the aerodynamic-lag terms on the training runs.

The lag terms (`quadfdd.model.hybrid.terms.lag_terms`, not in the paper) model what the prior's
"thrust proportional to voltage" misses when the rotors lag the voltages. Whether they belong in a
hybrid model is a question for the data, not a flag: the training runs are split into two folds
(alternate runs), every term is fitted with its selected method on one fold, and on the other fold
each channel's one-step torque error (against the targets: the prior plus every term, the lag term
included) is compared without and with that channel's lag term. A lag term is kept when it lowers
its channel's held-out error by at least `LAG_MIN_GAIN` in both folds.

On the simulated stand (τ_m = 0.05 s) the held-out reduction is ~99 % on every channel; on a stand
whose motors follow their voltages within a sample (τ_m = 0.1 ms) it is ~0: the rule is far from both,
so its value (a reduction of one tenth, the smallest worth a term) is not critical.
"""

from __future__ import annotations

import numpy as np

from quadfdd.model.hybrid.term_fit import fit_linearizer, run_positions, term_series

#: the smallest held-out reduction of a channel's one-step error, in every fold, that keeps its lag term
LAG_MIN_GAIN = 0.1


def lag_gains(frame, terms, targets, make, source) -> dict[str, list[float]]:
    """Per lag term among `terms`: the held-out relative reduction of its channel's one-step torque
    error, one value per fold (empty when `frame` has fewer than two runs).

    Parameters
    ----------
    frame : DataFrame
        The training runs.
    terms : sequence of Term
        Every term of the model, the lag terms among them.
    targets : dict of str to ndarray
        Each term's target on every row of `frame`.
    make : callable ``Term -> Linearizer``
        An unfitted linearizer of the term's selected method.
    source : {"true state", "measurements"}
        Where the targets come from (`quadfdd.model.hybrid.term_fit.fit_linearizer`).
    """
    lag = [t for t in terms if t.effect == "aerodynamic lag"]
    pos = run_positions(frame)
    if len(pos) < 2 or not lag:
        return {t.name: [] for t in lag}
    folds = [np.sort(np.concatenate(pos[k::2])) for k in (0, 1)]
    gains: dict = {t.name: [] for t in lag}
    for fit_rows, test_rows in ((folds[0], folds[1]), (folds[1], folds[0])):
        train, test = frame.iloc[fit_rows], frame.iloc[test_rows]
        miss = {}
        for t in terms:
            lin = fit_linearizer(make(t), train, t, targets[t.name][fit_rows], source)
            miss[t.name] = term_series(lin, test, test[list(t.regressors)].to_numpy()) - targets[t.name][test_rows]
        for t in lag:
            # without the lag term its channel misses the lag target; with it, the term's own error
            others = sum(miss[o.name] for o in terms if o.channel == t.channel and o.effect != "aerodynamic lag")
            without = others - targets[t.name][test_rows]
            with_lag = others + miss[t.name]
            gains[t.name].append(1.0 - _rms(with_lag) / max(_rms(without), np.finfo(float).tiny))
    return gains


def keeps(gains: list[float]) -> bool:
    """The rule: a lag term stays when it lowers its channel's held-out error by `LAG_MIN_GAIN` in every fold."""
    return bool(gains) and min(gains) >= LAG_MIN_GAIN


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


def untestable_lag(mode, sweep, terms, methods) -> tuple:
    """(terms, report): ``"auto"`` leaves out the lag terms it cannot measure (sweep=None, no method named)."""
    untested = [t for t in terms if t.effect == "aerodynamic lag" and t.name not in methods]
    if mode != "auto" or sweep is not None or not untested:
        return terms, {}
    reason = "not tested: sweep=None skips the measure and no method was named for it"
    return (tuple(t for t in terms if t not in untested),
            {t.name: {"gains": [], "kept": False, "reason": reason} for t in untested})


def lag_decision(mode, frame, terms, targets, make, source, report) -> tuple:
    """(terms kept, report per lag term): with ``mode="auto"``, each lag term by the held-out test
    (`lag_gains`, `keeps`); with True, every one."""
    lag = [t for t in terms if t.effect == "aerodynamic lag"]
    if mode is True:
        return terms, {t.name: {"gains": [], "kept": True, "reason": "forced by lag_terms=True"} for t in lag}
    if not lag:
        return terms, report
    gains = lag_gains(frame, terms, targets, make, source)
    report = dict(report)
    for t in lag:
        g = gains[t.name]
        kept = keeps(g)
        report[t.name] = {"gains": g, "kept": kept, "reason": (
            "fewer than two training runs: no held-out test" if not g else
            f"held-out one-step error of the {t.channel} channel {'lowered' if kept else 'not lowered'} by "
            f">= {LAG_MIN_GAIN:g} in every fold (reductions {', '.join(f'{x:.3f}' for x in g)})")}
    return tuple(t for t in terms if t not in lag or report[t.name]["kept"]), report
