"""One live sample through the sample core in one call (`score_row`): the gate, the airborne slice of one row
and, when nothing happens at it, what the scorer would do with it (the recent samples, the counts), so that
a sample where no rule speaks costs one compiled call and no Python.

Every array the core reads or carries sits in two buffers, one of floats and one of integers
(`quadfdd.flight.scoring.row.row_path.RowPath` packs them and leaves the scorer's objects views of them, so
that a chunk scored by `sample_core.slice_rows` and a row scored here carry the same state); a table at
the start of the integer buffer says where each piece starts and ends and, for a matrix, its columns. The
few arrays that grow (the mean rules' rings, the recent samples) come as arguments of their own. Plain
loops holding no Python object: `quadfdd.flight.scoring.loops.sample_core_compiled` compiles this function over
the compiled core, and run as it is it calls the plain loops.
"""

from __future__ import annotations

import math

from quadfdd.flight.scoring.loops.sample_core import gate_rows, slice_rows
from quadfdd.flight.scoring.loops.sample_segment import C_T, N_FLAGS, S_OPEN

#: the float pieces, in the float buffer: the core's parameters and states (`CoreLayout`), the rules'
#: states (`FlightRules`), the row and its outputs, then `SCALARS`
(PAR, AERO, G, W, PRIOR, TRIM, DERIV_B, DERIV_ZI, Z_DERIV, Z_EFF, STATE, PCA, QS, LAST, Q, FOUND_START, FAST_STATE,
 SPANS, NEEDS, LIMITS, WINDOW_STATE, MEAN_STATES, PEAKS, X, THROTTLE, TILT, FEATS, OUT, FAST_VALUE, MEANS_IN, MEAN,
 MEAN_PEAK, FAST_CODE, FAST_START, FAST_PEAK, SCALARS) = range(36)
N_FLOAT_PIECES = 36
#: the integer pieces, in the integer buffer after the table
(COLUMNS, NEED, PRESENT, FEAT_IDX, PCA_I, FOUND_ROW, RULE_KIND, GROUPS, GROUP_SIZE, TALLY, GATE_COUNTS, KIND, IDX,
 VECTOR_IDX, DELTAS, FLAGS) = range(N_FLOAT_PIECES, N_FLOAT_PIECES + 16)
N_PIECES = N_FLOAT_PIECES + 16
#: the table: per piece its first entry in its buffer, its length (a vector) or rows (a matrix), and its columns
TABLE = 3 * N_PIECES
#: slots of `SCALARS`: the gate's minimum throttle, the fast rule's limit and span, the period, when the next
#: explanation falls due (-inf: one is being computed, every sample asks; inf: none), the first and last
#: airborne time read here since the scorer last took them (NaN: none)
SC_MIN_THROTTLE, SC_FAST_LIMIT, SC_FAST_SPAN, SC_DT, SC_DUE, SC_FIRST_T, SC_LAST_T = range(7)
N_SC = 7
#: slots of `FLAGS`: the fast rule's samples, the motor stage's ratio column (`out`), whether the samples have
#: the body rates, whether there is a motor stage, whether control was lost (nothing more is scored), whether
#: the scorer keeps the series (every airborne row goes to it), the recent samples held, the row's stop and
#: scored samples (`slice_rows`)
FL_FAST_K, FL_MOTOR_COL, FL_HAS_RATES, FL_HAS_MOTOR, FL_LOST, FL_SERIES, FL_HELD, FL_STOP, FL_NS = range(9)
N_FL = 9
#: slots of `DELTAS`: what the rows scored here added to the scorer's counts since it last took them
D_SEEN, D_AIRBORNE, D_SETTLING, D_REPAIRED, D_OUTSIDE, D_SCORED = range(6)
N_D = 6
#: what `score_row` returns: nothing for the scorer to do; an airborne row the scorer must finish (a rule
#: spoke, a signal was found, control was lost, the recent samples are full); the mean rules' rings must grow
#: first (nothing was done); a quiet row at which an explanation falls due or is being computed (the scorer
#: asks its explainer, nothing else)
ROW_QUIET, ROW_LOUD, ROW_RESERVE, ROW_DUE = 0, 1, 2, 3


def _f1(F, I, k):
    a = I[3 * k]
    return F[a:a + I[3 * k + 1]]


def _f2(F, I, k):
    a, rows, cols = I[3 * k], I[3 * k + 1], I[3 * k + 2]
    return F[a:a + rows * cols].reshape((rows, cols))


def _i1(I, k):
    a = I[3 * k]
    return I[a:a + I[3 * k + 1]]


def _i2(I, k):
    a, rows, cols = I[3 * k], I[3 * k + 1], I[3 * k + 2]
    return I[a:a + rows * cols].reshape((rows, cols))


def score_row(F, I, B, mean_code, ring_t, ring_v, recent_t, recent_scored, recent_vectors, recent_ratio,
              recent_motor):
    """The row `X` of the float buffer `F` (the sample's inputs, ``B[0]`` whether it is repaired): `gate_rows`,
    then for an airborne row `slice_rows` (its scored flag into ``B[1]``, the mean rules' codes into
    `mean_code` (1, rules), their rings `ring_t`, `ring_v`); a quiet row's recent sample goes into the
    recent buffers at ``FLAGS[FL_HELD]`` and its counts into `DELTAS`. Returns `ROW_QUIET`, `ROW_LOUD` or
    `ROW_RESERVE` or `ROW_DUE`."""
    flags, sc = _i1(I, FLAGS), _f1(F, I, SCALARS)
    window_state = _f2(F, I, WINDOW_STATE)
    for r in range(window_state.shape[0]):
        if window_state[r, 1] + 1.0 > ring_t.shape[1]:
            return ROW_RESERVE
    x, ci, kind = _f2(F, I, X), _i1(I, COLUMNS), _i1(I, KIND)
    throttle, tilt = _f1(F, I, THROTTLE), _f1(F, I, TILT)
    deltas = _i1(I, DELTAS)
    gate_rows(x, ci, _i1(I, NEED), sc[SC_MIN_THROTTLE], _i1(I, PRESENT), kind, throttle, tilt, _i1(I, GATE_COUNTS))
    deltas[D_SEEN] += 1
    st = _f1(F, I, STATE)
    if kind[0] == 0:  # on the ground: the next airborne sample starts afresh
        st[S_OPEN] = 0.0
        return ROW_QUIET
    if kind[0] < 0 or flags[FL_LOST] != 0:
        return ROW_QUIET
    feats, out, tally = _f2(F, I, FEATS), _f2(F, I, OUT), _i1(I, TALLY)
    stop, ns, code, start, peak = slice_rows(
        x, B[0:1], ci, _f1(F, I, PAR), _f2(F, I, AERO), _f2(F, I, G), _f1(F, I, W), _f1(F, I, PRIOR), _f1(F, I, TRIM),
        _f1(F, I, DERIV_B), _f1(F, I, DERIV_ZI), _f2(F, I, Z_DERIV), _f2(F, I, Z_EFF), st, throttle, tilt,
        _i1(I, FEAT_IDX), _f1(F, I, PCA), _i2(I, PCA_I), feats, out, B[1:2], flags[FL_HAS_RATES] != 0, sc[SC_DT],
        _f1(F, I, QS), _f2(F, I, LAST), _f2(F, I, Q), _i1(I, FOUND_ROW), _f1(F, I, FOUND_START), sc[SC_FAST_LIMIT],
        flags[FL_MOTOR_COL], _i1(I, RULE_KIND), _i2(I, GROUPS), _i1(I, GROUP_SIZE), flags[FL_FAST_K], sc[SC_FAST_SPAN],
        _f1(F, I, FAST_STATE), _f1(F, I, SPANS), _f1(F, I, NEEDS), _f1(F, I, LIMITS), ring_t, ring_v, window_state,
        _f2(F, I, MEAN_STATES), _f2(F, I, PEAKS), _i1(I, IDX), _f1(F, I, FAST_VALUE), _f2(F, I, MEANS_IN),
        _f2(F, I, MEAN), mean_code, _f2(F, I, MEAN_PEAK), tally)
    flags[FL_STOP], flags[FL_NS] = stop, ns
    t = x[0, ci[C_T]]
    held = flags[FL_HELD]
    loud = stop < 1 or tally[4] != 0 or tally[5] != 0 or flags[FL_SERIES] != 0 or held >= recent_t.shape[0]
    if ns > 0:
        _f1(F, I, FAST_CODE)[0], _f1(F, I, FAST_START)[0], _f1(F, I, FAST_PEAK)[0] = code[0], start[0], peak[0]
        if code[0] != 0:
            loud = True
        for r in range(mean_code.shape[1]):
            if mean_code[0, r] != 0:
                loud = True
    if loud:
        return ROW_LOUD
    # nothing happened: what the scorer does with such a row (`RecentSamples.add`, the counts, the times)
    recent_t[held] = t
    recent_scored[held] = B[1]
    vector_idx = _i1(I, VECTOR_IDX)
    for j in range(vector_idx.shape[0]):
        recent_vectors[held, j] = feats[0, vector_idx[j]]
    recent_ratio[held] = out[0, N_FLAGS + 2]
    recent_motor[held] = out[0, flags[FL_MOTOR_COL]] if flags[FL_HAS_MOTOR] != 0 else math.nan
    flags[FL_HELD] = held + 1
    deltas[D_AIRBORNE] += 1
    deltas[D_SETTLING] += tally[0]
    deltas[D_REPAIRED] += tally[1]
    deltas[D_OUTSIDE] += tally[2]
    deltas[D_SCORED] += tally[3]
    if sc[SC_FIRST_T] != sc[SC_FIRST_T]:
        sc[SC_FIRST_T] = t
    sc[SC_LAST_T] = t
    return ROW_DUE if t >= sc[SC_DUE] else ROW_QUIET
