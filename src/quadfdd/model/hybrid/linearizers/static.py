"""The two affine linearizers: LLSF (least squares over the data) and TSE (Taylor at the operating point)."""

from __future__ import annotations

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Interval
from quadfdd.model._checks import as_float_array, as_samples, as_target
from quadfdd.model.hybrid.linearizers.base import StaticLinearizer, numerical_jacobian


class _Affine(StaticLinearizer):
    """A fitted affine map ``y = inputs @ coef_.T + intercept_``."""

    _fitted_arrays = ("coef_", "intercept_")

    def predict(self, inputs) -> np.ndarray:
        """The affine model's value.

        Parameters
        ----------
        inputs : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples,) or (n_samples, n_outputs)
            Shaped like the target given to `fit`.
        """
        self._check_fitted()
        return self._shape_output(self._predict_2d(as_samples("inputs", inputs, n_features=self.n_features_in_)))

    def _predict_2d(self, inputs: np.ndarray) -> np.ndarray:
        return inputs @ self.coef_.T + self.intercept_

    def local_linear(self, x0=None) -> tuple[np.ndarray, np.ndarray]:
        """The affine model itself, the same at every `x0`: ``(coef_, intercept_)``."""
        self._check_fitted()
        return self.coef_.copy(), self.intercept_.copy()


class LLSF(_Affine):
    """Linear least-squares fit of a term on its inputs over the operating data.

    Parameters
    ----------
    fit_intercept : bool
        Fit a constant term as well (an affine rather than a linear map).

    Attributes
    ----------
    coef_ : ndarray of shape (n_outputs, n_features)
        Least-squares slopes.
    intercept_ : ndarray of shape (n_outputs,)
        Constant term (zeros when ``fit_intercept=False``).
    rank_ : int
        Rank of the regression matrix; below its number of columns the minimum-norm solution is
        returned (inputs that do not vary independently in the data).
    n_features_in_ : int
    n_outputs_ : int
    """

    method = "LLSF"
    _saved_params = ("fit_intercept",)
    _parameter_constraints = {"fit_intercept": [bool]}
    _fitted_scalars = StaticLinearizer._fitted_scalars + ("rank_",)

    def __init__(self, fit_intercept: bool = True):
        self.fit_intercept = fit_intercept

    def fit(self, inputs, target) -> LLSF:
        """Fit ``target ≈ inputs @ coef_.T + intercept_`` by least squares.

        Parameters
        ----------
        inputs : array-like of shape (n_samples, n_features)
        target : array-like of shape (n_samples,) or (n_samples, n_outputs)

        Returns
        -------
        self
        """
        self._validate_params()
        x = as_samples("inputs", inputs)
        y = as_target("target", target, x.shape[0])
        n_cols = x.shape[1] + bool(self.fit_intercept)
        if x.shape[0] < n_cols:
            raise QuadfddError(f"LLSF needs at least {n_cols} samples for {x.shape[1]} inputs, got {x.shape[0]}")
        design = np.hstack([np.ones((x.shape[0], 1)), x]) if self.fit_intercept else x
        theta, _, rank, _ = np.linalg.lstsq(design, y, rcond=None)
        self._record_shapes(x, np.asarray(target))
        self.rank_ = int(rank)
        if self.fit_intercept:
            self.intercept_, self.coef_ = theta[0], theta[1:].T
        else:
            self.intercept_, self.coef_ = np.zeros(y.shape[1]), theta.T
        return self


class TSE(_Affine):
    """First-order Taylor series expansion of a known term at an operating point.

    What "fit" means here: the expansion needs no data, only the term's function and the
    operating point. `fit` (1) takes the operating point given, or the mean of `inputs` when none
    is given; (2) evaluates the function and its Jacobian there (the supplied `jacobian` or central
    differences); and (3) when a `target` is given, checks that the function really describes it
    (relative RMS mismatch ``function_error_`` at most `target_rtol`), so that an expansion of
    the wrong term, wrong units or wrong signs is refused instead of silently used. It also records
    how well the expansion itself describes the data (``approximation_error_``).

    Parameters
    ----------
    function : callable
        The term, vectorised: maps inputs of shape (n_samples, n_features) to (n_samples,) or
        (n_samples, n_outputs).
    operating_point : array-like of shape (n_features,), optional
        Where to expand; defaults to the mean of the inputs given to `fit`.
    jacobian : callable, optional
        ``jacobian(x0) -> (n_outputs, n_features)`` (or (n_features,) for one output); central
        differences otherwise.
    step : float or array-like, optional
        Central-difference steps (see `numerical_jacobian`).
    target_rtol : float or None
        Largest relative RMS mismatch between ``function(inputs)`` and `target`; None skips the check.

    Attributes
    ----------
    coef_ : ndarray of shape (n_outputs, n_features)
        The Jacobian at the operating point.
    intercept_ : ndarray of shape (n_outputs,)
        ``f(x0) - coef_ @ x0``, so that ``predict(x) = f(x0) + J (x - x0)``.
    operating_point_ : ndarray of shape (n_features,)
    function_error_ : float
        Relative RMS of ``function(inputs) - target`` (NaN without a target).
    approximation_error_ : float
        Relative RMS of ``predict(inputs) - target`` (NaN without a target).
    n_features_in_ : int
    n_outputs_ : int

    Notes
    -----
    A TSE rebuilt by `from_bundle` predicts but holds no `function` (callables are not saved).
    """

    method = "TSE"
    _saved_params = ("target_rtol",)
    _parameter_constraints = {"target_rtol": [None, Interval(0, None)]}
    _fitted_arrays = ("coef_", "intercept_", "operating_point_")
    _fitted_scalars = StaticLinearizer._fitted_scalars + ("function_error_", "approximation_error_")

    def __init__(self, function=None, operating_point=None, jacobian=None, step=None, target_rtol=1e-6):
        self.function = function
        self.operating_point = operating_point
        self.jacobian = jacobian
        self.step = step
        self.target_rtol = target_rtol

    def fit(self, inputs, target=None) -> TSE:
        """Expand the function at the operating point and check it against the target.

        Parameters
        ----------
        inputs : array-like of shape (n_samples, n_features)
            Operating data: sets the number of inputs and, if no operating point was given, the
            operating point (their mean).
        target : array-like of shape (n_samples,) or (n_samples, n_outputs), optional
            The term's observed value, for the consistency check.

        Returns
        -------
        self
        """
        self._validate_params()
        if not callable(self.function):
            raise QuadfddError("TSE needs the term's analytic function: TSE(function=f, ...) with f(inputs) -> values")
        x = as_samples("inputs", inputs)
        x0 = x.mean(axis=0) if self.operating_point is None else as_float_array(
            "operating_point", self.operating_point, ndim=1)
        if x0.shape[0] != x.shape[1]:
            raise QuadfddError(f"operating_point has {x0.shape[0]} value(s) but inputs have {x.shape[1]} column(s)")
        f0 = self._evaluate(x0[None, :])
        n_out = f0.shape[1]
        function_ndim = int(np.ndim(self.function(x0[None, :])))
        if self.jacobian is None:
            jac = numerical_jacobian(self._evaluate, x0, self.step)
        else:
            jac = as_float_array("jacobian(x0)", self.jacobian(x0), ndim=(1, 2)).reshape(n_out, -1)
            if jac.shape != (n_out, x.shape[1]):
                raise QuadfddError(f"jacobian(x0) has shape {jac.shape}, expected ({n_out}, {x.shape[1]})")
        self.operating_point_ = x0
        self.coef_ = jac
        self.intercept_ = f0[0] - jac @ x0
        self.n_features_in_ = int(x.shape[1])
        self.n_outputs_ = int(n_out)
        self.target_ndim_ = function_ndim
        self.function_error_ = self.approximation_error_ = float("nan")
        if target is not None:
            y = as_target("target", target, x.shape[0])
            if y.shape[1] != n_out:
                raise QuadfddError(f"target has {y.shape[1]} output(s), the function returns {n_out}")
            self.target_ndim_ = int(np.ndim(target))
            self.function_error_ = _relative_rms(self._evaluate(x) - y, y)
            self.approximation_error_ = _relative_rms(self._predict_2d(x) - y, y)
            if self.target_rtol is not None and self.function_error_ > self.target_rtol:
                raise QuadfddError(
                    f"the TSE function does not describe the target: relative RMS mismatch "
                    f"{self.function_error_:.3g} > target_rtol={self.target_rtol:g}; check the term's "
                    "formula, units and signs (or pass target_rtol=None for noisy targets)"
                )
        return self

    def _evaluate(self, x: np.ndarray) -> np.ndarray:
        values = as_float_array("function(inputs)", self.function(x), ndim=(1, 2))
        if values.shape[0] != x.shape[0]:
            raise QuadfddError(f"the TSE function returned {values.shape[0]} value(s) for {x.shape[0]} input row(s)")
        return values.reshape(x.shape[0], -1)


def _relative_rms(error: np.ndarray, reference: np.ndarray) -> float:
    """RMS of `error` over the RMS of `reference` (over the absolute RMS when the reference is zero)."""
    scale = float(np.sqrt(np.mean(reference**2)))
    rms = float(np.sqrt(np.mean(error**2)))
    return rms / scale if scale > 0 else rms
