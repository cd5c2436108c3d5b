"""The AR route of the flight-minute calibration as arrays: the held-out series lagged once, the
simulated flight-minutes reduced to their peaks in one pass, the Gumbel tail fitted without overhead.

`quadfdd.fdd.budget.peak_limits.ar_calibrate` fits one pooled AR model to the held-out blocks, then
again to each of its bootstrap replicates (blocks drawn with replacement), and simulates hundreds of
flight-minutes from every fit. What this module does about the cost:

- `LaggedSeries` stacks every block with its lags once; the fit of any order to any replicate is a
  row mask and one least-squares solve on that stack (the same matrix, row for row, as lagging each
  replicate's blocks again: the same coefficients). Which order to fit is ranked first from each
  block's Gram matrices, summed over the replicate's blocks (a few small solves), so that one
  least-squares fit is made per replicate instead of one per order;
- `minute_peaks` reduces a simulated statistic to each minute's peak: the persistent level (the
  largest r that `k` consecutive samples all exceed, dated at the last of them) or the trailing mean.
  A persistent level is a minimum, and the exponential is monotone, so it is found on the logarithm
  and only the minutes' peaks are exponentiated (the same numbers). The reduction is the rules
  module's (`rules.minute_peaks`, or `rules.window_peak` compiled, in one loop with the AR recursion
  when numba is installed: no array of the simulated statistic);
- `gumbel_fit` is the maximum-likelihood Gumbel fit of `scipy.stats.gumbel_r.fit` (the same equation,
  bracket and tolerances) without its per-call machinery, its root found by `brent_root`, scipy's
  `brentq` step for step without importing scipy.optimize.

As the scorer, the calibration sees no window before the first sample: the series' first span − 1
samples have no level (`rules.persistent_level`, `rules.trailing_mean`); `tests/test_ar_simulation.py`
holds both paths to a brute-force reference on the shared logs.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from quadfdd.fdd import rules

#: the compiled loop is used once numba is loaded, or for a simulation of at least this many samples: loading
#: numba costs about as much as the numpy path takes for ten million samples, a fit at 10 Hz simulates
#: fewer than two million, one at 222 Hz about twenty
COMPILED_MIN_SAMPLES = 500_000


class LaggedSeries:
    """Held-out series with their first `max_order` lags, stacked once.

    ``lags[i, j]`` is the value ``j + 1`` samples before row ``i`` of the same series (NaN before its
    start) and ``position[i]`` the row's place within its series, so that the rows an AR(p) fit uses
    are ``position >= p`` in the series' own order.
    """

    def __init__(self, series, max_order: int):
        self.series = [np.asarray(y, dtype=float) for y in series]
        self.max_order = int(max_order)
        self._lags = [self._lag(y) for y in self.series]
        self._gram = np.stack([self._moments(y, lags) for y, lags in zip(self.series, self._lags)]) \
            if self.series else np.zeros((0, self.max_order + 1, self.max_order + 2, self.max_order + 2))

    def _moments(self, y: np.ndarray, lags: np.ndarray) -> np.ndarray:
        """Per order p = 0 … max_order, the Gram matrix of [1, y, lags] over the rows an AR(p) fit uses."""
        z = np.column_stack([np.ones(len(y)), y, np.nan_to_num(lags)])
        return np.stack([z[p:].T @ z[p:] for p in range(self.max_order + 1)])

    def ranked_orders(self, pick, mu: float, max_order: int) -> list:
        """The AR orders 1 … `max_order` of the series `pick` (mean `mu`) by their BIC, best first, from
        the series' Gram matrices summed (the least-squares fit of each order by its normal equations:
        which order to fit, not the fit itself)."""
        counts = np.bincount(np.asarray(list(pick), dtype=int), minlength=len(self.series)).astype(float)
        gram = np.tensordot(counts, self._gram, axes=1)  # (orders, 2 + max, 2 + max)
        shift = np.eye(gram.shape[1])
        shift[0, 1:] = -mu  # [1, y − μ, lags − μ] = [1, y, lags] @ shift
        scored = []
        for p in range(1, max_order + 1):
            c = shift.T @ gram[p] @ shift
            n = c[0, 0]
            if n < 1:
                break
            xx, xt = c[2:2 + p, 2:2 + p], c[2:2 + p, 1]
            try:
                phi = np.linalg.solve(xx, xt)
            except np.linalg.LinAlgError:  # a constant series: least squares' minimum-norm solution
                phi = np.linalg.lstsq(xx, xt, rcond=None)[0]
            ssr = max(float(c[1, 1] - phi @ xt), 0.0)
            scored.append((n * np.log(max(ssr / n, 1e-300)) + p * np.log(max(n, 2)), p))
        return [p for _, p in sorted(scored)]

    def _lag(self, y: np.ndarray) -> np.ndarray:
        out = np.full((len(y), self.max_order), np.nan)
        for j in range(self.max_order):
            out[j + 1:, j] = y[:len(y) - j - 1]
        return out

    def stack(self, pick) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(values, lags, positions) of the series `pick` (indices, repeats allowed) in that order."""
        y = np.concatenate([self.series[i] for i in pick])
        lags = np.concatenate([self._lags[i] for i in pick])
        pos = np.concatenate([np.arange(len(self.series[i])) for i in pick])
        return y, lags, pos


def fit_lagged(lagged: LaggedSeries, pick, max_order: int) -> dict:
    """One pooled AR(p) model of the series `pick` of `lagged` (p by BIC up to `max_order`, stationary
    fits only; `calibration.fit_ar` describes the model and its fallbacks).

    The orders are ranked by their BIC from the series' summed Gram matrices (`LaggedSeries.ranked_orders`);
    the best is then fitted by least squares on the stacked rows and kept if it is stationary, else the
    next: the model the fit of every order by least squares would choose, for one fit instead of all."""
    pick = list(pick)
    y, lags, pos = lagged.stack(pick)
    mu = float(np.mean(y))
    ranked = lagged.ranked_orders(pick, mu, max_order)
    best = None
    for p in ranked:
        rows = pos >= p
        x, t = lags[rows, :p] - mu, y[rows] - mu
        phi = np.linalg.lstsq(x, t, rcond=None)[0]
        if bool(np.all(np.abs(np.roots(np.concatenate([[1.0], -phi]))) < 0.999)):
            best = (phi, t - x @ phi, p)
            break
    if best is None:  # nothing stationary: a unit-root-like series, AR(1) at 0.99
        zs = [lagged.series[i] - mu for i in pick]
        res = np.concatenate([z[1:] - 0.99 * z[:-1] for z in zs])
        best = (np.array([0.99]), res if res.size else np.concatenate(zs), 1)
    return {"mean": mu, "phi": best[0], "residuals": best[1], "order": int(best[2])}


def simulate_peaks(ar: dict, n_minutes: int, per_minute: int, k: int, window, rng, clip=None,
                   offsets=None) -> np.ndarray:
    """Each of `n_minutes` simulated flight-minutes' peak of the statistic exp(AR) (`minute_peaks`);
    `offsets` (one per minute, log units): each minute's level shifted, a new flight's each
    (`quadfdd.fdd.budget.between_flights`).

    The residuals are drawn from `rng` (after a burn-in of 50 p + 200 samples) before either path
    runs, so both see the same flight. Minutes without a level (the series' first span − 1 samples have
    none: a window longer than a minute) are left out."""
    phi = np.asarray(ar["phi"], dtype=float)
    burn = 50 * len(phi) + 200
    n = n_minutes * per_minute
    res = ar["residuals"]
    e = res[rng.integers(0, len(res), size=n + burn)]
    off = np.zeros(max(n_minutes, 1)) if offsets is None else np.asarray(offsets, dtype=float)
    # the path depends on the simulation's size alone, so that a fit gives the same limits whatever the
    # process has imported
    kernels = _compiled() if n >= COMPILED_MIN_SAMPLES else None
    if kernels is not None:
        peaks = kernels.ar_minute_peaks(e, phi, float(ar["mean"]), off, burn, per_minute, max(int(k), 1),
                                        0 if window is None else int(window), math.inf if clip is None else clip)
        return _with_level(peaks)
    y = ar["mean"] + ar_filter(phi, e)[burn:]
    if offsets is not None:
        y = y + np.repeat(off, per_minute)[:len(y)]
    return _with_level(minute_peaks(y, per_minute, k, window, clip))


#: samples per block of `ar_filter`: its cost is a (block × block) product per block and a scan over blocks
AR_BLOCK = 32


def ar_filter(phi, e) -> np.ndarray:
    """The AR recursion y_t = e_t + Σ_j phi_j y_(t−j) from a zero state: scipy's
    ``lfilter([1], [1, −phi], e)`` to rounding (1e-15 relative, tested), in blocks, without importing
    scipy.signal (0.5 s of `quadfdd log`'s start).

    Each block's response to its own inputs is one product with the lower-triangular matrix of the
    impulse response; the state carried from block to block is a linear recursion over the blocks'
    ends, s_k = A s_(k−1) + d_k with A the companion matrix to the block's power, summed by doubling
    (log₂ of the blocks' number vectorised steps); each block then adds its start state's response.
    About 1.3 times lfilter's time on the calibration's series (stationary fits: |roots| < 0.999)."""
    phi = np.asarray(phi, dtype=float)
    e = np.asarray(e, dtype=float)
    p, n, b = phi.size, e.size, AR_BLOCK
    if n == 0:
        return np.zeros(0)
    companion = np.zeros((p, p))
    companion[0] = phi
    companion[1:, :-1] = np.eye(p - 1)
    # the block's response to a unit input at its start (h) and to its start state (start: b × p)
    power, start = np.eye(p), np.empty((b, p))
    for t in range(b):
        power = companion @ power
        start[t] = power[0]
    h = np.concatenate([[1.0], start[:b - 1, 0]])
    lower = np.zeros((b, b))
    for i in range(b):
        lower[i, :i + 1] = h[i::-1]
    blocks = -(-n // b)
    if n % b:
        padded = np.zeros(blocks * b)
        padded[:n] = e
    else:
        padded = e
    own = padded.reshape(blocks, b) @ lower.T
    # each block's end state (y_end, y_end−1, …) from a zero start, then the carried state by doubling
    state = own[:, ::-1][:, :p].copy()
    step, carry = 1, np.linalg.matrix_power(companion, b)
    while step < blocks:
        state[step:] += state[:-step] @ carry.T
        carry = carry @ carry
        step *= 2
    before = np.zeros((blocks, p))
    before[1:] = state[:-1]
    own += before @ start.T
    return own.reshape(-1)[:n]


def _with_level(peaks: np.ndarray) -> np.ndarray:
    """The minutes that have a level (a window longer than a minute leaves the first minutes without)."""
    return peaks[peaks > 0]


def minute_peaks(y: np.ndarray, per_minute: int, k: int, window, clip=None) -> np.ndarray:
    """Each minute's peak of the statistic exp(`y`): its largest persistent level (`k` consecutive
    samples all above it), or with `window` its largest trailing `window`-sample mean (of the statistic
    clipped at `clip`): `rules.minute_peaks`, the series' first span − 1 samples without a level."""
    if window is None:
        return np.exp(rules.minute_peaks(y, per_minute, max(int(k), 1)))
    ratio = np.exp(y)
    if clip is not None:
        np.minimum(ratio, clip, out=ratio)
    return rules.minute_peaks(ratio, per_minute, k, int(window))


def gumbel_fit(x) -> tuple[float, float]:
    """(loc, scale) of the Gumbel law fitted to `x` by maximum likelihood: the scale solves
    mean(x) − Σ x w / Σ w = scale with w = exp(−x / scale), by Brent's method from the bracket
    (0.5, 2) widened until it holds a sign change (scipy's `gumbel_r.fit`, the same steps)."""
    x = np.asarray(x, dtype=float)
    mean = x.mean()

    def equation(scale):
        logw = -x / scale
        w = np.exp(logw - logw.max())
        return float(mean - np.multiply(x, w).sum() / w.sum() - scale)

    lo, hi = 0.5, 2.0
    while np.sign(equation(lo)) == np.sign(equation(hi)) and (lo > 0 or hi < np.inf):
        lo, hi = lo / 2, hi * 2
    scale = brent_root(equation, lo, hi, xtol=1e-14, rtol=1e-14)
    a = -x / scale
    top = a.max()
    return float(-scale * (top + np.log(np.exp(a - top).sum()) - np.log(len(x)))), float(scale)


def brent_root(f, xa: float, xb: float, xtol: float, rtol: float, maxiter: int = 100) -> float:
    """The root of `f` in the bracket [xa, xb] by Brent's method, step for step scipy's `brentq`
    (its C loop, `scipy/optimize/Zeros/brentq.c`: the same iterates, so the same root to the last
    bit), without importing scipy.optimize (0.15 s of a short command's start). Raises ValueError when
    the bracket holds no sign change or the method does not converge in `maxiter` steps."""
    xpre, xcur = float(xa), float(xb)
    xblk = fblk = spre = scur = 0.0
    fpre, fcur = f(xpre), f(xcur)
    if fpre == 0:
        return xpre
    if fcur == 0:
        return xcur
    if math.copysign(1.0, fpre) == math.copysign(1.0, fcur):
        raise ValueError("brent_root: f(a) and f(b) must have different signs")
    for _ in range(maxiter):
        if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)  # interpolate
            else:
                dpre = (fpre - fcur) / (xpre - xcur)  # extrapolate
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2 * abs(stry) < min(abs(spre), 3 * abs(sbis) - delta):
                spre, scur = scur, stry  # a good short step
            else:
                spre = scur = sbis  # bisect
        else:
            spre = scur = sbis  # bisect
        xpre, fpre = xcur, fcur
        xcur += scur if abs(scur) > delta else (delta if sbis > 0 else -delta)
        fcur = f(xcur)
    raise ValueError(f"brent_root: no convergence in {maxiter} steps")


def gumbel_ppf(q: float, loc: float, scale: float) -> float:
    """The `q` quantile of the Gumbel law (loc, scale)."""
    return loc - scale * math.log(-math.log(q))


@functools.cache
def _compiled():
    """The compiled peaks kernel (`quadfdd.fdd.budget.ar_compiled`), or None without numba."""
    try:
        from quadfdd.fdd.budget import ar_compiled
    except ImportError:
        return None
    return ar_compiled
