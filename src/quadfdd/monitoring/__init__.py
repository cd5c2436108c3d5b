"""PCA monitoring: T² and SPE statistics, control limits, contributions (paper Eq. 7–13).

Names are loaded on first use, so that importing the command line stays fast.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

_EXPORTS = {
    "PCAMonitor": "pca",
    "t2_limit_f": "limits",
    "t2_limit_f_paper": "limits",
    "t2_limit_chi2": "limits",
    "spe_limit_jackson_mudholkar": "limits",
    "spe_limit_box": "limits",
    "empirical_limit": "limits",
    "n_components_cpv": "components",
    "n_components_parallel_analysis": "components",
    "parallel_analysis_eigenvalues": "components",
    "group_contributions": "contributions",
    "TEPEvaluation": "tep_benchmark",
    "evaluate_tep": "tep_benchmark",
}

__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # pragma: no cover - for static analysers only
    from quadfdd.monitoring.components import (
        n_components_cpv,
        n_components_parallel_analysis,
        parallel_analysis_eigenvalues,
    )
    from quadfdd.monitoring.contributions import group_contributions
    from quadfdd.monitoring.limits import (
        empirical_limit,
        spe_limit_box,
        spe_limit_jackson_mudholkar,
        t2_limit_chi2,
        t2_limit_f,
        t2_limit_f_paper,
    )
    from quadfdd.monitoring.pca import PCAMonitor
    from quadfdd.monitoring.tep_benchmark import TEPEvaluation, evaluate_tep


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
