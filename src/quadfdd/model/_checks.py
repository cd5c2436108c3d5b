"""Input checks shared by the model layer: every bad array ends in one clear `QuadfddError`."""

from __future__ import annotations

import numpy as np

from quadfdd.core.errors import QuadfddError


def as_float_array(name: str, value, *, ndim: int | tuple[int, ...], allow_empty: bool = False) -> np.ndarray:
    """Convert `value` to a finite float ndarray with one of the allowed dimensions.

    Parameters
    ----------
    name : str
        What the argument is called, for the message.
    value : array-like
        The data.
    ndim : int or tuple of int
        Allowed numbers of dimensions.
    allow_empty : bool
        Accept an array with no elements.

    Returns
    -------
    ndarray of float
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise QuadfddError(f"{name} must be numeric, could not convert it to floats ({exc})") from None
    allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
    if arr.ndim not in allowed:
        want = " or ".join(f"{d}-D" for d in allowed)
        raise QuadfddError(f"{name} must be {want}, got an array of shape {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise QuadfddError(f"{name} is empty (shape {arr.shape}); give at least one value")
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise QuadfddError(f"{name} holds {bad} NaN or infinite value(s); drop or fill them before calling")
    return arr


def as_samples(name: str, value, *, n_features: int | None = None) -> np.ndarray:
    """Check a 2-D ``(n_samples, n_features)`` array, optionally with a known number of columns."""
    arr = as_float_array(name, value, ndim=(1, 2))
    if arr.ndim == 1:
        raise QuadfddError(
            f"{name} must be 2-D of shape (n_samples, n_features), got 1-D of length {arr.shape[0]}; "
            "use x.reshape(-1, 1) for a single feature"
        )
    if n_features is not None and arr.shape[1] != n_features:
        raise QuadfddError(f"{name} has {arr.shape[1]} column(s), the model was fitted with {n_features}")
    return arr


def as_target(name: str, value, n_samples: int) -> np.ndarray:
    """Check a target of shape ``(n_samples,)`` or ``(n_samples, n_outputs)``, returned 2-D."""
    arr = as_float_array(name, value, ndim=(1, 2))
    if arr.shape[0] != n_samples:
        raise QuadfddError(f"{name} has {arr.shape[0]} sample(s) but the inputs have {n_samples}")
    return arr.reshape(n_samples, -1)


def positive_int(name: str, value, minimum: int = 1) -> int:
    """Check an integer setting that must be at least `minimum`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise QuadfddError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
