"""The parts `DoubleGranularityFDD` is composed of, by constructor parameter, and their saved form."""

from __future__ import annotations

from quadfdd.diagnosis.alarm import AlarmRule
from quadfdd.diagnosis.calibrator import Calibrator
from quadfdd.diagnosis.namer import Namer
from quadfdd.diagnosis.run_window import RunWindow
from quadfdd.diagnosis.stages import StageVariables
from quadfdd.monitoring.pca import PCAMonitor

#: the parts, by constructor parameter
PARTS = {"monitor": PCAMonitor, "variables": StageVariables, "window": RunWindow, "alarm": AlarmRule,
         "calibrator": Calibrator, "namer": Namer}


def options_of(fdd) -> dict:
    """The parameters as saved: the centering, and each part's own parameters."""
    return {"centering": fdd.centering, **{name: getattr(fdd, name).get_params(deep=False) for name in PARTS}}


def parts_from_options(options: dict) -> dict:
    """The constructor's keyword arguments from saved options: each part's parameters, or the flat
    options of models saved before the pipeline had parts (0.3)."""
    if not isinstance(options, dict):
        raise ValueError("the options are not a mapping")
    if "namer" in options:
        unknown = sorted(set(options) - {"centering", *PARTS})
        if unknown:
            raise ValueError(f"unknown option(s) {unknown}")
        out = {"centering": options["centering"]}
        for name, part in PARTS.items():
            if not isinstance(options[name], dict):
                raise ValueError(f"the {name} options are not a mapping")
            out[name] = part(**options[name])
        return out
    # older models: no centering or budget (before 0.2), physics secondary variables (no `secondary` option)
    flat = {"centering": "global", "false_alarm_rate": None, "secondary": "physics", **options}
    known = {"n_components", "alpha", "t2_limit", "spe_limit", "fine", "contribution", "settle", "persistence",
             "decimate", "min_samples", "statistic_rule", "centering", "false_alarm_rate", "false_alarm_unit",
             "block_s", "explain_s", "name_share", "slow_s", "secondary", "causal"}
    unknown = sorted(set(flat) - known)
    if unknown:
        raise ValueError(f"unknown option(s) {unknown}")
    get = flat.get
    return {"centering": flat["centering"],
            "monitor": PCAMonitor(n_components=get("n_components", 0.90), alpha=get("alpha", 0.99),
                                  t2_limit=get("t2_limit", "empirical"), spe_limit=get("spe_limit", "empirical")),
            "variables": StageVariables(fine=get("fine", "residual"), secondary=flat["secondary"],
                                        causal=get("causal", False)),
            "window": RunWindow(settle=get("settle", 0.0), decimate=get("decimate", 1),
                                min_samples=get("min_samples", 10)),
            "alarm": AlarmRule(persistence=get("persistence", 3), slow_s=get("slow_s")),
            "calibrator": Calibrator(false_alarm_rate=flat["false_alarm_rate"], unit=get("false_alarm_unit", "run"),
                                     block_s=get("block_s", 10.0)),
            "namer": Namer(contribution=get("contribution", "paper"), statistic_rule=get("statistic_rule", "larger"),
                           explain_s=get("explain_s"), name_share=get("name_share"))}
