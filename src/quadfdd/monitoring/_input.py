"""Turn user input into a finite float matrix, or one clear error saying what is wrong."""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core.errors import DataError, DataTypeError


def column_names(X) -> list[str] | None:
    """Column names of a DataFrame whose columns are all strings, else None (positional)."""
    if isinstance(X, pd.DataFrame) and all(isinstance(c, str) for c in X.columns):
        return list(X.columns)
    return None


def as_matrix(X, names: list[str] | None = None, n_features: int | None = None,
              what: str = "X", finite: bool = True) -> np.ndarray:
    """`X` as a C-contiguous float64 array of shape (n, m), checked finite unless `finite` is False.

    May return `X` itself (no copy) when it already is such an array: do not modify the result.

    Parameters
    ----------
    X : DataFrame or array-like of shape (n, m)
        The samples. A DataFrame is matched to `names` by column name (extra columns are
        ignored, so a whole dataset can be passed); otherwise columns are taken in order.
    names : list of str, optional
        The variables expected, in model order (from fitting on a DataFrame).
    n_features : int, optional
        The number of variables expected.
    what : str
        How to call the input in messages.
    finite : bool, default True
        Check that every value is finite. A caller whose outputs turn non-finite with any
        non-finite input may skip this pass and call `check_finite` when they do.
    """
    if (type(X) is np.ndarray and X.dtype == np.float64 and X.ndim == 2 and X.shape[0] and X.shape[1]
            and (n_features is None or X.shape[1] == n_features) and X.flags.c_contiguous):
        # already such a matrix (the pipeline's own arrays): the checks below would pass and return it as it is
        if finite:
            check_finite(X, names, what)
        return X
    if isinstance(X, pd.DataFrame):
        if names is not None and column_names(X) is not None:
            missing = [c for c in names if c not in X.columns]
            if missing:
                raise DataError(
                    f"{what} lacks the column(s) {missing} the monitor was fitted on; "
                    f"expected {names}")
            X = X[names]
        bad = [str(c) for c, dtype in X.dtypes.items()
               if not (pd.api.types.is_numeric_dtype(dtype) and not pd.api.types.is_bool_dtype(dtype))]
        if bad:
            raise DataError(f"{what} has non-numeric column(s) {bad}; pass numeric variables only")
        array = X.to_numpy(dtype=np.float64)
    else:
        if hasattr(X, "tocsr") or type(X).__module__.startswith("scipy.sparse"):
            raise DataError(f"{what} is a sparse matrix; sparse input is not supported: pass a dense array "
                            "(X.toarray())")
        if isinstance(getattr(X, "dtype", None), np.dtype) and np.issubdtype(X.dtype, np.complexfloating):
            raise DataError(f"{what} holds complex numbers (Complex data not supported); pass real values")
        try:
            array = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            kind = DataTypeError if isinstance(exc, TypeError) else DataError
            raise kind(f"{what} must be a numeric matrix (n samples × m variables): {exc}") from exc
    if array.ndim != 2:
        hint = "; Reshape your data: for a single sample use score_one(x) or x.reshape(1, m)" if array.ndim == 1 else ""
        raise DataError(f"{what} must be 2-D (n samples × m variables), got shape {array.shape}{hint}")
    if array.shape[0] == 0:
        raise DataError(f"{what} has no samples")
    if array.shape[1] == 0:
        raise DataError(f"{what} has 0 feature(s) (shape={array.shape}) while a minimum of 1 is required.")
    if n_features is not None and array.shape[1] != n_features:
        raise DataError(
            f"{what} has {array.shape[1]} features, but PCAMonitor is expecting {n_features} features as input "
            f"(the variables it was fitted on{': ' + str(names) if names else ''})")
    if finite:
        check_finite(array, names, what)
    return np.ascontiguousarray(array)


def check_finite(array: np.ndarray, names: list[str] | None = None, what: str = "X") -> None:
    """Raise a DataError naming the columns of `array` that hold NaN or inf."""
    # one reduction first: a finite sum proves all entries finite without an n × m mask
    if np.isfinite(array.sum()):
        return
    bad = ~np.isfinite(array)
    if not bad.any():
        return  # the sum overflowed on huge but finite values
    columns = np.flatnonzero(bad.any(axis=0))
    labels = [names[j] if names else str(j) for j in columns]
    raise DataError(
        f"{what} contains NaN or inf in {int(bad.any(axis=1).sum())} sample(s), in column(s) "
        f"{labels}; drop or impute those samples first")
