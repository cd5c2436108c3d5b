"""The simulated flight-minutes' peaks of `quadfdd.fdd.budget.ar_simulation` in one compiled loop
(imported only when numba is installed).

`ar_minute_peaks` runs the AR recursion as scipy's `lfilter` does (direct form II transposed, zero
initial state: the same arithmetic, so the same series) and reduces it as it goes to each minute's
peak, one minute at a time, by `quadfdd.fdd.rules.window_peak` compiled (`rules_compiled`): the
trailing minimum of `k` samples or the trailing mean of `window` samples, the series' first span − 1
samples without a level, as `rules.persistent_level` and `rules.trailing_mean` have it. Nothing of the
length of the simulation is stored.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from quadfdd.fdd.rules_compiled import window_peak, window_peak_state

#: the most AR coefficients the loop holds in registers (`calibration.AR_MAX_ORDER`)
MAX_ORDER = 5


@numba.njit(cache=True, nogil=True)
def ar_minute_peaks(e, phi, mean, offsets, burn, per_minute, k, window, clip):
    """Peaks of the minutes of exp(mean + offsets[minute] + AR(phi) driven by `e`), after `burn` samples:
    the persistent level over `k` samples (``window == 0``) or the trailing `window`-sample mean of the
    statistic clipped at `clip` (`offsets`: one per minute, a new flight's level each)."""
    # the recursion's state in registers, for up to `MAX_ORDER` coefficients: the missing ones are zeros,
    # which add exact zeros (lfilter's own arithmetic, whatever the order)
    f = np.zeros(MAX_ORDER)
    f[:phi.size] = phi
    f0, f1, f2, f3, f4 = f[0], f[1], f[2], f[3], f[4]
    d0 = d1 = d2 = d3 = d4 = 0.0
    n = ((e.size - burn) // per_minute) * per_minute
    peaks = np.empty(n // per_minute)
    for i in range(burn):
        z = e[i] + d0
        d0, d1, d2, d3, d4 = d1 + f0 * z, d2 + f1 * z, d3 + f2 * z, d4 + f3 * z, f4 * z
    span = k if window == 0 else window
    ring, qv, qi, state = window_peak_state(span)
    buf = np.empty(per_minute)
    for minute in range(n // per_minute):
        for j in range(per_minute):
            z = e[burn + minute * per_minute + j] + d0
            d0, d1, d2, d3, d4 = d1 + f0 * z, d2 + f1 * z, d3 + f2 * z, d4 + f3 * z, f4 * z
            y = mean + offsets[minute] + z
            buf[j] = y if window == 0 else min(math.exp(y), clip)
        best = window_peak(buf, k, window, ring, qv, qi, state)
        peaks[minute] = math.exp(best) if window == 0 else best
    return peaks
