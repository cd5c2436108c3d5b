"""The causal scorer's per-sample arithmetic as plain loops over arrays: the gate and the flight condition
of every sample (`gate_rows`), and for the airborne samples of one segment the monitored angles, the
secondary variables, the effectiveness and trim recursions, the settling rule, the envelope, every
stage's T² and SPE and their ratios (`segment_rows`), with every state in a float array.

These functions hold no Python object, so numba compiles them as they are
(`quadfdd.flight.scoring.sample_core_compiled`, used by the scorer when numba is installed). The numpy
path they replace stays the reference and runs without numba: `SampleGate.kinds`, `SegmentStream`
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

from quadfdd.core import schema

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


def _median(values, m: int) -> float:
    """Median of values[:m] (a small copy sorted by insertion), as numpy's: the mean of the middle two."""
    buf = np.empty(m)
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


def _nan_median(values, m: int) -> float:
    for i in range(m):
        if values[i] != values[i]:
            return math.nan
    return _median(values, m)


def gate_rows(x, ci, need, min_throttle, present, kind, throttle, tilt, counts):
    """Per sample of `x` (n, columns of `CoreLayout.inputs`): `kind` 1 airborne and usable, 0 usable on the
    ground, -1 unusable (`SampleGate.kinds`), `throttle` the median motor voltage, `tilt` the commanded
    tilt; `counts` (unusable, no setpoint, grounded) incremented. `ci` holds the column indices
    (`CoreLayout.columns`), `need` the columns that must be finite, `present` which columns the samples have."""
    n = x.shape[0]
    m = ci[C_M]
    volts = np.empty(m)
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
        thr = _nan_median(volts, m)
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
        f = feats[i]
        for j in range(nf_in):
            f[j] = x[i, j]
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
            f[ci[F_ANG] + k] = a
        has_bat = ci[C_HAS_BAT] != 0
        bat = x[i, ci[C_BAT]]
        for j in range(m):
            v = x[i, ci[C_V + j]]
            f[ci[F_CMD] + j] = v / max(bat, 1e-9) if has_bat else math.nan
            if ci[C_HAS_VC] != 0:
                f[ci[F_DRIVE] + j] = v - x[i, ci[C_V + m + j]]
        for k in range(3):
            s = 0.0
            for j in range(m):
                s += x[i, ci[C_V + j]] * aero[j, k]
            f[ci[F_TAU_A] + k] = s
        if ci[C_RATE] >= 0:
            r, q, p = x[i, ci[C_RATE]], x[i, ci[C_RATE + 1]], x[i, ci[C_RATE + 2]]
            jxx, jyy, jzz = par[P_JXX], par[P_JYY], par[P_JZZ]
            f[ci[F_TAU_B]] = (jxx - jyy) * q * p
            f[ci[F_TAU_B] + 1] = (jzz - jxx) * r * p
            f[ci[F_TAU_B] + 2] = (jyy - jzz) * r * q
        if want_eff:
            _effectiveness(x, i, ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, f, alpha, uf,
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
        o = out[i]
        o[O_REACHED] = 1.0 if reached else 0.0
        o[O_INSIDE] = 1.0 if inside else 0.0
        o[O_SETTLING] = 1.0 if st[S_SET_DONE] == 0.0 else 0.0
        worst = max(abs(f[ci[F_ANG] + 1]), abs(f[ci[F_ANG] + 2]))
        o[O_LOST] = 1.0 if worst > par[P_LOST] else 0.0
        _stages(f, feat_idx, pca, pca_i, o, z, tv)


def _effectiveness(x, i, ci, par, g, w, prior, trim, deriv_b, deriv_zi, z_deriv, z_eff, st, f, alpha, uf, ratio, y,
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
        f[ci[F_EFF] + j] = max(0.0, 1.0 - (1.0 + score / info))
        u = x[i, ci[C_V + 2 * m + j]]
        ubar = z_eff[3, j] + (1.0 - abar) * u
        z_eff[3, j] = abar * ubar
        ratio[j] = trim[j] / max(abs(ubar), 1e-12)
    mid = _median(ratio, m)
    for j in range(m):
        f[ci[F_TRIM] + j] = max(0.0, 1.0 - ratio[j] / mid)


def _stages(f, feat_idx, pca, pca_i, o, z, tv):
    """T², SPE and the ratio to the α-limits of each stage's variables of one sample's features `f` (as
    `kernels.fused_numpy`: z scaled, t = z P, T² = Σ t²/λ, e = z − P t, SPE = Σ e²); `z`, `tv` scratch."""
    for s in range(pca_i.shape[0]):
        nv, a, off, foff = pca_i[s, 0], pca_i[s, 1], pca_i[s, 2], pca_i[s, 3]
        inv_eig = 2 * nv
        load = off + 2 * nv + a + 2  # the loadings, a rows of nv
        for j in range(nv):
            z[j] = (f[feat_idx[foff + j]] - pca[off + j]) * pca[off + nv + j]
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
        o[N_FLAGS + 3 * s] = t2
        o[N_FLAGS + 3 * s + 1] = spe
        o[N_FLAGS + 3 * s + 2] = max(t2 / lim_t2, spe / lim_spe if lim_spe > 0 else 0.0)


# ------------------------------------------------------------------------------------------- layout
class CoreLayout:
    """Where the scorer's columns, variables and parameters sit in the arrays of `gate_rows` and
    `segment_rows`, and the state those carry (`reset` for a new flight's scorer; `close_segment` when the
    vehicle is on the ground)."""

    def __init__(self, inputs, columns, need, params, aero, eff, stage_idx, pca, pca_i, n_features, required):
        self.inputs, self.columns, self.need, self.params, self.aero = inputs, columns, need, params, aero
        self.g, self.w, self.prior, self.trim, self.deriv_b, self.deriv_zi = eff
        self.stage_idx, self.pca, self.pca_i, self.n_features = stage_idx, pca, pca_i, n_features
        self.feat_idx = np.concatenate(list(stage_idx.values())).astype(np.int64)
        self.required = required  # input columns the stages read beside the gate's
        self.index = {c: j for j, c in enumerate(inputs)}
        self.state = np.zeros(N_SCALARS)
        self.z_deriv = np.zeros((max(self.deriv_b.size - 1, 1), 3))
        self.z_eff = np.zeros((4, int(columns[C_M])))
        self.counts = np.zeros(3, dtype=np.int64)

    @classmethod
    def build(cls, scorer) -> CoreLayout | None:
        """The layout of a `FlightScorer`'s model, or None when a stage reads a variable the loops do not compute."""
        model, fdd = scorer.model, scorer.fdd
        sec, m = fdd.secondary_, scorer.n_motors
        eff = sec.effectiveness_
        volts, commanded = schema.voltages(m), schema.commanded(m)
        rates = list(sec.rates_ or [])
        inputs = list(dict.fromkeys([schema.TIME, *schema.ANGLES, *schema.REFS, *rates, *schema.BODY_RATES,
                                     schema.BATTERY_V, schema.ARMED, schema.LANDED, *volts, *commanded,
                                     *(eff.commands_ if eff is not None else [])]))
        produced = {f"tau_a_{ax}": ("tau_a", k) for k, ax in enumerate(schema.AXES)}
        if sec.rates_ is not None:
            produced.update({f"tau_b_{ax}": ("tau_b", k) for k, ax in enumerate(schema.AXES)
                             if not (k == 0 and sec.drop_yaw_body)})
        produced.update({f"r_drive{j + 1}": ("drive", j) for j in range(m)})
        if eff is not None and eff.informative:
            produced.update({f"r_eff{j + 1}": ("eff", j) for j in range(m)})
        if eff is not None and sec.free_flight:
            produced.update({f"r_trim{j + 1}": ("trim", j) for j in range(m)})
        if set(produced) != set(sec.stream().streamable):
            return None  # the secondary stream computes a variable the loops do not: the reference scores
        produced.update({a: ("ang", k) for k, a in enumerate(schema.ANGLES)})
        names = [v for s in scorer.stages for v in fdd.variables_[s]]
        extra = [v for v in names if v not in produced and v not in inputs]
        inputs += list(dict.fromkeys(extra))
        index = {c: j for j, c in enumerate(inputs)}
        groups = {"ang": 3, "cmd": m, "tau_a": 3, "tau_b": 3, "drive": m, "eff": m, "trim": m}
        first, at = {}, len(inputs)
        for g_name, size in groups.items():
            first[g_name], at = at, at + size
        feature = {**{c: j for j, c in enumerate(inputs)},
                   **{v: first[g_name] + k for v, (g_name, k) in produced.items()}}
        stage_idx = {s: np.array([feature[v] for v in fdd.variables_[s]], dtype=np.int64) for s in scorer.stages}
        want_eff = any(produced.get(v, ("",))[0] in ("eff", "trim") for v in names)
        required = [*extra, *(commanded if any(produced.get(v, ("",))[0] == "drive" for v in names) else []),
                    *((schema.BODY_RATES + list(eff.commands_)) if want_eff else [])]
        ci = np.zeros(C_V + 3 * m, dtype=np.int64)
        ci[C_T] = index[schema.TIME]
        for k, (a, r) in enumerate(zip(schema.ANGLES, schema.REFS)):
            ci[C_ANG + k], ci[C_REF + k] = index[a], index[r]
            ci[C_ERROR + k] = {"raw": 0, "error": 1, "highpass": 2}[scorer.used[a]]
        ci[C_RATE:C_RATE + 3] = [index[r] for r in rates] if rates else -1
        ci[C_BODY:C_BODY + 3] = [index[r] for r in schema.BODY_RATES]
        ci[C_BAT], ci[C_ARMED], ci[C_LANDED] = index[schema.BATTERY_V], index[schema.ARMED], index[schema.LANDED]
        ci[C_M], ci[C_EFF] = m, int(want_eff)
        for g_name, slot in (("ang", F_ANG), ("cmd", F_CMD), ("tau_a", F_TAU_A), ("tau_b", F_TAU_B),
                             ("drive", F_DRIVE), ("eff", F_EFF), ("trim", F_TRIM)):
            ci[slot] = first[g_name]
        ci[C_V:C_V + m] = [index[v] for v in volts]
        ci[C_V + m:C_V + 2 * m] = [index[v] for v in commanded]
        if eff is not None:
            ci[C_V + 2 * m:C_V + 3 * m] = [index[c] for c in eff.commands_]
        need = np.array([index[c] for c in scorer.gate.need], dtype=np.int64)
        par = np.zeros(N_PARAMS)
        par[P_HEAD_TAU] = model.heading_tau
        par[P_SETTLE_S] = scorer.settle_s
        from quadfdd.flight.scoring.envelope import HOVER_HOLD_S
        from quadfdd.flight.scoring.judge import LOSS_OF_CONTROL_DEG

        par[P_HOLD_S], par[P_LOST] = HOVER_HOLD_S, math.radians(LOSS_OF_CONTROL_DEG)
        env = scorer.envelope
        if env is not None:
            b = env.bounds()
            par[P_HAS_ENV], par[P_MEDIAN], par[P_MARGIN] = 1.0, env.throttle_median, env.margin
            par[P_THR_LO], par[P_THR_HI], par[P_TILT_HI] = b["throttle"][0], b["throttle"][1], math.radians(b["tilt_deg"])
        p = sec.params_
        par[P_JXX], par[P_JYY], par[P_JZZ] = p.airframe.inertia
        from quadfdd.plant.prior import aero_input_matrix

        aero = np.ascontiguousarray(aero_input_matrix(p).T, dtype=float)
        eff_arrays = (np.zeros((3, m)), np.zeros(3), np.zeros(m), np.zeros(m), np.zeros(2), np.zeros(1))
        if want_eff:
            from scipy.signal import lfilter_zi

            from quadfdd.model.effectiveness import causal_derivative_filter

            dt = eff.dt_
            b_ = causal_derivative_filter(dt, eff.accel_window_s)
            par[P_TAU_LAG], par[P_DT_TAU_LAG] = eff.tau_, (dt / eff.tau_ if eff.tau_ > 0 else 0.0)
            par[P_LAM] = par[P_ABAR] = float(np.exp(-dt / eff.window_s))
            par[P_OFF:P_OFF + 3] = eff.offset_
            eff_arrays = (np.ascontiguousarray(eff.gain_[:, None] * eff.airframe.torque_matrix(1.0, 1.0)),
                          1.0 / eff.noise_**2, np.asarray(eff.prior_, dtype=float), np.asarray(eff.trim_, dtype=float),
                          np.asarray(b_, dtype=float), np.asarray(lfilter_zi(b_, [1.0]), dtype=float))
        pca, pca_i, off, foff = [], [], 0, 0
        for s in scorer.stages:
            mon = fdd.monitors_[s]
            a, nv = int(mon.n_components_), len(stage_idx[s])
            block = np.concatenate([mon.mean_, 1.0 / mon.scale_, 1.0 / mon.eigenvalues_[:a],
                                    [mon.t2_limit_, mon.spe_limit_], np.ascontiguousarray(mon.components_[:a]).ravel()])
            pca.append(block)
            pca_i.append([nv, a, off, foff])
            off, foff = off + block.size, foff + nv
        return cls(inputs, ci, need, par, aero, eff_arrays, stage_idx, np.concatenate(pca),
                   np.array(pca_i, dtype=np.int64), at, required)

    def pack(self, cols, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(the input matrix (n, inputs), which inputs the samples have) of a mapping column -> array."""
        x = np.empty((n, len(self.inputs)))
        present = np.zeros(len(self.inputs), dtype=np.int64)
        for j, c in enumerate(self.inputs):
            v = cols.get(c)
            if v is None:
                x[:, j] = np.nan
                continue
            present[j] = 1
            v = np.asarray(v)
            if v.dtype.kind in "biuf":
                x[:, j] = v
            else:  # flags a source does not know (None, NaN) are NaN: unknown
                x[:, j] = [np.nan if (e is None or (isinstance(e, float) and e != e)) else float(bool(e)) for e in v]
        self.present = present
        self.columns[C_HAS_BAT] = present[self.index[schema.BATTERY_V]]
        self.columns[C_HAS_VC] = int(all(present[self.index[c]] for c in schema.commanded(int(self.columns[C_M]))))
        return x, present

    def close_segment(self) -> None:
        """The vehicle is on the ground: the next airborne sample starts every filter afresh."""
        self.state[S_OPEN] = 0.0

