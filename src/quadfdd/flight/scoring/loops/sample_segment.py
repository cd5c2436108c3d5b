"""The airborne samples of one segment as plain loops over arrays (`segment_rows`): the monitored angles, the
secondary variables, the settling rule and the envelope in one pass over the samples, then the effectiveness
and trim recursions (`effectiveness_rows`) and every stage's T² and SPE and their ratios (`stage_rows`), each
a pass of its own over each block of `BLOCK_ROWS` samples of the slice; where each value sits in the arrays
(the slots below, filled by `quadfdd.flight.scoring.core_layout.CoreLayout`).

Each pass is one loop holding its state in float arrays, with no call per sample: numba compiles these
functions as they are (`quadfdd.flight.scoring.loops.sample_core_compiled`), and a helper called at every sample
with arrays for arguments costs more than its arithmetic there (each array counted in and out at each call).
The passes are separate because their recursions do not depend on each other within a slice (the
effectiveness reads the inputs alone, the stages the finished features), so each value is computed by the
same operations in the same order as in one loop; they run block by block, every recursion's state carried
from one block to the next, so any blocking gives the same numbers, bit for bit. The numpy path they replace
stays the reference: `SegmentStream` (`quadfdd.flight.model`), `EffectivenessStream`, `Settling`, `Envelope` and
`PCAMonitor.statistics`.
"""

from __future__ import annotations

import math

import numpy as np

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
#: whether the effectiveness filters started, the settling rule's start and "near" times and whether it is done,
#: the time the current run of errors beyond the loss-of-control limit began (`judge.LostControl`)
S_OPEN, S_HEAD_MEAN, S_HEAD_T, S_EFF, S_SET_START, S_SET_NEAR, S_SET_DONE, S_LOST_T = range(8)
N_SCALARS = 8
#: float parameters of `segment_rows` (`CoreLayout.params`)
(P_HEAD_TAU, P_LAG_A, P_LAM, P_ABAR, P_SETTLE_S, P_HOLD_S, P_MEDIAN, P_MARGIN, P_THR_LO, P_THR_HI, P_TILT_HI,
 P_HAS_ENV, P_JXX, P_JYY, P_JZZ, P_TAU_LAG, P_LOST, P_LOST_HOLD, P_OFF) = range(19)
N_PARAMS = P_OFF + 3
#: columns of `segment_rows`' per-sample outputs: reached, inside, settling, lost control, then (T², SPE,
#: ratio) of each stage
O_REACHED, O_INSIDE, O_SETTLING, O_LOST = range(4)
N_FLAGS = 4
#: rows `segment_rows` takes through its three passes at a time: a block's features stay in the processor's
#: cache from one pass to the next (a whole log's do not: 2 MB for 5,000 samples), and so do the stages' scratch
BLOCK_ROWS = 512


def median_rows(a, n: int, first: int, cols, m: int, nan_out: bool, out, buf) -> None:
    """The median of each of the first `n` rows of `a` over `m` of its columns into `out` (n), as numpy's (the
    mean of the middle two): the columns ``cols[first:first + m]``, or with `first` < 0 the `m` columns from
    ``-first - 1`` on; `nan_out`: NaN for a row holding a NaN (its order is then undefined); `buf` (m) scratch."""
    h = m // 2
    for r in range(n):
        nan = False
        for i in range(m):  # sorted by insertion into `buf`
            v = a[r, cols[first + i] if first >= 0 else -first - 1 + i]
            if v != v:
                nan = True
            j = i
            while j > 0 and buf[j - 1] > v:
                buf[j] = buf[j - 1]
                j -= 1
            buf[j] = v
        if nan and nan_out:
            out[r] = math.nan
        elif m % 2 == 1:
            out[r] = buf[h]
        else:
            out[r] = (buf[h - 1] + buf[h]) / 2.0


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
    has_bat, has_vc = ci[C_HAS_BAT] != 0, ci[C_HAS_VC] != 0
    f_ang, f_cmd, f_drive, f_tau_a, f_tau_b = ci[F_ANG], ci[F_CMD], ci[F_DRIVE], ci[F_TAU_A], ci[F_TAU_B]
    c_t, c_bat, c_rate = ci[C_T], ci[C_BAT], ci[C_RATE]
    jxx, jyy, jzz = par[P_JXX], par[P_JYY], par[P_JZZ]
    has_env = par[P_HAS_ENV] != 0.0
    for b0 in range(0, n, BLOCK_ROWS):
        b1 = min(n, b0 + BLOCK_ROWS)
        for i in range(b0, b1):
            t = x[i, c_t]
            if st[S_OPEN] == 0.0:
                st[S_OPEN] = 1.0
                st[S_HEAD_MEAN] = math.nan
                st[S_EFF] = 0.0
                st[S_SET_START] = math.nan
                st[S_SET_NEAR] = math.nan
                st[S_SET_DONE] = 0.0
                st[S_LOST_T] = math.nan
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
                feats[i, f_ang + k] = a
            bat = x[i, c_bat]
            for j in range(m):
                v = x[i, ci[C_V + j]]
                feats[i, f_cmd + j] = v / max(bat, 1e-9) if has_bat else math.nan
                if has_vc:
                    feats[i, f_drive + j] = v - x[i, ci[C_V + m + j]]
            for k in range(3):
                s = 0.0
                for j in range(m):
                    s += x[i, ci[C_V + j]] * aero[j, k]
                feats[i, f_tau_a + k] = s
            if c_rate >= 0:
                r, q, p = x[i, c_rate], x[i, c_rate + 1], x[i, c_rate + 2]
                feats[i, f_tau_b] = (jxx - jyy) * q * p
                feats[i, f_tau_b + 1] = (jzz - jxx) * r * p
                feats[i, f_tau_b + 2] = (jyy - jzz) * r * q
            # the take-off transient and the envelope (`Settling`, `Envelope`)
            thr = throttle[i]
            if has_env:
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
            worst = max(abs(feats[i, f_ang + 1]), abs(feats[i, f_ang + 2]))
            if worst > par[P_LOST]:  # beyond the limit: lost once held (`judge.LostControl`)
                if st[S_LOST_T] != st[S_LOST_T]:
                    st[S_LOST_T] = t
                out[i, O_LOST] = 1.0 if t - st[S_LOST_T] >= par[P_LOST_HOLD] - 1e-9 else 0.0
            else:
                st[S_LOST_T] = math.nan
                out[i, O_LOST] = 0.0
        if ci[C_EFF] != 0:
            effectiveness_rows(x[b0:b1], ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, feats[b0:b1])
        stage_rows(feats[b0:b1], out[b0:b1], feat_idx, pca, pca_i)


def effectiveness_rows(x, ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, feats):
    """`EffectivenessStream.update` of each sample of `x` in turn into the features r_eff, r_trim of `feats`
    (the trim's ratios held there until their median is known)."""
    n = x.shape[0]
    m = ci[C_M]
    taps = deriv_b.shape[0]
    c_u, f_eff, f_trim = C_V + 2 * m, ci[F_EFF], ci[F_TRIM]
    # one scratch for every temporary (an allocation costs as much as a sample's work when the slice is one
    # live sample): the derivative, the lagged commands, the residual torques, each axis' filter state (its
    # own rows: contiguous), the trim ratios' medians and their sorting buffer
    w3 = taps - 1
    scratch = np.empty(6 + 2 * m + 3 * w3 + n)
    alpha, y, uf, buf = scratch[0:3], scratch[3:6], scratch[6:6 + m], scratch[6 + m:6 + 2 * m]
    zd = scratch[6 + 2 * m:6 + 2 * m + 3 * w3].reshape((3, w3))
    mid = scratch[6 + 2 * m + 3 * w3:]
    if st[S_EFF] == 0.0:  # the filters start as if the first sample had held before
        st[S_EFF] = 1.0
        for k in range(3):
            r0 = x[0, ci[C_BODY + k]]
            for j in range(taps - 1):
                z_deriv[j, k] = deriv_zi[j] * r0
        for j in range(m):
            u0 = x[0, ci[c_u + j]]
            z_eff[0, j] = u0
            z_eff[1, j] = 0.0
            z_eff[2, j] = 0.0
            z_eff[3, j] = par[P_ABAR] * u0
    lagged = par[P_TAU_LAG] > 0.0
    lag_a = par[P_LAG_A] if lagged else 0.0
    lam, abar = par[P_LAM], par[P_ABAR]
    for k in range(3):
        for j in range(w3):
            zd[k, j] = z_deriv[j, k]
    for i in range(n):
        for k in range(3):  # the causal derivative (an FIR filter)
            r = x[i, ci[C_BODY + k]]
            zk = zd[k]
            ak = zk[0] + deriv_b[0] * r
            alpha[k] = ak
            for j in range(taps - 2):
                zk[j] = zk[j + 1] + r * deriv_b[j + 1] - ak * 0.0
            zk[taps - 2] = r * deriv_b[taps - 1] - ak * 0.0
        for j in range(m):
            u = x[i, ci[c_u + j]]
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
            feats[i, f_eff + j] = max(0.0, 1.0 - (1.0 + score / info))
            u = x[i, ci[c_u + j]]
            ubar = z_eff[3, j] + (1.0 - abar) * u
            z_eff[3, j] = abar * ubar
            feats[i, f_trim + j] = trim[j] / max(abs(ubar), 1e-12)
    for k in range(3):
        for j in range(w3):
            z_deriv[j, k] = zd[k, j]
    median_rows(feats, n, -f_trim - 1, ci, m, False, mid, buf)
    for i in range(n):
        for j in range(m):
            feats[i, f_trim + j] = max(0.0, 1.0 - feats[i, f_trim + j] / mid[i])


def stage_rows(feats, out, feat_idx, pca, pca_i):
    """T², SPE and the ratio to the α-limits of each stage's variables of every sample's features `feats` (as
    `kernels.fused_numpy`: z scaled, t = z P, T² = Σ t²/λ, e = z − P t, SPE = Σ e²) into `out`. Each sum runs
    over its terms in the same order as one sample's loops would, the samples side by side in the innermost
    loop (no sum waits on the one before: the processor computes several samples at once)."""
    n = feats.shape[0]
    width, comps = 1, 1
    for s in range(pca_i.shape[0]):
        width = max(width, pca_i[s, 0])
        comps = max(comps, pca_i[s, 1])
    scratch = np.empty((width + comps + 3, n))  # (one allocation: the scaled variables, the scores, T², SPE, e)
    z, tv = scratch[:width], scratch[width:width + comps]
    t2, spe, e = scratch[width + comps], scratch[width + comps + 1], scratch[width + comps + 2]
    for s in range(pca_i.shape[0]):
        nv, a, off, foff = pca_i[s, 0], pca_i[s, 1], pca_i[s, 2], pca_i[s, 3]
        inv_eig = off + 2 * nv
        load = off + 2 * nv + a + 2  # the loadings, a rows of nv
        lim_t2, lim_spe = pca[off + 2 * nv + a], pca[off + 2 * nv + a + 1]
        o = N_FLAGS + 3 * s
        for j in range(nv):
            zj = z[j]
            col, mu, sc = feat_idx[foff + j], pca[off + j], pca[off + nv + j]
            for i in range(n):
                zj[i] = (feats[i, col] - mu) * sc
        t2[:] = 0.0
        for c in range(a):
            tc = tv[c]
            tc[:] = 0.0
            for j in range(nv):
                zj = z[j]
                p = pca[load + c * nv + j]
                for i in range(n):
                    tc[i] += zj[i] * p
            w = pca[inv_eig + c]
            for i in range(n):
                t2[i] += tc[i] * tc[i] * w
        spe[:] = 0.0
        if a < nv:
            for j in range(nv):
                zj = z[j]
                for i in range(n):
                    e[i] = zj[i]
                for c in range(a):
                    tc = tv[c]
                    p = pca[load + c * nv + j]
                    for i in range(n):
                        e[i] -= tc[i] * p
                for i in range(n):
                    spe[i] += e[i] * e[i]
        for i in range(n):
            out[i, o] = t2[i]
            out[i, o + 1] = spe[i]
            out[i, o + 2] = max(t2[i] / lim_t2, spe[i] / lim_spe if lim_spe > 0 else 0.0)
