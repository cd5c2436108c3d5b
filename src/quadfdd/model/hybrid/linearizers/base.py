"""What every linearizer shares beyond the estimator contract (`quadfdd.core.estimator.ParamsMixin`): the
fit/predict interface, the target's shape and plain-data persistence."""

from __future__ import annotations

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import ParamsMixin
from quadfdd.model._checks import as_float_array


class Linearizer(ParamsMixin):
    """Base of the four linearization methods (LLSF, TSE, TSFI, SSI).

    Subclasses follow the package's estimator contract (`ParamsMixin`: parameters stored by
    ``__init__`` and declared in `_parameter_constraints`, get/set_params, the fitted check):
    ``fit(inputs, target)`` learns attributes ending in ``_`` and returns ``self``, ``predict(inputs)``
    returns the term's value with the target's shape. They declare what to persist in three tuples so
    that `to_bundle` / `from_bundle` serve them all.

    Attributes
    ----------
    method : str
        The method's name in `quadfdd.model.hybrid.linearizers.LINEARIZERS`.
    dynamic : bool
        Whether the fitted model has memory (inputs are time series) or is a static map.
    """

    method: str = ""
    dynamic: bool = False
    #: constructor arguments that are plain JSON data (saved; the others, such as TSE's function, are not)
    _saved_params: tuple[str, ...] = ()
    #: fitted array attributes (the first one marks a fitted object: `_fitted_attribute`)
    _fitted_arrays: tuple[str, ...] = ()
    _fit_hint = "call fit(inputs, target) first"

    @property
    def _fitted_attribute(self) -> str:
        return self._fitted_arrays[0]
    #: fitted scalar attributes (JSON data)
    _fitted_scalars: tuple[str, ...] = ("n_features_in_", "n_outputs_", "target_ndim_")

    def fit(self, inputs, target):  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    def predict(self, inputs):  # pragma: no cover - every subclass overrides
        raise NotImplementedError

    # -- persistence ------------------------------------------------------------------------------

    def to_bundle(self) -> tuple[dict, dict[str, np.ndarray]]:
        """The fitted model as plain data (see `quadfdd.core.persist`).

        Returns
        -------
        meta : dict
            ``"method"``, the constructor arguments and the fitted scalars (JSON-able).
        arrays : dict of str to ndarray
            The fitted arrays, by attribute name.
        """
        self._check_fitted()
        meta = {"method": self.method, **{k: _plain(getattr(self, k)) for k in self._saved_params}}
        meta.update({name: _plain(getattr(self, name)) for name in self._fitted_scalars})
        arrays = {name: np.asarray(getattr(self, name)) for name in self._fitted_arrays}
        return meta, arrays

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict):
        """Rebuild a fitted model from the output of `to_bundle`."""
        meta = dict(meta)
        method = meta.pop("method", cls.method)
        if method != cls.method:
            raise QuadfddError(f"these arrays hold a {method} model, not a {cls.method}")
        missing = [n for n in cls._fitted_arrays if n not in arrays] + [
            n for n in cls._fitted_scalars if n not in meta]
        if missing:
            raise QuadfddError(f"cannot rebuild {cls.method}: saved state lacks {missing}")
        obj = cls(**{k: meta[k] for k in cls._saved_params if k in meta})
        for name in cls._fitted_scalars:
            setattr(obj, name, meta[name])
        for name in cls._fitted_arrays:
            setattr(obj, name, np.asarray(arrays[name]))
        return obj

    # -- helpers for subclasses -------------------------------------------------------------------

    def _record_shapes(self, inputs: np.ndarray, target) -> None:
        self.n_features_in_ = int(inputs.shape[1])
        target = np.asarray(target)
        self.target_ndim_ = int(target.ndim)
        self.n_outputs_ = 1 if target.ndim == 1 else int(target.shape[1])

    def _shape_output(self, values: np.ndarray) -> np.ndarray:
        """Return predictions with the target's number of dimensions."""
        return values[:, 0] if self.target_ndim_ == 1 else values


class StaticLinearizer(Linearizer):
    """A linearizer whose model is a static map of the current inputs."""

    def local_linear(self, x0) -> tuple[np.ndarray, np.ndarray]:
        """The tangent affine model at `x0`: ``f(x) ≈ coef @ x + intercept`` near `x0`.

        This is what the hybrid model writes into A_hybrid and B_hybrid.

        Parameters
        ----------
        x0 : array-like of shape (n_features,)
            Operating point.

        Returns
        -------
        coef : ndarray of shape (n_outputs, n_features)
        intercept : ndarray of shape (n_outputs,)
        """
        self._check_fitted()
        x0 = as_float_array("x0", x0, ndim=1)
        if x0.shape[0] != self.n_features_in_:
            raise QuadfddError(f"x0 has {x0.shape[0]} value(s), the model has {self.n_features_in_} inputs")
        coef = numerical_jacobian(lambda x: self._predict_2d(x), x0)
        return coef, self._predict_2d(x0[None, :])[0] - coef @ x0

    def _predict_2d(self, inputs: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError


def numerical_jacobian(function, x0: np.ndarray, step=None) -> np.ndarray:
    """Central-difference Jacobian of a vectorised map at `x0` (exact for quadratic maps up to rounding).

    Parameters
    ----------
    function : callable
        Maps an array of shape (n_points, n_features) to (n_points,) or (n_points, n_outputs).
    x0 : ndarray of shape (n_features,)
        Where to differentiate.
    step : float or array-like of shape (n_features,), optional
        Difference steps; by default ``eps**(1/3) * max(1, |x0|)``, which balances truncation
        and rounding error.

    Returns
    -------
    ndarray of shape (n_outputs, n_features)
    """
    n = x0.shape[0]
    h = np.cbrt(np.finfo(float).eps) * np.maximum(1.0, np.abs(x0)) if step is None else (
        np.broadcast_to(np.asarray(step, dtype=float), (n,)))
    if np.any(~(h > 0)):
        raise QuadfddError(f"finite-difference steps must be positive, got {np.asarray(step).tolist()}")
    points = np.vstack([x0 + np.diag(h), x0 - np.diag(h)])
    values = np.asarray(function(points), dtype=float).reshape(2 * n, -1)
    return ((values[:n] - values[n:]) / (2 * h[:, None])).T


def _plain(value):
    """Numpy scalars and arrays, and tuples, as plain Python numbers and lists (JSON-able)."""
    if isinstance(value, (np.ndarray, np.generic)):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return value
