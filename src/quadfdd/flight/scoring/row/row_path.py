"""The single-row path of the flight scorer (`FlightScorer.update_row`, what `LiveMonitor` feeds): a live
sample written into a preallocated row and scored by one compiled call (`sample_row.score_row`) over two
buffers, with no Python when nothing happens at it.

`RowPath` packs every array of the sample core (`CoreLayout`) and of the rules' states (`FlightRules`)
into one float and one integer buffer and leaves those objects views of them: the chunk path
(`CoreLayout.slice`) and the row path read and carry the same state, so a flight may be fed either way,
in any mix. What a quiet row adds to the scorer's counts and times is kept in the buffers until the
scorer reads them (`flush`); a row where something happens (a rule speaks, a signal is found, control
is lost, an explanation falls due) is finished by the scorer in Python, as a chunk of one.
"""

from __future__ import annotations

import math
import operator
import struct

import numpy as np

from quadfdd.core import schema
from quadfdd.flight.scoring.loops.sample_segment import C_BAT, C_BODY, C_HAS_BAT, C_HAS_VC, C_M, C_T, N_FLAGS
from quadfdd.flight.scoring.row import sample_row as sr


class RowPath:
    """The buffers and the row of the single-row path of one scorer (module docstring).

    Parameters
    ----------
    layout : CoreLayout
        The scorer's core layout, its rules bound (`CoreLayout.bind_rules`).
    rules : FlightRules
    recent : RecentSamples
    need : list of str
        The columns the gate needs (`SampleGate.need`): a sample without one goes the general path (which
        says so).
    min_throttle, dt : float
    keep_series : bool
        Whether the scorer keeps every scored sample's statistics (then it finishes every airborne row).
    kernel : callable
        `sample_row.score_row`, compiled or plain.
    """

    def __init__(self, layout, rules, recent, need, min_throttle: float, dt: float, keep_series: bool, kernel):
        self.layout, self.rules, self.recent, self.kernel = layout, rules, recent, kernel
        self.inputs, self.need = list(layout.inputs), list(need)
        n_rules = len(rules.mean_rules)
        n_out = N_FLAGS + 3 * len(layout.stage_idx)
        scalars = np.zeros(sr.N_SC)
        scalars[[sr.SC_MIN_THROTTLE, sr.SC_FAST_LIMIT, sr.SC_FAST_SPAN, sr.SC_DT]] = (
            min_throttle, layout.fast_limit, rules.fast.span, dt)
        scalars[sr.SC_DUE], scalars[sr.SC_FIRST_T], scalars[sr.SC_LAST_T] = math.inf, math.nan, math.nan
        flags = np.zeros(sr.N_FL, dtype=np.int64)
        flags[[sr.FL_FAST_K, sr.FL_MOTOR_COL, sr.FL_HAS_MOTOR, sr.FL_SERIES, sr.FL_HELD]] = (
            rules.fast.k, layout.motor_col, int("motor" in layout.stage_idx), int(keep_series), recent._n)
        # (piece, its array now, the object and attribute left a view of it; None: the row path's own)
        floats = [(sr.PAR, layout, "params"), (sr.AERO, layout, "aero"), (sr.G, layout, "g"), (sr.W, layout, "w"),
                  (sr.PRIOR, layout, "prior"), (sr.TRIM, layout, "trim"), (sr.DERIV_B, layout, "deriv_b"),
                  (sr.DERIV_ZI, layout, "deriv_zi"), (sr.Z_DERIV, layout, "z_deriv"), (sr.Z_EFF, layout, "z_eff"),
                  (sr.STATE, layout, "state"), (sr.PCA, layout, "pca"), (sr.QS, layout, "qs"), (sr.LAST, layout, "last"),
                  (sr.Q, layout, "q"), (sr.FOUND_START, layout, "found_start"), (sr.FAST_STATE, rules.fast, "state"),
                  (sr.SPANS, rules, "spans"), (sr.NEEDS, rules, "needs"), (sr.LIMITS, rules, "limit_values"),
                  (sr.WINDOW_STATE, rules.windows, "state"), (sr.MEAN_STATES, rules, "states"),
                  (sr.PEAKS, rules, "peaks")]
        floats = [(k, getattr(o, a), o, a) for k, o, a in floats]
        floats += [(k, v, None, None) for k, v in (
            (sr.X, np.full((1, len(self.inputs)), np.nan)), (sr.THROTTLE, np.zeros(1)), (sr.TILT, np.zeros(1)),
            (sr.FEATS, np.zeros((1, layout.n_features))), (sr.OUT, np.zeros((1, n_out))), (sr.FAST_VALUE, np.zeros(1)),
            (sr.MEANS_IN, np.zeros((1, n_rules))), (sr.MEAN, np.zeros((1, n_rules))),
            (sr.MEAN_PEAK, np.zeros((1, n_rules))), (sr.FAST_CODE, np.zeros(1)), (sr.FAST_START, np.zeros(1)),
            (sr.FAST_PEAK, np.zeros(1)), (sr.SCALARS, scalars))]
        ints = [(sr.COLUMNS, layout, "columns"), (sr.NEED, layout, "need"), (sr.FEAT_IDX, layout, "feat_idx"),
                (sr.PCA_I, layout, "pca_i"), (sr.FOUND_ROW, layout, "found_row"), (sr.RULE_KIND, layout, "rule_kind"),
                (sr.GROUPS, layout, "groups"), (sr.GROUP_SIZE, layout, "group_size"), (sr.TALLY, layout, "tally"),
                (sr.GATE_COUNTS, layout, "counts"), (sr.VECTOR_IDX, layout, "vector_idx")]
        ints = [(k, getattr(o, a), o, a) for k, o, a in ints]
        ints += [(k, v, None, None) for k, v in (
            (sr.PRESENT, np.zeros(len(self.inputs), dtype=np.int64)), (sr.KIND, np.zeros(1, dtype=np.int64)),
            (sr.IDX, np.zeros(1, dtype=np.int64)), (sr.DELTAS, np.zeros(sr.N_D, dtype=np.int64)), (sr.FLAGS, flags))]
        self.F, fv = _pack(floats, np.float64, 0)
        self.I, iv = _pack(ints, np.int64, sr.TABLE)
        for k, (start, rows, cols) in {**fv, **iv}.items():
            self.I[3 * k:3 * k + 3] = start, rows, cols
        views = {k: _view(self.F, *fv[k]) for k in fv} | {k: _view(self.I, *iv[k]) for k in iv}
        for k, _, owner, attr in floats + ints:
            if owner is not None:
                setattr(owner, attr, views[k])
        self.x, self.feats, self.out = views[sr.X], views[sr.FEATS], views[sr.OUT]
        self.row = self.x[0]
        self._bytes = memoryview(self.row)  # (`_write` packs a sample's values into it)
        self.scalars, self.flags, self.deltas = views[sr.SCALARS], views[sr.FLAGS], views[sr.DELTAS]
        self.present, self.idx = views[sr.PRESENT], views[sr.IDX]
        self.fast = (views[sr.FAST_VALUE], views[sr.FAST_CODE], views[sr.FAST_START], views[sr.FAST_PEAK])
        self.means = (views[sr.MEAN], views[sr.MEAN_PEAK])
        self.B = np.zeros(2, dtype=np.bool_)  # the row's repaired flag, its scored flag
        self.scored = self.B[1:2]
        self.mean_code = np.zeros((1, n_rules), dtype=np.int8)
        recent.held = self.flags[sr.FL_HELD:sr.FL_HELD + 1]  # the recent samples' count, in the buffer
        self._width = len(layout.vector_idx)
        self._getter = None  # the present inputs' values of a sample (`learn`)
        #: rows the scorer finished in Python, or where its explainer acted (`benchmarks/live.py` reports them)
        self.finished = 0
        self.refresh()

    def load(self) -> None:
        """Compile the kernel for the row's arguments now (numba loads it from its cache), not at the first
        sample: a live monitor calls this at its start."""
        if hasattr(self.kernel, "py_func") and hasattr(self.kernel, "compile"):
            from numba import typeof

            self.kernel.compile(tuple(typeof(a) for a in self.args))

    # ------------------------------------------------------------------ the sample into the row
    def learn(self, sample) -> bool:
        """Which inputs the samples have (from `sample`); False when a column the model reads is missing
        (the general path says which)."""
        self._getter = None
        names = self.inputs
        present = np.array([c in sample for c in names], dtype=np.int64)
        if any(c not in sample for c in [*self.need, *self.layout.required]):
            return False
        lay = self.layout
        self.present[:] = present
        m = int(lay.columns[C_M])
        lay.columns[C_HAS_BAT] = present[lay.columns[C_BAT]]
        lay.columns[C_HAS_VC] = int(all(c in sample for c in schema.commanded(m)))
        self.flags[sr.FL_HAS_RATES] = int(all(present[lay.columns[C_BODY + k]] for k in range(3)))
        have = [c for c, p in zip(names, present) if p]
        self._absent = [c for c, p in zip(names, present) if not p]
        getter = operator.itemgetter(*have)
        self._getter = getter if len(have) > 1 else (lambda s: (getter(s),))
        # the present inputs' runs of consecutive columns: each packed as doubles straight into the row's bytes
        at = np.flatnonzero(present)
        cuts = [0, *(np.flatnonzero(np.diff(at) > 1) + 1), len(at)]
        self._runs = [(8 * int(at[a]), a, b, struct.Struct(f"@{b - a}d").pack_into) for a, b in zip(cuts, cuts[1:])]
        self.row[:] = np.nan
        return True

    def forget(self) -> None:
        """The general path ran (it sets which inputs its mapping has): learn them again at the next row."""
        self._getter = None

    def pack(self, sample) -> bool:
        """Write `sample` (column -> one number, flag or None) into the row; False: the general path scores
        it (a value that is no number, an array, text; a column the model reads is missing)."""
        getter = self._getter
        try:
            if getter is None or (self._absent and any(map(sample.__contains__, self._absent))):
                raise KeyError
            values = getter(sample)
        except KeyError:
            if not self.learn(sample):
                return False
            values = self._getter(sample)
        try:
            self._write(values)
        except (struct.error, TypeError, ValueError, OverflowError):  # None is unknown (NaN), as a chunk reads it
            try:
                self._write([math.nan if v is None else v for v in values])
            except (struct.error, TypeError, ValueError, OverflowError):  # text, an array: the general path
                return False
        repaired = sample.get(schema.REPAIRED, False)
        self.B[0] = True if repaired is None else bool(repaired)  # None is NaN, and NaN is true (as a chunk reads it)
        return True

    def _write(self, values) -> None:
        """The values (numbers or flags, in the order of the present inputs) into the row: a value that is no
        real number raises (both ways read a value as `float` does)."""
        runs = self._runs
        if len(runs) == 1:  # every input present, or the absent ones last (the usual cases)
            runs[0][3](self._bytes, runs[0][0], *values)
        else:
            for offset, a, b, pack in runs:
                pack(self._bytes, offset, *values[a:b])

    # ----------------------------------------------------------------------- the scorer's side
    def refresh(self, explainer=None, lost: bool = False) -> None:
        """The arguments of the next call (the rings and the recent samples may have grown), when the next
        explanation falls due, whether control was lost."""
        r, w = self.recent, self.rules.windows
        vectors = r.vectors if r.vectors is not None else np.empty((0, self._width))
        self.args = (self.F, self.I, self.B, self.mean_code, w.times, w.values, r.t, r.scored, vectors, r.ratio,
                     r.motor_ratio)
        if explainer is not None:
            due = explainer.next_due()
            self.scalars[sr.SC_DUE] = -math.inf if explainer.waiting else (math.inf if due is None else due)
        self.flags[sr.FL_LOST] = int(lost)

    def flush(self, counts):
        """Add what the quiet rows counted to `counts`, give the open episodes their peaks; returns the first
        and last airborne time of those rows (None: none airborne since the last flush)."""
        d, g = self.deltas, self.layout.counts
        if d.any():
            counts.seen += int(d[sr.D_SEEN])
            if d[sr.D_AIRBORNE]:
                counts.airborne += int(d[sr.D_AIRBORNE])
                counts.settling += int(d[sr.D_SETTLING])
                counts.repaired += int(d[sr.D_REPAIRED])
                counts.outside += int(d[sr.D_OUTSIDE])
                counts.scored += int(d[sr.D_SCORED])
                self.rules.sync_peaks()
            d[:] = 0
        if g.any():
            counts.unusable += int(g[0])
            counts.no_setpoint += int(g[1])
            counts.grounded += int(g[2])
            g[:] = 0
        sc = self.scalars
        if sc[sr.SC_LAST_T] != sc[sr.SC_LAST_T]:
            return None
        times = float(sc[sr.SC_FIRST_T]), float(sc[sr.SC_LAST_T])
        sc[sr.SC_FIRST_T] = sc[sr.SC_LAST_T] = math.nan
        return times

    def time(self) -> float:
        """The time of the row last scored."""
        return float(self.row[self.layout.columns[C_T]])

    def ruled(self):
        """The rules' outputs of the last airborne row, as `CoreLayout.slice` gives a chunk's."""
        ns = int(self.flags[sr.FL_NS])
        fast_value, code, start, peak = self.fast
        mean, mean_peak = self.means
        return (fast_value[:ns], code[:ns].astype(np.int8), start[:ns].copy(), peak[:ns].copy(), mean[:ns].copy(),
                self.mean_code[:ns].copy(), mean_peak[:ns].copy())


def _pack(pieces, dtype, first: int):
    """One buffer holding `pieces` (piece, array, ...) after `first` entries; piece -> (start, rows, cols)."""
    at, where = first, {}
    for k, v, *_ in pieces:
        where[k] = (at, len(v), -1) if v.ndim == 1 else (at, v.shape[0], v.shape[1])
        at += v.size
    buf = np.zeros(max(at, 1), dtype=dtype)
    for k, v, *_ in pieces:
        start = where[k][0]
        buf[start:start + v.size] = np.asarray(v, dtype=dtype).ravel()
    return buf, where


def _view(buf, start: int, rows: int, cols: int):
    if cols < 0:
        return buf[start:start + rows]
    return buf[start:start + rows * cols].reshape(rows, cols)
