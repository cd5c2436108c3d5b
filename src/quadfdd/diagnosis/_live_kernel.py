"""The per-sample work of `LiveMonitor.update` as scalar loops over preallocated arrays.

Compiled by numba when it is installed (the ``speed`` extra), so that a sample costs one compiled
call; without numba the same functions run as plain Python (slower, the same numbers) and the
statistics come from `kernels.stacked_statistics_numpy`. Every array is allocated once, by
`LiveMonitor`; the layouts below name the slots.

A sample arrives as ``x`` (float64): the base values [t, ψ, θ, φ, ψ̇, θ̇, φ̇, V1..Vm], the battery
voltage, then the optional values that are sent (commanded voltages, attitude setpoints). `decode` checks
it (finite, airborne) and transforms the angles as in training into ``u`` (the first values of the
work array, followed by the gyro products and 1: the monomials of `LinearStages`); `push` appends
``u`` to the ring buffer of recent samples kept for the verdict; `persist` is the persistence rule
of the offline pipeline; `step` does all of it and the stacked statistics in one call.
"""

from __future__ import annotations

import math

try:
    import numba
except ImportError:  # the same functions run as plain Python
    numba = None

if numba is not None:
    from quadfdd.monitoring.compiled import stacked_statistics as _stacked

    def _jit(function):
        return numba.njit(cache=True, nogil=True)(function)
else:
    from quadfdd.monitoring.kernels import stacked_statistics_numpy as _stacked

    def _jit(function):
        return function

COMPILED = numba is not None

# ---- layout (int64) slots
L_NU, L_NX, L_M, L_VOLT0, L_BAT, L_MODE, L_REF = 0, 1, 2, 3, 4, 5, 8  # modes and refs: 3 slots each
L_PERSIST, L_NS, L_SIG, L_NW = 11, 12, 13, 14
L_OM, L_NZ, L_OPT, L_NT, L_OP, L_OL, L_OE = 15, 16, 17, 18, 19, 20, 21
L_RATE0 = 22
LAYOUT_SIZE = 23
#: angle modes
RAW, ERROR, HIGHPASS = 0, 1, 2
# ---- model (float64) header: then T² limits, SPE limits (one per stage), then the matrices
M_THROTTLE, M_TAU, M_BUFFER, M_LIMITS = 0, 1, 2, 3
# ---- state (float64) slots: the heading filter, the ring, then (over, inside, alarmed) per stage
S_HAS_MEAN, S_MEAN, S_T, S_HEAD, S_COUNT, S_STAGES = 0, 1, 2, 3, 4, 5
#: `decode`'s codes (a scored sample returns the event bits of `persist`, >= 0)
UNUSABLE, GROUNDED, NO_SETPOINT = -1, -2, -3
#: set in a scored sample's bits when the ring is full (the caller grows it before the next sample)
RING_FULL = 1 << 40
#: gyro products of the monomials: positions of the rates multiplied, within the rates
PAIRS = ((1, 2), (0, 2), (0, 1))


@_jit
def decode(x, layout, model, state, work, grounded):
    """Check and transform one sample into ``work[:nu]``, the monomials after it.

    Returns 0, or `UNUSABLE` (a value not finite), `GROUNDED` (``grounded``, or below the throttle)
    or `NO_SETPOINT` (an angle error without its setpoint).
    """
    nx = layout[L_NX]
    total = 0.0
    for i in range(nx):
        total += x[i]
    if not math.isfinite(total):  # finite exactly when every term is, unless huge terms overflow
        for i in range(nx):
            if not math.isfinite(x[i]):
                return UNUSABLE
    if grounded:
        return GROUNDED
    battery, m, v0 = x[layout[L_BAT]], layout[L_M], layout[L_VOLT0]
    volts = 0.0
    for j in range(m):
        volts += x[v0 + j]
    if not (battery > 0 and volts / m / battery >= model[M_THROTTLE]):
        return GROUNDED
    return transform(x, layout, model, state, work)


@_jit
def transform(x, layout, model, state, work):
    """The sample's values ``u`` into ``work[:nu]`` with the angles as in training, then the gyro
    products and 1 (the monomials of `LinearStages`); 0, or `NO_SETPOINT`. Steps the heading filter."""
    nu, bat = layout[L_NU], layout[L_BAT]
    t = x[0]
    for i in range(nu):
        work[i] = x[i if i < bat else i + 1]  # the battery voltage sits between the base and the commanded
    for i in range(3):
        mode = layout[L_MODE + i]
        if mode == ERROR:
            ref = layout[L_REF + i]
            if ref < 0:
                return NO_SETPOINT
            work[1 + i] = x[1 + i] - x[ref]
        elif mode == HIGHPASS:  # `flight.HeadingHighPass.step`, the recursion the training applied
            psi = x[1 + i]
            if state[S_HAS_MEAN] == 0.0:
                state[S_HAS_MEAN] = 1.0
                state[S_MEAN] = psi
            else:
                dt = t - state[S_T]
                if dt < 0.0:
                    dt = 0.0
                a = math.exp(-dt / model[M_TAU])
                state[S_MEAN] += (1.0 - a) * (psi - state[S_MEAN])
            state[S_T] = t
            work[1 + i] = psi - state[S_MEAN]
    r0 = layout[L_RATE0]
    for k in range(3):
        work[nu + k] = work[r0 + PAIRS[k][0]] * work[r0 + PAIRS[k][1]]
    work[nu + 3] = 1.0
    return 0


@_jit
def push(layout, model, state, work, ring):
    """Append the decoded sample ``work[:nu]`` (and which columns it holds) to the ring of recent
    samples; drop those older than the buffer. The caller grows a full ring before the next push."""
    nu = layout[L_NU]
    t = work[0]
    cap, width = ring.shape
    head, count = int(state[S_HEAD]), int(state[S_COUNT])
    row = (head + count) % cap
    for i in range(nu):
        ring[row, i] = work[i]
    for i in range(nu, width - 1):
        ring[row, i] = math.nan
    ring[row, width - 1] = layout[L_SIG]
    count += 1
    while count > 0 and t - ring[head, 0] > model[M_BUFFER]:
        head = (head + 1) % cap
        count -= 1
    state[S_HEAD], state[S_COUNT] = head, count


@_jit
def persist(layout, model, state, work):
    """The persistence rule per stage on the ratios in the work array; returns the event bits (alarm
    of stage g: bit 2g, clear: bit 2g + 1). T², SPE and the ratio of stage g are at
    ``work[nw + g]``, ``work[nw + ns + g]``, ``work[nw + 2 ns + g]``."""
    ns, nw, k = layout[L_NS], layout[L_NW], layout[L_PERSIST]
    bits = 0
    for g in range(ns):
        t2, spe = work[nw + g], work[nw + ns + g]
        t2_limit, spe_limit = model[M_LIMITS + g], model[M_LIMITS + ns + g]
        ratio = t2 / t2_limit
        spe_ratio = spe / spe_limit if spe_limit > 0 else 0.0
        if spe_ratio > ratio:
            ratio = spe_ratio
        work[nw + 2 * ns + g] = ratio
        s = S_STAGES + 3 * g
        if ratio > 1.0:
            state[s] += 1.0
            state[s + 1] = 0.0
        else:
            state[s + 1] += 1.0
            state[s] = 0.0
        if state[s + 2] == 0.0 and state[s] >= k:
            state[s + 2] = 1.0
            bits |= 1 << (2 * g)
        elif state[s + 2] != 0.0 and state[s + 1] >= k:
            state[s + 2] = 0.0
            bits |= 1 << (2 * g + 1)
    return bits


@_jit
def step(x, layout, model, state, work, ring, grounded):
    """`decode`, `push`, the stacked statistics of every stage and `persist`, in one call: the event bits
    (>= 0, with `RING_FULL` when the ring must grow) or `decode`'s negative code."""
    code = decode(x, layout, model, state, work, grounded)
    if code < 0:
        return code
    push(layout, model, state, work, ring)
    nw, nz, nt, ns = layout[L_NW], layout[L_NZ], layout[L_NT], layout[L_NS]
    o = layout[L_OM]
    m_ = model[o:o + nz * nw].reshape((nz, nw))
    o = layout[L_OPT]
    pt = model[o:o + nt * nz].reshape((nt, nz))
    o = layout[L_OP]
    p = model[o:o + nz * nt].reshape((nz, nt))
    o = layout[L_OL]
    l_ = model[o:o + ns * nt].reshape((ns, nt))
    o = layout[L_OE]
    e_ = model[o:o + ns * nz].reshape((ns, nz))
    t2, spe = _stacked(m_, work[:nw], pt, p, l_, e_)
    for g in range(ns):
        work[nw + g] = t2[g]
        work[nw + ns + g] = spe[g]
    bits = persist(layout, model, state, work)
    if state[S_COUNT] == ring.shape[0]:
        bits |= RING_FULL
    return bits
