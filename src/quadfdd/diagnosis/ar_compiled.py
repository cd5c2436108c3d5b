"""The simulated flight-minutes' peaks of `quadfdd.diagnosis.ar_simulation` in one compiled loop
(imported only when numba is installed).

`ar_minute_peaks` runs the AR recursion as scipy's `lfilter` does (direct form II transposed, zero
initial state: the same arithmetic, so the same series) and reduces it as it goes to each minute's
peak: the trailing minimum of `k` samples (a monotone queue) or the trailing mean of `window` samples
(a running sum), the first samples' windows reaching back over the series mirrored at its start as
scipy's ``reflect`` filters do. Nothing of the length of the simulation is stored.
"""

from __future__ import annotations

import math

import numba
import numpy as np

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
    # the first samples, whose windows reach back over the series mirrored at its start
    head_n = min(span - 1, n)
    first = np.empty(max(head_n, 1))
    for i in range(head_n):
        z = e[burn + i] + d0
        d0, d1, d2, d3, d4 = d1 + f0 * z, d2 + f1 * z, d3 + f2 * z, d4 + f3 * z, f4 * z
        y = mean + offsets[0] + z
        first[i] = y if window == 0 else min(math.exp(y), clip)
    first_level = np.empty(max(head_n, 1))
    for m in range(head_n):
        reach = max(m, span - 2 - m)
        if window == 0:
            lv = first[0]
            for q in range(1, reach + 1):
                lv = min(lv, first[q])
        else:
            s = 0.0
            for q in range(m + 1):
                s += first[q]
            for q in range(span - 1 - m):
                s += first[q]
            lv = s / window
        first_level[m] = lv
    ring = np.empty(span)  # the mean rule's last `window` ratios, and where the next one goes
    slot = 0
    # the minimum's queue (values increasing, with their sample numbers) in a ring of `span` slots:
    # its oldest at `head`, its newest at `tail`; indices wrap by comparison (no division per sample)
    qv = np.empty(span)
    qi = np.empty(span, dtype=np.int64)
    head, tail, size = 0, span - 1, 0
    total = 0.0
    best = -math.inf
    left = per_minute
    minute = 0
    for i in range(n):
        if i < head_n:
            v = first[i]
        else:
            z = e[burn + i] + d0
            d0, d1, d2, d3, d4 = d1 + f0 * z, d2 + f1 * z, d3 + f2 * z, d4 + f3 * z, f4 * z
            y = mean + offsets[minute] + z
            v = y if window == 0 else min(math.exp(y), clip)
        if window == 0:
            if size > 0 and qi[head] <= i - k:  # the oldest has left the window
                head = head + 1 if head + 1 < span else 0
                size -= 1
            while size > 0 and qv[tail] >= v:
                tail = tail - 1 if tail > 0 else span - 1
                size -= 1
            tail = tail + 1 if tail + 1 < span else 0
            qv[tail] = v
            qi[tail] = i
            size += 1
            level = qv[head]
        else:
            if i >= window:
                total -= ring[slot]
            ring[slot] = v
            slot = slot + 1 if slot + 1 < window else 0
            total += v
            level = total / window
        if i < head_n:
            level = first_level[i]
        if level > best:
            best = level
        left -= 1
        if left == 0:
            peaks[minute] = math.exp(best) if window == 0 else best
            minute += 1
            left = per_minute
            best = -math.inf
    return peaks
