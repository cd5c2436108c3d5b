"""A fitted `PCAMonitor` as plain data and back (`PCAMonitor.to_bundle` / `from_bundle`), and the checks
that a loaded monitor is one `fit` could have produced (a damaged or edited file is refused, not scored)."""

from __future__ import annotations

import numbers

import numpy as np

from quadfdd.core.errors import QuadfddError


def to_bundle(monitor) -> tuple[dict, dict]:
    """(meta: JSON-able dict, arrays: dict of ndarray) of a fitted monitor."""
    params = monitor.get_params()
    if not (params["random_state"] is None or isinstance(params["random_state"], numbers.Integral)):
        params["random_state"] = None  # a Generator's state is not data: only seeds are kept
    names = getattr(monitor, "feature_names_in_", None)
    meta = {
        "params": params,
        "n_samples_fit": int(monitor.n_samples_fit_), "n_features_in": int(monitor.n_features_in_),
        "n_components": int(monitor.n_components_),
        "feature_names": None if names is None else [str(c) for c in names],
        "units": list(monitor.units_),
        "t2_limit": float(monitor.t2_limit_), "spe_limit": float(monitor.spe_limit_),
    }
    arrays = {"mean": monitor.mean_, "scale": monitor.scale_, "components": monitor.components_,
              "eigenvalues": monitor.eigenvalues_}
    return meta, arrays


def set_fitted(monitor, meta: dict, arrays) -> None:
    """Set the learned attributes of `monitor` from `to_bundle`'s output, checked (`check_invariants`)."""
    m, a = _count(meta, "n_features_in"), _count(meta, "n_components")
    monitor.mean_ = _array(arrays, "mean", (m,))
    monitor.scale_ = _array(arrays, "scale", (m,))
    monitor.components_ = np.ascontiguousarray(_array(arrays, "components", (a, m)))
    monitor.eigenvalues_ = _array(arrays, "eigenvalues", (m,))
    monitor.n_components_, monitor.n_features_in_ = a, m
    monitor.n_samples_fit_ = _count(meta, "n_samples_fit")
    if meta.get("feature_names") is not None:
        if len(meta["feature_names"]) != m or not all(isinstance(c, str) for c in meta["feature_names"]):
            raise QuadfddError("corrupt PCA monitor data: the feature names do not match the variables")
        monitor.feature_names_in_ = np.asarray(meta["feature_names"], dtype=str)
    monitor.units_ = list(meta.get("units") or [""] * m)
    monitor.t2_limit_, monitor.spe_limit_ = _number(meta, "t2_limit"), _number(meta, "spe_limit")
    check_invariants(monitor)


def check_invariants(monitor) -> None:
    """Refuse loaded values that `fit` could not have produced (a damaged or edited file)."""
    m, a, n = monitor.n_features_in_, monitor.n_components_, monitor.n_samples_fit_
    if not (m >= 1 and 1 <= a <= m and n > m):
        raise QuadfddError(f"corrupt PCA monitor data: {a} components of {m} variables fitted on {n} "
                           "samples (fit needs 1 <= components <= variables < samples)")

    def bad(what):
        raise QuadfddError(f"corrupt PCA monitor data: {what}; save the monitor again")

    if not np.all(np.isfinite(monitor.mean_)):
        bad("the means are not all finite")
    if not (np.all(np.isfinite(monitor.scale_)) and np.all(monitor.scale_ > 0)):
        bad("scales must be positive and finite")
    lam = monitor.eigenvalues_
    if not (np.all(np.isfinite(lam)) and np.all(lam >= 0) and np.all(np.diff(lam) <= 1e-9 * lam[0])):
        bad("the eigenvalues are not finite, non-negative and decreasing")
    # the eigenvalues of a correlation matrix sum to its trace, the number of variables
    if not abs(lam.sum() - m) <= 1e-6 * m:
        bad(f"the eigenvalues sum to {lam.sum():.6g}, not to the {m} variables")
    if not lam[a - 1] > 1e-10 * lam[0]:
        bad("a retained eigenvalue is zero")
    p = monitor.components_
    if not (np.all(np.isfinite(p)) and np.allclose(p @ p.T, np.eye(a), atol=1e-6)):
        bad("the loadings are not orthonormal")
    for name in ("t2_limit_", "spe_limit_"):
        value = getattr(monitor, name)
        if not (np.isfinite(value) and value >= 0):
            bad(f"{name[:-1]} is {value}, not a finite number >= 0")
    if not monitor.t2_limit_ > 0:
        bad("the T² limit is 0")
    if a < m and lam[a:].sum() > 1e-12 * m and not monitor.spe_limit_ > 0:
        bad("the SPE limit is 0 although there is a residual subspace")
    if len(monitor.units_) != m or not all(isinstance(u, str) for u in monitor.units_):
        bad("the units do not match the variables")
    names = getattr(monitor, "feature_names_in_", None)
    if names is not None and len(set(names.tolist())) != m:
        bad("the variable names are not distinct")


def _array(arrays, key: str, shape: tuple) -> np.ndarray:
    value = np.asarray(arrays[key], dtype=np.float64)
    if value.shape != shape:
        raise QuadfddError(f"corrupt PCA monitor data: {key!r} has shape {value.shape}, expected {shape}")
    return value


def _count(meta: dict, key: str) -> int:
    value = meta[key]
    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
        raise QuadfddError(f"corrupt PCA monitor data: {key} is {value!r}, not a whole number")
    return value


def _number(meta: dict, key: str) -> float:
    value = meta[key]
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise QuadfddError(f"corrupt PCA monitor data: {key} is {value!r}, not a number")
    return float(value)
