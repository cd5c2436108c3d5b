"""The causal scorer's per-sample arithmetic as plain loops over arrays: the gate and the flight condition
of every sample (`gate_rows`), and one airborne slice of a segment in one call (`slice_rows`): its samples'
variables and statistics (`quadfdd.flight.scoring.loops.sample_segment.segment_rows`: the monitored angles, the
secondary variables, the effectiveness and trim recursions, the settling rule, the envelope, every stage's
T² and SPE and their ratios), which are scored, the plausibility counters and the rules over the scored
samples, with every state in a float array.

These functions hold no Python object, so numba compiles them as they are
(`quadfdd.flight.scoring.loops.sample_core_compiled`, used by the scorer when numba is installed). The numpy
path they replace stays the reference and runs without numba: `gate.SampleGate.kinds`, `SegmentStream`
(`quadfdd.flight.model`), `EffectivenessStream`, `Settling`, `Envelope`, `PCAMonitor.ordered_statistics`,
`SignalCheck` and `FlightRules`, summing in these loops' order (`quadfdd.core.ordered`).
`tests/test_sample_core.py` holds the two equal bit for bit, on the shared logs and on synthetic samples, the
loops compiled and plain. `CoreLayout` says where each column, variable
and parameter sits in the arrays; a variable a stage reads from the samples themselves is copied in, and a
model whose secondary stream computes a variable the loops do not has no layout (`build` returns None) and
is scored by the reference path.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.fdd.rules import flight_rules
from quadfdd.flight.scoring.loops.sample_segment import (
    C_ANG,
    C_ARMED,
    C_BAT,
    C_BODY,
    C_ERROR,
    C_LANDED,
    C_M,
    C_REF,
    C_T,
    C_V,
    F_CMD,
    N_FLAGS,
    O_INSIDE,
    O_LOST,
    O_SETTLING,
    S_OPEN,
    median_rows,
    segment_rows,
)
from quadfdd.flight.scoring.plausibility import (
    FROZEN_S,
    FROZEN_SAMPLES,
    GAP_PERIODS,
    PINNED_HIGH,
    PINNED_LOW,
    PINNED_S,
)


def gate_rows(x, ci, need, min_throttle, present, kind, throttle, tilt, counts):
    """Per sample of `x` (n, columns of `CoreLayout.inputs`): `kind` 1 airborne and usable, 0 usable on the
    ground, -1 unusable (`quadfdd.flight.scoring.gate.SampleGate.kinds`), `throttle` the median motor voltage, `tilt` the commanded
    tilt; `counts` (unusable, no setpoint, grounded) incremented. `ci` holds the column indices
    (`CoreLayout.columns`), `need` the columns that must be finite, `present` which columns the samples have."""
    n = x.shape[0]
    median_rows(x, n, C_V, ci, ci[C_M], True, throttle, np.empty(ci[C_M]))
    has_bat = present[ci[C_BAT]] != 0
    refs_tilt = present[ci[C_REF + 1]] != 0 and present[ci[C_REF + 2]] != 0
    for i in range(n):
        usable = True
        for j in range(need.shape[0]):
            v = x[i, need[j]]
            if not (v - v == 0.0):
                usable = False
        if has_bat:
            b = x[i, ci[C_BAT]]
            if not (b - b == 0.0):
                usable = False
        has_ref = True
        for k in range(3):
            if ci[C_ERROR + k] != 0:
                r = x[i, ci[C_REF + k]]
                if present[ci[C_REF + k]] == 0 or not (r - r == 0.0):
                    has_ref = False
        thr = throttle[i]
        if refs_tilt:
            th, ph = x[i, ci[C_REF + 1]], x[i, ci[C_REF + 2]]
        else:
            th, ph = x[i, ci[C_ANG + 1]], x[i, ci[C_ANG + 2]]
        tilt[i] = math.hypot(th, ph)
        level = thr / max(x[i, ci[C_BAT]], 1e-9) if has_bat else thr
        air = level >= min_throttle
        armed, landed = x[i, ci[C_ARMED]], x[i, ci[C_LANDED]]
        if armed == armed and armed == 0.0:
            air = False
        if landed == landed and landed != 0.0:
            air = False
        good = usable and has_ref
        if not usable:
            counts[0] += 1
        elif not has_ref:
            counts[1] += 1
        elif not air:
            counts[2] += 1
        kind[i] = 1 if (good and air) else (0 if good else -1)


#: slots of the plausibility check's float state: the last sample's time, whether a last attitude and last
#: rates are held; then its runs, one per signal (`plausibility_key`): start (NaN: none), samples, found
Q_LAST_T, Q_HAS_ATT, Q_HAS_RATES = range(3)
N_Q = 3


def plausibility_rows(x, feats, ci, repaired, m, has_rates, dt, qs, last, q, found_row, found_start):
    """The plausibility check (`SignalCheck`) of the first `m` airborne samples of `x`, one by one: the raw
    angles and body rates (`has_rates`) of `x`, the normalised commands of `feats`, measured where not
    `repaired`; `qs` (`N_Q`), `last` (2, 3: the last attitude and rates) and `q` (3, signals: each run's
    start, samples and whether found) carry across calls. Where a signal is found: its row into `found_row`
    and its run's start into `found_start`. Per sample, each signal's run (`plausibility._Run.step` and
    `SignalCheck._check_one`) goes on while the signal is active, starts afresh where told, and is found
    once it has held long enough."""
    nm = ci[C_M]
    c_t, c0 = ci[C_T], ci[F_CMD]
    att_on = rates_on = att_start = rates_start = frozen_cmd = False
    for i in range(m):
        ti = x[i, c_t]
        measured = not repaired[i]
        fresh = qs[Q_LAST_T] != qs[Q_LAST_T] or not (ti - qs[Q_LAST_T] <= GAP_PERIODS * dt)
        qs[Q_LAST_T] = ti
        for h in range(2 if has_rates else 1):
            first = C_ANG if h == 0 else C_BODY
            changed = qs[Q_HAS_ATT + h] == 0.0
            finite = True
            for k in range(3):
                v = x[i, ci[first + k]]
                if last[h, k] != v:
                    changed = True
                if not (v - v == 0.0):
                    finite = False
                last[h, k] = v
            qs[Q_HAS_ATT + h] = 1.0
            if h == 0:
                att_on, att_start = measured and finite, fresh or changed
            else:
                rates_on, rates_start = measured and finite, fresh or changed
        hi, lo = feats[i, c0], feats[i, c0]
        for j in range(1, nm):
            u = feats[i, c0 + j]
            if u > hi:
                hi = u
            if u < lo:
                lo = u
        frozen_cmd = measured and nm > 1 and hi == lo
        # every signal's run in one loop, no call per signal (a call passing arrays costs more than its work):
        # the attitude, the rates, the commands frozen; each motor's command pinned low, then high
        for key in range(3 + 2 * nm):
            if key == 1 and not has_rates:
                continue
            if key == 0:
                active, starts, need = att_on, att_start, FROZEN_S
            elif key == 1:
                active, starts, need = rates_on, rates_start, FROZEN_S
            elif key == 2:
                active, starts, need = frozen_cmd, fresh, FROZEN_S
            else:
                u = feats[i, c0 + (key - 3) // 2]
                active = measured and (u <= PINNED_LOW if key % 2 == 1 else u >= PINNED_HIGH)
                starts, need = fresh, PINNED_S
            if not active:
                q[0, key] = math.nan
                q[1, key] = 0.0
                continue
            if starts or q[0, key] != q[0, key]:
                q[0, key] = ti
                q[1, key] = 0.0
            q[1, key] += 1.0
            if q[2, key] != 0.0 or q[1, key] < FROZEN_SAMPLES or ti - q[0, key] < need - 1e-9:
                continue
            q[2, key] = 1.0
            found_row[key] = i
            found_start[key] = q[0, key]


def plausibility_reset(qs, q) -> None:
    """A new airborne segment: every run starts afresh (what was found stays found)."""
    qs[Q_LAST_T] = math.nan
    qs[Q_HAS_ATT] = 0.0
    qs[Q_HAS_RATES] = 0.0
    for key in range(q.shape[1]):
        q[0, key] = math.nan
        q[1, key] = 0.0


def scored_rules(t, feats, out, scored, stop, fast_limit, motor_col, rule_kind, groups, group_size, fast_k, fast_span, fast_state,
                 windows, needs, limits, times, values, window_states, mean_states, peaks, idx, fast_value, means_in,
                 mean, mean_code, mean_peak):
    """The rules over the scored samples before `stop` (`FlightRules.run` on them): the detection ratio
    (column 2 of the first stage in `out`) as the fast rule's ratio to `fast_limit`, each mean rule's input
    by `rule_kind` (0 the slow rule: the ratio at most `fast_limit`; 1 the motor stage's ratio, column
    `motor_col` of `out`; 2 + g motor group g's own loss: the mean of its `group_size[g]` variables, the `groups[g]` columns
    of `feats`), then `flight_rules`; each motor's peak of its mean over its limit, with its time, into
    `peaks` (R, 7), then when it first passed its limit and the sum and count of its mean since, and the
    sum and count of its mean over the flight. Returns (samples scored, the fast rule's code, start, peak)."""
    ns = 0
    for i in range(stop):
        if scored[i]:
            idx[ns] = i
            ns += 1
    for k in range(ns):
        i = idx[k]
        ratio = out[i, N_FLAGS + 2]
        fast_value[k] = ratio / fast_limit
        for r in range(rule_kind.shape[0]):
            kind = rule_kind[r]
            if kind == 0:
                means_in[k, r] = min(ratio, fast_limit)
            elif kind == 1:
                means_in[k, r] = out[i, motor_col]
            else:
                g = kind - 2
                s = 0.0
                for c in range(group_size[g]):
                    s += feats[i, groups[g, c]]
                means_in[k, r] = s / group_size[g]
    ts = np.empty(ns)
    for k in range(ns):
        ts[k] = t[idx[k]]
    code, start, peak = flight_rules(ts, fast_value[:ns], fast_k, fast_span, fast_state, means_in[:ns], limits,
                                     windows, needs, times, values, window_states, mean_states, mean[:ns],
                                     mean_code[:ns], mean_peak[:ns])
    for r in range(rule_kind.shape[0]):
        if rule_kind[r] >= 2:
            for k in range(ns):
                v = mean[k, r] / limits[r]
                if v - v == 0.0 and v > peaks[r, 0]:
                    peaks[r, 0] = v
                    peaks[r, 1] = ts[k]
                # the level over the flight and since the mean first passed its limit (`motor_evidence`:
                # FLIGHT_SLOTS 5, 6; LEVEL_SLOTS 2, 3, 4)
                if v - v == 0.0:
                    peaks[r, 5] += v * limits[r]
                    peaks[r, 6] += 1.0
                    if peaks[r, 2] != peaks[r, 2]:
                        if not v > 1.0:
                            continue
                        peaks[r, 2] = ts[k]
                    peaks[r, 3] += v * limits[r]
                    peaks[r, 4] += 1.0
    return ns, code, start, peak


def slice_rows(x, repaired, ci, par, aero, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, throttle, tilt,
               feat_idx, pca, pca_i, feats, out, scored, has_rates, dt, qs, last, q, found_row, found_start, fast_limit,
               motor_col, rule_kind, groups, group_size, fast_k, fast_span, fast_state, windows, needs, limits, times,
               values, window_states, mean_states, peaks, idx, fast_value, means_in, mean, mean_code, mean_peak, tally):
    """One airborne slice of a segment in one call: `segment_rows`, then the rows up to a loss of control
    (``stop``, the first row whose angles left; n without one), which of them are `scored` (inside the
    envelope, measured, settled), `plausibility_rows` of those read (the one that lost control included)
    and `scored_rules` of the scored ones. `tally` (6) gets the samples read before the stop that are settling,
    repaired, outside the envelope, scored; the samples with a non-finite statistic; the signals found.
    Returns (stop, samples scored, the fast rule's code, start, peak)."""
    if st[S_OPEN] == 0.0:
        plausibility_reset(qs, q)
    for key in range(found_row.shape[0]):
        found_row[key] = -1
    segment_rows(x, ci, par, aero, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, throttle, tilt, feat_idx,
                 pca, pca_i, feats, out)
    n = x.shape[0]
    stop = n
    for i in range(n):
        if out[i, O_LOST] != 0.0:
            stop = i
            break
    m = min(stop + 1, n)
    for k in range(tally.shape[0]):
        tally[k] = 0
    for i in range(m):
        settling, inside = out[i, O_SETTLING] != 0.0, out[i, O_INSIDE] != 0.0
        scored[i] = inside and not repaired[i] and not settling
        if i < stop:  # why each sample read before a loss of control is (not) scored
            if settling:
                tally[0] += 1
            elif repaired[i]:
                tally[1] += 1
            elif not inside:
                tally[2] += 1
            if scored[i]:
                tally[3] += 1
    for i in range(n):  # a non-finite statistic: the caller names the columns
        for s in range(pca_i.shape[0]):
            v = out[i, N_FLAGS + 3 * s] + out[i, N_FLAGS + 3 * s + 1]
            if not (v - v == 0.0):
                tally[4] += 1
    plausibility_rows(x, feats, ci, repaired, m, has_rates, dt, qs, last, q, found_row, found_start)
    for key in range(found_row.shape[0]):
        if found_row[key] >= 0:
            tally[5] += 1
    ns, code, start, peak = scored_rules(x[:, ci[C_T]], feats, out, scored, stop, fast_limit, motor_col, rule_kind,
                                         groups, group_size, fast_k, fast_span, fast_state, windows, needs, limits, times,
                                         values, window_states, mean_states, peaks, idx, fast_value, means_in, mean,
                                         mean_code, mean_peak)
    return stop, ns, code, start, peak


