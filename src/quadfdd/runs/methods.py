"""The methods `quadfdd evaluate` compares: the pipeline's variants (each a few part parameters set on
`DoubleGranularityFDD`) and the two baselines."""

from __future__ import annotations

#: method name -> (kind, options); pipeline options are `DoubleGranularityFDD` part parameters (`set_params`)
METHODS = {
    "paper": ("pipeline", {"variables__fine": "paper", "namer__contribution": "paper", "variables__secondary": "hybrid",
                           "namer__fine_rule": "auto"}),
    "paper-physics": ("pipeline", {"variables__fine": "paper", "namer__contribution": "paper",
                                   "variables__secondary": "physics", "namer__fine_rule": "auto"}),
    "residual": ("pipeline", {"variables__fine": "residual", "namer__contribution": "paper"}),
    "residual-rbc": ("pipeline", {"variables__fine": "residual", "namer__contribution": "rbc"}),
    "paper-rbc": ("pipeline", {"variables__fine": "paper", "namer__contribution": "rbc", "variables__secondary": "hybrid",
                               "namer__fine_rule": "auto"}),
    "residual-settled": ("pipeline", {"variables__fine": "residual", "namer__contribution": "paper",
                                      "window__settle": 1.0}),
    "effectiveness": ("pipeline", {"variables__fine": "effectiveness", "namer__contribution": "paper",
                                   "namer__statistic_rule": "isolating"}),
    "single-pca": ("single-pca", {}),
    "prior-residual": ("prior-residual", {}),
    # the pipeline's other modes, measured on demand (`--methods`, `benchmarks/modes.py`), not by default
    "residual-complete": ("pipeline", {"variables__fine": "residual", "namer__contribution": "complete"}),
    "residual-paper-limits": ("pipeline", {"variables__fine": "residual", "monitor__t2_limit": "f-paper",
                                           "monitor__spe_limit": "jackson-mudholkar"}),
    "residual-global": ("pipeline", {"variables__fine": "residual", "centering": "global"}),
}
#: the modes `benchmarks/modes.py` measures beside `residual`; every other method is evaluated by default
MODES = ("residual-complete", "residual-paper-limits", "residual-global")
DEFAULT_METHODS = tuple(m for m in METHODS if m not in MODES)
METHOD_NOTES = {
    "paper": "double granularity, paper fine set (commanded voltages; rotor gyroscopic torques, momenta), Eq. 12/13 "
             "contributions, fine stages named from their run means where per sample they cannot be, secondary "
             "variables of the hybrid model fitted on the training runs (the paper's system)",
    "paper-physics": "as 'paper', secondary variables from the physics formulas with the vehicle constants",
    "residual": "double granularity, residual fine set (drive and rotor-speed residuals), Eq. 12/13 contributions",
    "residual-rbc": "double granularity, residual fine set, reconstruction-based contributions",
    "paper-rbc": "double granularity, paper fine set, hybrid-model secondary variables, reconstruction-based contributions",
    "residual-settled": "as 'residual', first 1.0 s of every run skipped (settled window)",
    "effectiveness": "double granularity, effectiveness fine set (rates and commands only, no Vc or Omega), "
                     "Eq. 12/13 contributions, T² where one residual direction is left; names a component, cannot "
                     "tell a rotor from a motor",
    "single-pca": "one PCA on the 7 primary variables and the torques, top contribution names the verdict",
    "prior-residual": "threshold on measured angular acceleration minus the prior model's B·V; channel only",
    "residual-complete": "as 'residual', complete-decomposition contributions",
    "residual-paper-limits": "as 'residual', the paper's limits (T² A(n-1)/(n-A)·F, Jackson-Mudholkar SPE) before "
                             "the budget's calibration",
    "residual-global": "as 'residual', one global mean per variable instead of the healthy trajectory",
}


def make_method(name: str, decimate: int, false_alarm_rate=0.01):
    """The unfitted method `name`, keeping every `decimate`-th sample, at the run-level budget."""
    from quadfdd.fdd.budget.calibrator import Calibrator
    from quadfdd.fdd.run_window import RunWindow
    from quadfdd.runs.baselines import PriorResidualDetector, SingleLevelPCA
    from quadfdd.runs.pipeline import DoubleGranularityFDD

    kind, opts = METHODS[name]
    if kind == "pipeline":
        return DoubleGranularityFDD(window=RunWindow(decimate=decimate),
                                    calibrator=Calibrator(false_alarm_rate)).set_params(**opts)
    if kind == "single-pca":
        return SingleLevelPCA(decimate=decimate)
    return PriorResidualDetector(decimate=decimate)
