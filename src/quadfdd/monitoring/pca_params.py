"""The parameters of `PCAMonitor` and their allowed values, checked by `fit` and when a monitor is loaded."""

from __future__ import annotations

import numbers

from quadfdd.errors import QuadfddError
from quadfdd.monitoring.limits import SPE_LIMITS, T2_LIMITS


def _whole(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _fraction(value) -> bool:
    """A real number strictly between 0 and 1 (not an integer, not a bool)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, numbers.Integral)) and 0 < value < 1


def check_params(params: dict) -> None:
    """Refuse a `PCAMonitor` parameter outside its allowed values (one clear message each)."""
    k, alpha, q, n_iter = params["n_components"], params["alpha"], params["pa_quantile"], params["pa_iter"]
    if not ((_whole(k) and k >= 1) or _fraction(k) or k == "pa"):
        raise QuadfddError(f"n_components must be an int >= 1, a variance fraction in (0, 1) "
                           f"or 'pa' (parallel analysis); got {k!r}")
    if not (isinstance(alpha, numbers.Real) and 0 < alpha < 1):
        raise QuadfddError(f"alpha is a confidence level in (0, 1), e.g. 0.99; got {alpha!r}")
    if params["t2_limit"] not in T2_LIMITS:
        raise QuadfddError(f"t2_limit must be one of {T2_LIMITS}, got {params['t2_limit']!r}")
    if params["spe_limit"] not in SPE_LIMITS:
        raise QuadfddError(f"spe_limit must be one of {SPE_LIMITS}, got {params['spe_limit']!r}")
    if not (_whole(n_iter) and n_iter >= 1):
        raise QuadfddError(f"pa_iter must be a whole number >= 1, got {n_iter!r}")
    if q is not None and not (isinstance(q, numbers.Real) and not isinstance(q, bool) and 0 < q < 1):
        raise QuadfddError(f"pa_quantile must be None or a quantile in (0, 1), got {q!r}")
