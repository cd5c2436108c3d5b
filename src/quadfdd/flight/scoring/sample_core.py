"""The causal scorer's per-sample arithmetic as plain loops over arrays: the gate and the flight condition
of every sample (`gate_rows`), and for the airborne samples of one segment the monitored angles, the
secondary variables, the effectiveness and trim recursions, the settling rule, the envelope, every
stage's T² and SPE and their ratios (`segment_rows`), with every state in a float array.

These functions hold no Python object, so numba compiles them as they are
(`quadfdd.flight.scoring.sample_core_compiled`, used by the scorer when numba is installed). The numpy
path they replace stays the reference and runs without numba: `gate.SampleGate.kinds`, `SegmentStream`
(`quadfdd.flight.model`), `EffectivenessStream`, `Settling`, `Envelope` and `PCAMonitor.statistics`.
`tests/test_sample_core.py` holds the two equal to rounding, on the shared logs and on synthetic
samples, the loops compiled and plain. `CoreLayout` says where each column, variable and parameter
sits in the arrays; a variable a stage reads from the samples themselves is copied in, and a model whose
secondary stream computes a variable the loops do not has no layout (`build` returns None) and is
scored by the reference path.
"""

from __future__ import annotations

import math

import numpy as np

from quadfdd.fdd.rules import flight_rules
from quadfdd.flight.scoring.plausibility import (
    FROZEN_S,
    FROZEN_SAMPLES,
    GAP_PERIODS,
    PINNED_HIGH,
    PINNED_LOW,
    PINNED_S,
)

#: slots of `CoreLayout.columns` (ints): the input columns of time, the angles, their setpoints, how each angle
#: is monitored (0 raw, 1 error, 2 high-passed), the rates of the gyroscopic torques (-1: none), the body
#: rates, battery, armed, landed; the number of motors, whether the effectiveness runs, whether the samples
#: have a battery and commanded voltages; the first column of each group of `CoreLayout.features`; then the
#: voltages', commanded voltages' and effectiveness commands' input columns (m each)
C_T, C_ANG, C_REF, C_ERROR, C_RATE, C_BODY = 0, 1, 4, 7, 10, 13
C_BAT, C_ARMED, C_LANDED, C_M, C_EFF, C_HAS_BAT, C_HAS_VC = 16, 17, 18, 19, 20, 21, 22
F_ANG, F_CMD, F_TAU_A, F_TAU_B, F_DRIVE, F_EFF, F_TRIM = 23, 24, 25, 26, 27, 28, 29
C_V = 30
#: slots of `segment_rows`' float state: whether a segment is open, the heading's mean and last time,
#: whether the effectiveness filters started, the settling rule's start and "near" times and whether it is done
S_OPEN, S_HEAD_MEAN, S_HEAD_T, S_EFF, S_SET_START, S_SET_NEAR, S_SET_DONE = range(7)
N_SCALARS = 7
#: float parameters of `segment_rows` (`CoreLayout.params`)
(P_HEAD_TAU, P_DT_TAU_LAG, P_LAM, P_ABAR, P_SETTLE_S, P_HOLD_S, P_MEDIAN, P_MARGIN, P_THR_LO, P_THR_HI, P_TILT_HI,
 P_HAS_ENV, P_JXX, P_JYY, P_JZZ, P_TAU_LAG, P_LOST, P_OFF) = range(18)
N_PARAMS = P_OFF + 3
#: columns of `segment_rows`' per-sample outputs: reached, inside, settling, lost control, then (T², SPE,
#: ratio) of each stage
O_REACHED, O_INSIDE, O_SETTLING, O_LOST = range(4)
N_FLAGS = 4


def _median(values, m: int, buf) -> float:
    """Median of values[:m] (sorted by insertion into the scratch `buf`), as numpy's: the mean of the middle two."""
    for i in range(m):
        v = values[i]
        j = i
        while j > 0 and buf[j - 1] > v:
            buf[j] = buf[j - 1]
            j -= 1
        buf[j] = v
    h = m // 2
    if m % 2 == 1:
        return buf[h]
    return (buf[h - 1] + buf[h]) / 2.0


def _nan_median(values, m: int, buf) -> float:
    for i in range(m):
        if values[i] != values[i]:
            return math.nan
    return _median(values, m, buf)


def gate_rows(x, ci, need, min_throttle, present, kind, throttle, tilt, counts):
    """Per sample of `x` (n, columns of `CoreLayout.inputs`): `kind` 1 airborne and usable, 0 usable on the
    ground, -1 unusable (`quadfdd.flight.scoring.gate.SampleGate.kinds`), `throttle` the median motor voltage, `tilt` the commanded
    tilt; `counts` (unusable, no setpoint, grounded) incremented. `ci` holds the column indices
    (`CoreLayout.columns`), `need` the columns that must be finite, `present` which columns the samples have."""
    n = x.shape[0]
    m = ci[C_M]
    volts, buf = np.empty(m), np.empty(m)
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
        for j in range(m):
            volts[j] = x[i, ci[C_V + j]]
        thr = _nan_median(volts, m, buf)
        if refs_tilt:
            th, ph = x[i, ci[C_REF + 1]], x[i, ci[C_REF + 2]]
        else:
            th, ph = x[i, ci[C_ANG + 1]], x[i, ci[C_ANG + 2]]
        throttle[i] = thr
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


def segment_rows(x, ci, par, aero, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, throttle, tilt,
                 feat_idx, pca, pca_i, feats, out):
    """The airborne samples `x` (n, inputs) of one segment, in time order: the variables of `CoreLayout.features`
    into `feats` (n, features) and per sample the flags and each stage's (T², SPE, ratio) into `out`.

    `st` (`N_SCALARS`) and the filters' states `z_deriv` (taps − 1, 3) and `z_eff` (4, m: lag, information,
    score, trim mean) carry across calls; a closed segment (``st[S_OPEN] == 0``) starts them afresh at the
    first sample, as `SegmentStream`, `EffectivenessStream` and `Settling` start. `throttle`, `tilt` are
    `gate_rows`'. The stages' monitors are packed in `pca` (`CoreLayout.pack_stage`), `feat_idx` their
    variables' columns of `feats`."""
    n = x.shape[0]
    m = ci[C_M]
    nf_in = x.shape[1]
    taps = deriv_b.shape[0]
    want_eff = ci[C_EFF] != 0
    alpha = np.empty(3)
    uf = np.empty(m)
    ratio = np.empty(m)
    y = np.empty(3)
    z = np.empty(feats.shape[1])
    tv = np.empty(feats.shape[1])
    for i in range(n):
        t = x[i, ci[C_T]]
        if st[S_OPEN] == 0.0:
            st[S_OPEN] = 1.0
            st[S_HEAD_MEAN] = math.nan
            st[S_EFF] = 0.0
            st[S_SET_START] = math.nan
            st[S_SET_NEAR] = math.nan
            st[S_SET_DONE] = 0.0
        for j in range(nf_in):
            feats[i, j] = x[i, j]
        # the angles as the model monitors them (error, raw, or the heading high-passed)
        for k in range(3):
            a = x[i, ci[C_ANG + k]]
            mode = ci[C_ERROR + k]
            if mode == 1:
                a = a - x[i, ci[C_REF + k]]
            elif mode == 2:
                if st[S_HEAD_MEAN] != st[S_HEAD_MEAN]:
                    st[S_HEAD_MEAN] = a
                else:
                    decay = math.exp(-max(t - st[S_HEAD_T], 0.0) / par[P_HEAD_TAU])
                    st[S_HEAD_MEAN] += (1.0 - decay) * (a - st[S_HEAD_MEAN])
                st[S_HEAD_T] = t
                a = a - st[S_HEAD_MEAN]
            feats[i, ci[F_ANG] + k] = a
        has_bat = ci[C_HAS_BAT] != 0
        bat = x[i, ci[C_BAT]]
        for j in range(m):
            v = x[i, ci[C_V + j]]
            feats[i, ci[F_CMD] + j] = v / max(bat, 1e-9) if has_bat else math.nan
            if ci[C_HAS_VC] != 0:
                feats[i, ci[F_DRIVE] + j] = v - x[i, ci[C_V + m + j]]
        for k in range(3):
            s = 0.0
            for j in range(m):
                s += x[i, ci[C_V + j]] * aero[j, k]
            feats[i, ci[F_TAU_A] + k] = s
        if ci[C_RATE] >= 0:
            r, q, p = x[i, ci[C_RATE]], x[i, ci[C_RATE + 1]], x[i, ci[C_RATE + 2]]
            jxx, jyy, jzz = par[P_JXX], par[P_JYY], par[P_JZZ]
            feats[i, ci[F_TAU_B]] = (jxx - jyy) * q * p
            feats[i, ci[F_TAU_B] + 1] = (jzz - jxx) * r * p
            feats[i, ci[F_TAU_B] + 2] = (jyy - jzz) * r * q
        if want_eff:
            _effectiveness(x, i, ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, feats, alpha, uf,
                           ratio, y, m, taps)
        # the take-off transient and the envelope (`Settling`, `Envelope`)
        thr = throttle[i]
        if par[P_HAS_ENV] != 0.0:
            reached = abs(thr / par[P_MEDIAN] - 1.0) <= par[P_MARGIN]
            inside = (thr >= par[P_THR_LO]) and (thr <= par[P_THR_HI]) and (tilt[i] <= par[P_TILT_HI])
        else:
            reached, inside = True, True
        if st[S_SET_START] != st[S_SET_START]:
            st[S_SET_START] = t
        if st[S_SET_DONE] == 0.0:
            if reached:
                if st[S_SET_NEAR] != st[S_SET_NEAR]:
                    st[S_SET_NEAR] = t
            else:
                st[S_SET_NEAR] = math.nan
            near = st[S_SET_NEAR]
            if t >= st[S_SET_START] + par[P_SETTLE_S] and near == near and t - near >= par[P_HOLD_S] - 1e-9:
                st[S_SET_DONE] = 1.0
        out[i, O_REACHED] = 1.0 if reached else 0.0
        out[i, O_INSIDE] = 1.0 if inside else 0.0
        out[i, O_SETTLING] = 1.0 if st[S_SET_DONE] == 0.0 else 0.0
        worst = max(abs(feats[i, ci[F_ANG] + 1]), abs(feats[i, ci[F_ANG] + 2]))
        out[i, O_LOST] = 1.0 if worst > par[P_LOST] else 0.0
        _stages(feats, out, i, feat_idx, pca, pca_i, z, tv)


def _effectiveness(x, i, ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, feats, alpha, uf, ratio, y,
                   m, taps):
    """One sample of `EffectivenessStream.update` into the features r_eff, r_trim."""
    if st[S_EFF] == 0.0:  # the filters start as if the first sample had held before
        st[S_EFF] = 1.0
        for k in range(3):
            r0 = x[i, ci[C_BODY + k]]
            for j in range(taps - 1):
                z_deriv[j, k] = deriv_zi[j] * r0
        for j in range(m):
            u0 = x[i, ci[C_V + 2 * m + j]]
            z_eff[0, j] = u0
            z_eff[1, j] = 0.0
            z_eff[2, j] = 0.0
            z_eff[3, j] = par[P_ABAR] * u0
    for k in range(3):  # the causal derivative (an FIR filter)
        r = x[i, ci[C_BODY + k]]
        alpha[k] = z_deriv[0, k] + deriv_b[0] * r
        for j in range(taps - 2):
            z_deriv[j, k] = z_deriv[j + 1, k] + r * deriv_b[j + 1] - alpha[k] * 0.0
        z_deriv[taps - 2, k] = r * deriv_b[taps - 1] - alpha[k] * 0.0
    lagged = par[P_TAU_LAG] > 0.0
    lag_a = math.exp(-par[P_DT_TAU_LAG]) if lagged else 0.0
    for j in range(m):
        u = x[i, ci[C_V + 2 * m + j]]
        if lagged:
            yj = z_eff[0, j] + 0.0 * u
            z_eff[0, j] = (1.0 - lag_a) * u + lag_a * yj
            uf[j] = yj
        else:
            uf[j] = u
    for k in range(3):
        s = 0.0
        for j in range(m):
            s += uf[j] * g[k, j]
        y[k] = alpha[k] - par[P_OFF + k] - s
    lam, abar = par[P_LAM], par[P_ABAR]
    for j in range(m):
        info_inc, score_inc = 0.0, 0.0
        for k in range(3):
            c = g[k, j] * uf[j]
            info_inc += c * c * w[k]
            score_inc += c * w[k] * y[k]
        info = z_eff[1, j] + info_inc
        z_eff[1, j] = lam * info
        score = z_eff[2, j] + score_inc
        z_eff[2, j] = lam * score
        info = info + prior[j]
        feats[i, ci[F_EFF] + j] = max(0.0, 1.0 - (1.0 + score / info))
        u = x[i, ci[C_V + 2 * m + j]]
        ubar = z_eff[3, j] + (1.0 - abar) * u
        z_eff[3, j] = abar * ubar
        ratio[j] = trim[j] / max(abs(ubar), 1e-12)
    mid = _median(ratio, m, uf)  # (the lagged commands are used: their room sorts the ratios)
    for j in range(m):
        feats[i, ci[F_TRIM] + j] = max(0.0, 1.0 - ratio[j] / mid)


def _stages(feats, out, i, feat_idx, pca, pca_i, z, tv):
    """T², SPE and the ratio to the α-limits of each stage's variables of sample `i`'s features `feats[i]` (as
    `kernels.fused_numpy`: z scaled, t = z P, T² = Σ t²/λ, e = z − P t, SPE = Σ e²); `z`, `tv` scratch."""
    for s in range(pca_i.shape[0]):
        nv, a, off, foff = pca_i[s, 0], pca_i[s, 1], pca_i[s, 2], pca_i[s, 3]
        inv_eig = 2 * nv
        load = off + 2 * nv + a + 2  # the loadings, a rows of nv
        for j in range(nv):
            z[j] = (feats[i, feat_idx[foff + j]] - pca[off + j]) * pca[off + nv + j]
        t2 = 0.0
        for c in range(a):
            s_c = 0.0
            for j in range(nv):
                s_c += z[j] * pca[load + c * nv + j]
            tv[c] = s_c
            t2 += s_c * s_c * pca[off + inv_eig + c]
        spe = 0.0
        if a < nv:
            for j in range(nv):
                e = z[j]
                for c in range(a):
                    e -= tv[c] * pca[load + c * nv + j]
                spe += e * e
        lim_t2, lim_spe = pca[off + 2 * nv + a], pca[off + 2 * nv + a + 1]
        out[i, N_FLAGS + 3 * s] = t2
        out[i, N_FLAGS + 3 * s + 1] = spe
        out[i, N_FLAGS + 3 * s + 2] = max(t2 / lim_t2, spe / lim_spe if lim_spe > 0 else 0.0)


#: slots of the plausibility check's float state: the last sample's time, whether a last attitude and last
#: rates are held; then its runs, one per signal (`plausibility_key`): start (NaN: none), samples, found
Q_LAST_T, Q_HAS_ATT, Q_HAS_RATES = range(3)
N_Q = 3


def _run_check(q, key, t, active, starts, need, i, found_row, found_start):
    """One sample of one signal's run (`plausibility._Run.step` and `SignalCheck._check_one`)."""
    if not active:
        q[0, key] = math.nan
        q[1, key] = 0.0
        return
    if starts or q[0, key] != q[0, key]:
        q[0, key] = t
        q[1, key] = 0.0
    q[1, key] += 1.0
    if q[2, key] != 0.0 or q[1, key] < FROZEN_SAMPLES or t - q[0, key] < need - 1e-9:
        return
    q[2, key] = 1.0
    found_row[key] = i
    found_start[key] = q[0, key]


def plausibility_rows(x, feats, ci, repaired, m, has_rates, dt, qs, last, q, found_row, found_start):
    """The plausibility check (`SignalCheck`) of the first `m` airborne samples of `x`, one by one: the raw
    angles and body rates (`has_rates`) of `x`, the normalised commands of `feats`, measured where not
    `repaired`; `qs` (`N_Q`), `last` (2, 3: the last attitude and rates) and `q` (3, signals: each run's
    start, samples and whether found) carry across calls. Where a signal is found: its row into `found_row`
    and its run's start into `found_start`."""
    nm = ci[C_M]
    for i in range(m):
        ti = x[i, ci[C_T]]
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
            _run_check(q, h, ti, measured and finite, fresh or changed, FROZEN_S, i, found_row, found_start)
        c0 = ci[F_CMD]
        hi, lo = feats[i, c0], feats[i, c0]
        for j in range(1, nm):
            u = feats[i, c0 + j]
            if u > hi:
                hi = u
            if u < lo:
                lo = u
        _run_check(q, 2, ti, measured and nm > 1 and hi == lo, fresh, FROZEN_S, i, found_row, found_start)
        for j in range(nm):
            u = feats[i, c0 + j]
            _run_check(q, 3 + 2 * j, ti, measured and u <= PINNED_LOW, fresh, PINNED_S, i, found_row, found_start)
            _run_check(q, 4 + 2 * j, ti, measured and u >= PINNED_HIGH, fresh, PINNED_S, i, found_row, found_start)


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


