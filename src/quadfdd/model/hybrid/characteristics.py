"""The fuzzy selector's two term characteristics, measured on data rather than set by hand.

``dynamic`` — does a static map of the term's current regressors explain it? `measure_dynamic`
fits two models of the same polynomial degree (quadratic by default: every product of two
regressors, so a gyroscopic product of two regressors is represented exactly) on a training part
of the data and scores both on a held-out part:

- the *static* fit: a polynomial of the regressors at the same instant;
- the *ARX* fit: the same polynomial of the regressors, their ``lags`` previous values and the
  term's own ``lags`` previous values (one-step-ahead, equation-error form).

Both are scored by their held-out relative RMS error ``sqrt(1 - R²)``, the scale of the selector's
nonlinearity degree (the affine degree of a static term is the relative RMS error of its
least-squares line, and the selector's "low" set is full up to 0.1). **Design: the threshold.**
The term is dynamic when the ARX fit's relative error is lower than the static fit's by more than
`DYNAMIC_THRESHOLD` = 0.1: a static model would miss more than a tenth of the term's RMS that a
model with memory captures, the same tolerance below which the rule base lets a line stand for a
nonlinear term. A static term is represented by both equally (gap ≈ 0); a term with memory with
respect to its regressors (a lag, a derivative of a lagged state) by the ARX fit only. (A gap in
R² itself would understate a term a static fit explains to R² 0.94: its relative error is still
0.25.) **Limits of the reading:** the ARX fit sees the term's past, so a
static term that the quadratic represents badly (a steep non-polynomial map, or regressors so
noisy that the term's smooth past predicts it better than they do) also shows a gap; the
measurement is therefore taken on the noise-free counterparts of the regressors when the data
have them (the simulator's ``*_true`` columns), the question being the term's form, not the
sensors'. A term that is identically zero (or constant) on the data is the zero map: static.

``analytic`` — is the term a closed-form function of signals measured in *this* dataset?
`measure_analytic` reads the signals a term's closed form needs (`Term.signals`, `Term.derivatives`)
and the dataset's columns:

- a needed signal that is not a column → not analytic (the form is known on paper but cannot be
  evaluated here);
- a needed time derivative of a signal → not analytic. **Design:** a closed form must be evaluated
  from the same-instant measured columns; a derivative depends on neighbouring samples (it is a
  filter on the signal's history, and a numerical derivative of a quantised speed is mostly
  noise), and evaluating it from the same instant needs a model of the signal's dynamics (here a
  motor model, which the paper does not give): the learning that "analytic form unknown" means;
- otherwise the closed form is evaluated on the data and compared with the term's target: it is
  analytic only if it explains it (R² ≥ `ANALYTIC_MIN_R2`), so a wrong sign, constant or signal
  list is caught rather than trusted. The evaluation uses the ``*_true`` counterparts of the
  signals when the data have them (the target is then the simulator's own torque, an independent
  check); without them the target of a flight log is itself computed from the measured signals,
  and the check only confirms the columns are usable (`AnalyticMeasurement.independent` says which).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from quadfdd.core.errors import QuadfddError

#: static minus ARX held-out relative RMS error, sqrt(1 - R²), above which a term is called dynamic
DYNAMIC_THRESHOLD = 0.1
#: R² of a claimed closed form against the term's target needed to call the term analytic
ANALYTIC_MIN_R2 = 0.999
#: share of the runs (or, with one run, of the samples at its end) held out for the R² of both fits
VALIDATION_SHARE = 0.3


@dataclass(frozen=True)
class DynamicMeasurement:
    """Whether a term has memory with respect to its regressors (`measure_dynamic`).

    Attributes
    ----------
    dynamic : bool
        ``gap > threshold``.
    static_r2, arx_r2 : float
        Held-out R² of the static polynomial and of the ARX polynomial (1.0 for a zero map).
    threshold : float
    degree, lags : int
        Polynomial degree of both fits; lags of inputs and output in the ARX fit.
    n_train, n_valid : int
        Samples used to fit and to score.
    note : str
        Why the numbers are conventional, when they are (the zero map), else "".
    """

    dynamic: bool
    static_r2: float
    arx_r2: float
    threshold: float
    degree: int
    lags: int
    n_train: int
    n_valid: int
    note: str = ""

    @property
    def gap(self) -> float:
        """Held-out relative RMS error of the static fit minus that of the ARX fit."""
        return _relative_error(self.static_r2) - _relative_error(self.arx_r2)

    def to_dict(self) -> dict:
        return {**asdict(self), "gap": self.gap}


@dataclass(frozen=True)
class AnalyticMeasurement:
    """Whether a term is a closed-form function of same-instant measured columns (`measure_analytic`).

    Attributes
    ----------
    analytic : bool
    reason : str
        One sentence: the missing signal, the derivative needed, or the verification's R².
    r2 : float or None
        R² of the closed form against the term's target (None when it could not be evaluated).
    independent : bool
        The target did not come from the same formula on the same columns (a real check).
    """

    analytic: bool
    reason: str
    r2: float | None = None
    independent: bool = False

    def to_dict(self) -> dict:
        return asdict(self)


def measure_dynamic(y, inputs, *, runs=None, degree: int = 2, lags: int = 1,
                    threshold: float = DYNAMIC_THRESHOLD, validation: float = VALIDATION_SHARE,
                    atol: float = 1e-12) -> DynamicMeasurement:
    """Measure whether `y` is a static function of the current `inputs` (module docstring).

    Parameters
    ----------
    y : array-like of shape (n_samples,)
        The term's values.
    inputs : array-like of shape (n_samples, n_features)
        The term's regressors at the same instants.
    runs : array-like of shape (n_samples,), optional
        Run labels: lags never cross a run boundary, and whole runs are held out when there are
        two runs or more. Default: one run.
    degree : int
        Polynomial degree of both fits (2: all products of two variables).
    lags : int
        Previous samples of every input and of `y` the ARX fit adds (>= 1).
    threshold : float
        Gap in held-out relative RMS error above which the term is dynamic.
    validation : float
        Share held out, in (0, 1).
    atol : float
        RMS of `y` below which it is the zero map.

    Returns
    -------
    DynamicMeasurement
    """
    y = np.asarray(y, dtype=float).reshape(-1)
    x = np.asarray(inputs, dtype=float)
    x = x.reshape(len(x), -1) if x.ndim != 2 else x
    if x.shape[0] != y.shape[0]:
        raise QuadfddError(f"the term has {y.shape[0]} samples but its inputs {x.shape[0]}; give one row per sample")
    if isinstance(lags, bool) or int(lags) != lags or lags < 1 or degree < 1 or int(degree) != degree:
        raise QuadfddError(f"lags and degree must be whole numbers >= 1, got lags={lags!r}, degree={degree!r}")
    if not 0 < validation < 1:
        raise QuadfddError(f"validation must be a share in (0, 1), got {validation!r}")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(x))):
        raise QuadfddError("the term or its inputs hold NaN or infinite values; drop or fill them first")
    lags, degree = int(lags), int(degree)
    runs = np.zeros(len(y)) if runs is None else np.asarray(runs).reshape(-1)
    if runs.shape[0] != y.shape[0]:
        raise QuadfddError(f"runs must have one label per sample ({y.shape[0]}), got {runs.shape[0]}")

    current, lagged, keep = _lagged(x, y, runs, lags)
    if keep.sum() < 4 * (lags + 1):
        raise QuadfddError(f"too few samples ({len(y)}) to measure the term's memory with {lags} lags; give longer runs")
    held = _held_out(runs, keep, validation)
    train, valid = keep & ~held, keep & held
    if np.sqrt(np.mean(y[keep] ** 2)) <= atol or np.ptp(y[keep]) <= atol:
        return DynamicMeasurement(False, 1.0, 1.0, threshold, degree, lags, int(train.sum()), int(valid.sum()),
                                  "the term is constant (the zero map) on these data: static")
    static = _heldout_r2(_polynomial(current, degree), y, train, valid)
    arx = _heldout_r2(_polynomial(np.hstack([current, lagged]), degree), y, train, valid)
    gap = _relative_error(static) - _relative_error(arx)
    return DynamicMeasurement(bool(gap > threshold), static, arx, threshold, degree, lags,
                              int(train.sum()), int(valid.sum()))


def measure_analytic(term, columns, frame=None, target=None, params=None, *,
                     independent: bool = True, min_r2: float = ANALYTIC_MIN_R2) -> AnalyticMeasurement:
    """Measure whether `term`'s closed form can be evaluated from, and explains, the data (module docstring).

    Parameters
    ----------
    term : Term
        Declares `signals` (columns its closed form reads at the same instant) and `derivatives`
        (columns whose time derivative it needs).
    columns : iterable of str
        The dataset's measured columns.
    frame : DataFrame, optional
        The data to verify the closed form on; without it (or without `target`) the answer rests
        on the columns alone and says so.
    target : array-like of shape (n_samples,), optional
        The term's values on `frame`.
    params : HoverParams, optional
        Constants of the closed form.
    independent : bool
        Whether `target` was computed independently of the closed form on these columns (the
        simulator's torques) rather than from it (a flight log's secondary variables).
    min_r2 : float

    Returns
    -------
    AnalyticMeasurement
    """
    columns = set(columns)
    if term.derivatives:
        return AnalyticMeasurement(False, f"needs the time derivative of {', '.join(term.derivatives)}: not a "
                                          "same-instant column (a derivative is a function of the history)")
    if not term.signals:
        return AnalyticMeasurement(False, "declares no closed form")
    missing = [s for s in term.signals if s not in columns]
    if missing:
        return AnalyticMeasurement(False, f"needs {', '.join(missing)}, not measured in this dataset")
    if frame is None or target is None:
        return AnalyticMeasurement(True, f"a closed form of measured {', '.join(term.signals)} (not verified: no data)")
    true_cols = [f"{s}_true" for s in term.signals]
    use = true_cols if set(true_cols) <= set(frame.columns) else list(term.signals)
    values = term.closed_form(params)(frame[use].to_numpy(dtype=float))
    target = np.asarray(target, dtype=float).reshape(-1)
    r2 = _r2(target, values)
    which = "their noise-free counterparts" if use is true_cols else "the measured columns"
    ok = r2 >= min_r2
    return AnalyticMeasurement(bool(ok), f"closed form of {', '.join(term.signals)} on {which}: R² {r2:.6f} against "
                                         f"the term {'>=' if ok else '<'} {min_r2}", float(r2),
                               bool(independent))


# -- helpers ------------------------------------------------------------------------------------------


def _lagged(x, y, runs, lags):
    """Current inputs, lagged inputs and outputs, and the rows with a full history inside their run."""
    n = len(y)
    lagged = np.zeros((n, lags * (x.shape[1] + 1)))
    keep = np.ones(n, dtype=bool)
    # position of each sample inside its run: lags need `lags` earlier samples of the same run
    start = np.r_[True, runs[1:] != runs[:-1]]
    pos = np.arange(n) - np.maximum.accumulate(np.where(start, np.arange(n), 0))
    keep &= pos >= lags
    for k in range(1, lags + 1):
        cols = slice((k - 1) * (x.shape[1] + 1), k * (x.shape[1] + 1))
        lagged[k:, cols] = np.column_stack([x[:-k], y[:-k]])
    return x, lagged, keep


def _held_out(runs, keep, share) -> np.ndarray:
    """Rows held out: the last runs (two runs or more), else the last samples."""
    labels = list(dict.fromkeys(runs.tolist()))
    if len(labels) >= 2:
        n_valid = min(len(labels) - 1, max(1, round(share * len(labels))))
        return np.isin(runs, labels[-n_valid:])
    idx = np.flatnonzero(keep)
    held = np.zeros(len(runs), dtype=bool)
    held[idx[round((1 - share) * len(idx)):]] = True
    return held


def _polynomial(x, degree):
    """All monomials of the columns of `x` up to `degree` (with the constant), columns standardised."""
    scale = x.std(axis=0)
    z = (x - x.mean(axis=0)) / np.where(scale > 0, scale, 1.0)
    feats = [np.ones((len(z), 1))]
    prev = [(i,) for i in range(z.shape[1])]
    feats.append(z)
    for _ in range(2, degree + 1):
        nxt = [m + (i,) for m in prev for i in range(m[-1], z.shape[1])]
        feats.append(np.column_stack([np.prod(z[:, list(m)], axis=1) for m in nxt]))
        prev = nxt
    return np.hstack(feats)


def _heldout_r2(features, y, train, valid) -> float:
    coef, *_ = np.linalg.lstsq(features[train], y[train], rcond=None)
    return _r2(y[valid], features[valid] @ coef)


def _relative_error(r2: float) -> float:
    return float(np.sqrt(max(0.0, 1.0 - r2)))


def _r2(y, pred) -> float:
    ss = float(np.sum((y - np.mean(y)) ** 2))
    res = float(np.sum((y - pred) ** 2))
    if ss <= 0:
        return 1.0 if res <= 1e-30 else float("-inf")
    return 1.0 - res / ss
