"""The parts `DoubleGranularityFDD` is composed of, by constructor parameter, and their saved form."""

from __future__ import annotations

from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.budget.calibrator import Calibrator
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import StageVariables
from quadfdd.monitoring.pca import PCAMonitor

#: the parts, by constructor parameter
PARTS = {"monitor": PCAMonitor, "variables": StageVariables, "window": RunWindow, "alarm": AlarmRule,
         "calibrator": Calibrator, "namer": Namer}


def options_of(fdd) -> dict:
    """The parameters as saved: the centering, and each part's own parameters."""
    return {"centering": fdd.centering, **{name: getattr(fdd, name).get_params(deep=False) for name in PARTS}}


def parts_from_options(options: dict) -> dict:
    """The constructor's keyword arguments from saved options (`options_of`); anything else is refused."""
    if not isinstance(options, dict):
        raise ValueError("the options are not a mapping")
    unknown = sorted(set(options) - {"centering", *PARTS})
    if unknown:
        raise ValueError(f"unknown option(s) {unknown}")
    out = {"centering": options["centering"]}
    for name, part in PARTS.items():
        if not isinstance(options[name], dict):
            raise ValueError(f"the {name} options are not a mapping")
        out[name] = part(**options[name])
    return out
