"""Where the flight scorer's columns, variables, parameters and states sit in the arrays of the compiled
sample core (`quadfdd.flight.scoring.loops.sample_core`): `CoreLayout`, built once per scorer from its model."""

from __future__ import annotations

import math
import sys
import weakref

import numpy as np

from quadfdd.core import schema
from quadfdd.fdd.motor_evidence import motor_groups
from quadfdd.flight.scoring.loops.sample_core import N_Q
from quadfdd.flight.scoring.loops.sample_segment import (
    C_ANG,
    C_ARMED,
    C_BAT,
    C_BODY,
    C_EFF,
    C_ERROR,
    C_HAS_BAT,
    C_HAS_VC,
    C_LANDED,
    C_M,
    C_RATE,
    C_REF,
    C_T,
    C_V,
    F_ANG,
    F_CMD,
    F_DRIVE,
    F_EFF,
    F_TAU_A,
    F_TAU_B,
    F_TRIM,
    N_FLAGS,
    N_PARAMS,
    N_SCALARS,
    P_ABAR,
    P_HAS_ENV,
    P_HEAD_TAU,
    P_HOLD_S,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_LAG_A,
    P_LAM,
    P_LOST,
    P_LOST_HOLD,
    P_MARGIN,
    P_MEDIAN,
    P_OFF,
    P_SETTLE_S,
    P_TAU_LAG,
    P_THR_HI,
    P_THR_LO,
    P_TILT_HI,
    S_OPEN,
)

#: rows of the scratch a layout keeps between chunks (a longer chunk grows it, up to `SCRATCH_ROWS`)
KEEP_ROWS = 4096
#: the most rows of scratch a layout keeps for the model's next flight (some 10 MB for a quadrotor's model): a longer
#: airborne slice gets arrays of its own, not kept after it (cutting it would tell a plausibility finding after the
#: rules' events of the rows before it, not before them as one call does)
SCRATCH_ROWS = 1 << 14
#: scratch sets a model keeps for its next flights (`CoreLayout.release`: one per flight scored at a time)
SPARE_SETS = 2
#: the scratch each fitted pipeline's finished flights left (`CoreLayout.release`), for its next flights
_SPARES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class CoreLayout:
    """Where the scorer's columns, variables and parameters sit in the arrays of `gate_rows` and
    `segment_rows`, and the state those carry (one flight's: `close_segment` when the vehicle is on the
    ground). The single-row path (`quadfdd.flight.scoring.row.row_path.RowPath`) may make
    these arrays views of its buffers: they are written in place, never replaced."""

    def __init__(self, inputs, columns, need, params, aero, eff, stage_idx, pca, pca_i, n_features, required):
        self.inputs, self.columns, self.need, self.params, self.aero = inputs, columns, need, params, aero
        self.g, self.w, self.prior, self.trim, self.deriv_b, self.deriv_zi = eff
        self.stage_idx, self.pca, self.pca_i, self.n_features = stage_idx, pca, pca_i, n_features
        self.feat_idx = np.concatenate(list(stage_idx.values())).astype(np.int64)
        m = int(columns[C_M])
        #: the columns of `features` in a recent sample's row vector: the angles, the commands, every stage's variables
        self.vector_idx = np.concatenate([np.arange(columns[F_ANG], columns[F_ANG] + 3),
                                          np.arange(columns[F_CMD], columns[F_CMD] + m), self.feat_idx]).astype(np.int64)
        self.required = required  # input columns the stages read beside the gate's
        self.index = {c: j for j, c in enumerate(inputs)}
        self._spare = []  # scratch the model's finished flights left (`release`), shared by its layouts (`_SPARES`)
        self.state = np.zeros(N_SCALARS)
        self.z_deriv = np.zeros((max(self.deriv_b.size - 1, 1), 3))
        self.z_eff = np.zeros((4, m))
        self.counts = np.zeros(3, dtype=np.int64)
        # the plausibility check's state (`sample_core.plausibility_rows`): one run per signal
        self.qs, self.last = np.full(N_Q, np.nan), np.zeros((2, 3))
        self.q = np.zeros((3, 3 + 2 * m))
        self.q[0] = np.nan
        self.found_row, self.found_start = np.full(3 + 2 * m, -1, dtype=np.int64), np.full(3 + 2 * m, np.nan)
        self._buf, self._size, self._views = None, 0, {}  # the per-chunk buffers (`buffers`), rows, views by rows
        self.tally = np.zeros(6, dtype=np.int64)  # what `slice_rows` counted in the last slice
        self._present = {}  # the columns a mapping has -> which inputs it has

    def bind_rules(self, rules, stages, motor_variables) -> None:
        """The flight's rules (`FlightRules`): which input each mean rule reads, each motor's own variables
        (`motor_groups` of the motor stage's `motor_variables`)."""
        self.rules = rules
        kinds, groups = [], []
        cols = self.stage_idx.get("motor", np.zeros(0, dtype=np.int64))
        by_motor = motor_groups(motor_variables) if rules.motors else {}
        for name, _ in rules.mean_rules:
            if name == "slow":
                kinds.append(0)
            elif name == "motor":
                kinds.append(1)
            else:
                kinds.append(2 + len(groups))
                groups.append([int(cols[j]) for j in by_motor[name]])
        width = max([len(g) for g in groups], default=1)
        self.rule_kind = np.array(kinds, dtype=np.int64)
        self.groups = np.array([g + [0] * (width - len(g)) for g in groups] or [[0]], dtype=np.int64)
        self.group_size = np.array([len(g) for g in groups] or [1], dtype=np.int64)
        self.motor_col = N_FLAGS + 3 * stages.index("motor") + 2 if "motor" in stages else 0
        self.fast_limit = float(rules.limits.fast)

    def buffers(self, n: int):
        """Per-chunk scratch of `n` rows: features, outputs, scored flags, scored rows, the rules' inputs and
        outputs (grown when short; the views of the last `n` kept, so that a live sample reuses them). Read
        before the next chunk: the next call writes over them."""
        if n > SCRATCH_ROWS:  # a long slice: its own arrays, not kept after it
            return self._allocate(n)
        if n > self._size:
            self._take(max(KEEP_ROWS, n))
        views = self._views.get(n)
        if views is None:
            views = tuple(b[:n] for b in self._buf)
            if n <= 8:
                self._views[n] = views
        return views

    def _take(self, rows: int) -> None:
        """Scratch of at least `rows` rows: a set another flight of the model left (`release`), else new. Fresh
        memory costs its first touch (the system maps each page then: about a third of scoring a short log)."""
        try:
            buf = self._spare.pop()  # (one call: atomic, several scorers of one model may run in threads)
        except IndexError:
            buf = None
        if buf is None or buf[0].shape[0] < rows or buf[5].shape[1] != len(self.rule_kind):
            buf = self._allocate(rows)
        self._buf, self._size, self._views = buf, buf[0].shape[0], {}

    def release(self) -> None:
        """The flight is over: its scratch is left to the model's next flight (at most `SPARE_SETS` kept)."""
        if self._size and len(self._spare) < SPARE_SETS:
            self._spare.append(self._buf)
        self._buf, self._size, self._views = None, 0, {}

    def _allocate(self, size: int):
        r = len(self.rule_kind)
        return (np.empty((size, self.n_features)), np.empty((size, N_FLAGS + 3 * len(self.stage_idx))),
                np.empty(size, dtype=np.bool_), np.empty(size, dtype=np.int64), np.empty(size), np.empty((size, r)),
                np.empty((size, r)), np.empty((size, r), dtype=np.int8), np.empty((size, r)))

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
        from quadfdd.flight.scoring.judge import LOSS_OF_CONTROL_DEG, LOSS_OF_CONTROL_HOLD_S

        par[P_HOLD_S], par[P_LOST] = HOVER_HOLD_S, math.radians(LOSS_OF_CONTROL_DEG)
        par[P_LOST_HOLD] = LOSS_OF_CONTROL_HOLD_S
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
            from quadfdd.model.effectiveness import causal_derivative_filter, fir_steady_state

            dt = eff.dt_
            b_ = causal_derivative_filter(dt, eff.accel_window_s)
            # the lag's share kept a sample, by the reference's own exp (`first_order_lag`: numpy's, whose last
            # digit may differ from the C library's that the compiled code would call)
            par[P_TAU_LAG], par[P_LAG_A] = eff.tau_, (float(np.exp(-dt / eff.tau_)) if eff.tau_ > 0 else 0.0)
            par[P_LAM] = par[P_ABAR] = float(np.exp(-dt / eff.window_s))
            par[P_OFF:P_OFF + 3] = eff.offset_
            eff_arrays = (np.ascontiguousarray(eff.gain_[:, None] * eff.airframe.torque_matrix(1.0, 1.0)),
                          1.0 / eff.noise_**2, np.asarray(eff.prior_, dtype=float), np.asarray(eff.trim_, dtype=float),
                          np.asarray(b_, dtype=float), fir_steady_state(b_))
        pca, pca_i, off, foff = [], [], 0, 0
        for s in scorer.stages:
            mon = fdd.monitors_[s]
            a, nv = int(mon.n_components_), len(stage_idx[s])
            block = np.concatenate([mon.mean_, 1.0 / mon.scale_, 1.0 / mon.eigenvalues_[:a],
                                    [mon.t2_limit_, mon.spe_limit_], np.ascontiguousarray(mon.components_[:a]).ravel()])
            pca.append(block)
            pca_i.append([nv, a, off, foff])
            off, foff = off + block.size, foff + nv
        layout = cls(inputs, ci, need, par, aero, eff_arrays, stage_idx, np.concatenate(pca),
                     np.array(pca_i, dtype=np.int64), at, required)
        layout._spare = _SPARES.setdefault(fdd, [])
        return layout

    def pack(self, cols, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(the input matrix (n, inputs), which inputs the samples have) of a mapping column -> array."""
        keys = tuple(cols)
        known = self._present.get(keys)
        if known is None:
            present = np.array([c in cols for c in self.inputs], dtype=np.int64)
            has_vc = int(all(present[self.index[c]] for c in schema.commanded(int(self.columns[C_M]))))
            known = (present, int(present[self.index[schema.BATTERY_V]]), has_vc)
            self._present[keys] = known
        if n == 1:  # whether the values are scalars of numbers (known per call: a mapping's types may change)
            known = (*known[:3], all(type(cols[c]) in _NUMBERS for c, p in zip(self.inputs, known[0]) if p))
        present = known[0]
        x = None
        if n == 1:  # a live sample: one conversion of its values (None -> NaN: unknown)
            try:
                if known[3]:  # scalars (`LiveMonitor`): numbers and flags, no text
                    x = np.array([[cols[c] if p else np.nan for c, p in zip(self.inputs, present)]], dtype=float)
                else:
                    x = np.array([[_first(cols[c]) if p else np.nan for c, p in zip(self.inputs, present)]],
                                 dtype=float)
            except (TypeError, ValueError):
                x = None
        if x is None:
            x = np.empty((n, len(self.inputs)))
            for j, c in enumerate(self.inputs):
                if not present[j]:
                    x[:, j] = np.nan
                    continue
                v = np.asarray(cols[c])
                if v.dtype.kind in "biuf":
                    x[:, j] = v
                else:  # flags a source does not know (None, NaN) are NaN: unknown
                    x[:, j] = [np.nan if (e is None or (isinstance(e, float) and e != e)) else float(bool(e))
                               for e in np.atleast_1d(v)]
        self.present = present
        self.columns[C_HAS_BAT], self.columns[C_HAS_VC] = known[1], known[2]
        return x, present

    def slice(self, kernels, x, repaired, throttle, tilt, dt: float, has_rates: bool):
        """`sample_core.slice_rows` of one airborne slice `x`: (features, per-sample outputs, scored flags, stop,
        scored rows, the rules' outputs (fast value, code, start, peak; mean, code, peak))."""
        n = x.shape[0]
        feats, out, scored, idx, fast_value, means_in, mean, mcode, mpeak = self.buffers(n)
        rules, w = self.rules, self.rules.windows
        w.reserve(n)
        f = rules.fast
        stop, ns, code, start, peak = kernels.slice_rows(
            x, repaired, self.columns, self.params, self.aero, self.g, self.w, self.prior, self.trim, self.deriv_b,
            self.deriv_zi, self.z_deriv, self.z_eff, self.state, throttle, tilt, self.feat_idx, self.pca, self.pca_i,
            feats, out, scored, has_rates, dt, self.qs, self.last, self.q, self.found_row, self.found_start,
            self.fast_limit, self.motor_col, self.rule_kind, self.groups, self.group_size, f.k, f.span, f.state,
            rules.spans, rules.needs, rules.limit_values, w.times, w.values, w.state, rules.states, rules.peaks, idx,
            fast_value, means_in, mean, mcode, mpeak, self.tally)
        return feats, out, scored, stop, idx[:ns], (fast_value[:ns], code, start, peak, mean[:ns], mcode[:ns], mpeak[:ns])

    def close_segment(self) -> None:
        """The vehicle is on the ground: the next airborne sample starts every filter afresh."""
        self.state[S_OPEN] = 0.0



#: the types a live sample's value may have to be converted as it is
_NUMBERS = frozenset({float, int, bool, np.float64, np.float32, np.int64, np.int32, np.bool_})


def _first(value):
    """The one value of a live sample's column (an array of one, or a scalar)."""
    v = value[0] if isinstance(value, np.ndarray) and value.ndim else value
    if isinstance(v, (str, bytes)):
        raise TypeError("a text value: read by the general path")
    return v


#: the two paths give the same numbers bit for bit (the reference sums in the core's order: `quadfdd.core.ordered`),
#: so the default chooses between them by speed alone, from what loading the core would cost this process now
#: against the ~2 µs a sample it saves (`benchmarks/flight_logs.py`, rows "a process's first flight", measure
#: both starts). The rule of renting skis: pay the slower path until it has cost what loading the core costs,
#: then load it; a process never pays more than twice what the better choice in hindsight would have. Without
#: numba running in the process yet (a model loaded from a file), loading numba and the core's cached code costs
#: ~0.35-0.4 s, a break-even near 195-205 k samples: the core once the process has scored this many ...
CORE_MIN_SAMPLES = 200_000
#: ... and with numba running already (a model fitted here: its calibration runs compiled) ~0.1 s (the core's
#: cached code, and collecting the objects its loading makes), a break-even near 50-57 k: from this many
CORE_WARM_MIN_SAMPLES = 50_000
#: the samples of the flights whose path the default chose in this process (their first chunks)
_chosen_samples = 0


def numba_running() -> bool:
    """Whether numba is imported in this process (and so, but for a rare process, already started)."""
    return "numba" in sys.modules


def core_loaded() -> bool:
    """Whether the compiled core's code is loaded in this process already (a flight scored by it before): then
    it costs nothing more to use."""
    compiled = sys.modules.get("quadfdd.flight.scoring.loops.sample_core_compiled")
    return compiled is not None and bool(compiled.slice_rows.signatures) and bool(compiled.gate_rows.signatures)


def core_pays(n: int) -> bool:
    """Whether the default scores a flight whose first chunk has `n` samples with the compiled core: when it is
    loaded already, or when, with this flight's, the flights this process has chosen a path for hold
    `CORE_MIN_SAMPLES` (`CORE_WARM_MIN_SAMPLES` with numba running), and numba is installed. A process scoring
    many short logs (a fleet) takes the core after its first few; a command scoring one short log never loads it."""
    global _chosen_samples
    _chosen_samples += int(n)
    if core_loaded():
        return True
    need = CORE_WARM_MIN_SAMPLES if numba_running() else CORE_MIN_SAMPLES
    return _chosen_samples >= need and compiled_core() is not None


def compiled_core():
    """The sample core's loops compiled (`quadfdd.flight.scoring.loops.sample_core_compiled`), or None without numba."""
    try:
        from quadfdd.flight.scoring.loops import sample_core_compiled
    except ImportError:
        return None
    return sample_core_compiled
