"""One uniform time base for signals logged on their own clocks.

Continuous signals (angles, rates, commands, voltages, rotor speeds) are resampled by linear
interpolation; discrete ones (armed, landed, fault mode) take the previous value, so a state never
changes before the log says it did.

Damaged time stamps
-------------------
A damaged stamp (a flipped byte in a µs counter) lands far from its neighbours: a *jump* is a step
between consecutive stamps (in file order) longer than `JUMP_INTERVALS` median intervals. A run of
at most `OUTLIER_RUN` samples between jumps whose neighbours join up without it is an outlier and
is dropped (`plausible_order`); so is one at either end of the stream that is out of order or
farther from the rest than the rest's own span. A jump the following samples confirm (a logger
pause) is kept, and left out of the rate (`native_rate`). The grid is
bounded (`MAX_GRID_ROWS`, `MAX_SPAN_S`) so that what is left can never ask for unbounded memory.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core.errors import QuadfddError

#: a step between consecutive stamps longer than this many median intervals is a jump (monotone
#: data never loses a sample to it: only a run whose neighbours join up without it is dropped)
JUMP_INTERVALS = 20.0
#: the longest run of samples between jumps that counts as damaged stamps rather than data
OUTLIER_RUN = 3
#: streams shorter than this are not checked for outliers (their median interval means little)
MIN_CHECKED = 8
#: the most rows a time base may have (2 h at 250 Hz is 1.8 million)
MAX_GRID_ROWS = 2_000_000
#: the longest span a time base may cover (s)
MAX_SPAN_S = 48 * 3600.0


def native_rate(t: np.ndarray) -> float:
    """Mean sample rate (Hz) of increasing time stamps `t` (s): samples per second of logging.

    The mean, not the median interval, so that logger jitter (PX4 stamps at 44/52 ms for 20 Hz)
    does not bias it; jumps (steps longer than `JUMP_INTERVALS` median intervals: a logger pause)
    are left out, so that a pause does not lower the rate. 0 when fewer than two samples.
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2 or t[-1] <= t[0]:
        return 0.0
    d = np.diff(t)
    d = d[d > 0]
    regular = d[d <= JUMP_INTERVALS * np.median(d)]
    return float(regular.size / regular.sum())


def uniform_grid(start: float, stop: float, rate_hz: float) -> np.ndarray:
    """Times start, start + 1/rate, ... up to and including `stop` (s).

    Returns
    -------
    t : ndarray of shape (n,)

    Raises
    ------
    QuadfddError
        The span is longer than `MAX_SPAN_S` or the grid would hold more than `MAX_GRID_ROWS` rows.
    """
    span = stop - start
    if not np.isfinite(span) or span > MAX_SPAN_S:
        raise QuadfddError(f"the signals span {span:.6g} s, more than {MAX_SPAN_S / 3600:g} h: the log's time "
                           "stamps are corrupt")
    rows = np.floor(span * rate_hz + 1e-9) + 1
    if rows > MAX_GRID_ROWS:
        raise QuadfddError(f"a time base of {span:.6g} s at {rate_hz:g} Hz would hold {rows:.3g} rows, more than "
                           f"{MAX_GRID_ROWS:,}; give a lower rate (--rate / rate_hz)")
    return start + np.arange(max(int(rows), 0)) / rate_hz


def time_outliers(t: np.ndarray) -> np.ndarray:
    """Mask of the damaged stamps of `t` (s, in file order): non-finite, or outliers (module docstring).

    Returns
    -------
    mask : ndarray of shape (n,), bool
    """
    t = np.asarray(t, dtype=float)
    bad = ~np.isfinite(t)
    good = np.flatnonzero(~bad)
    if good.size < MIN_CHECKED:
        return bad
    tg = t[good]
    d = np.diff(tg)
    positive = d[d > 0]
    if positive.size == 0:
        return bad
    jump = JUMP_INTERVALS * float(np.median(positive))
    breaks = np.flatnonzero(np.abs(d) > jump)
    if breaks.size == 0:
        return bad
    starts = np.r_[0, breaks + 1]
    stops = np.r_[breaks + 1, tg.size]
    out = np.zeros(tg.size, dtype=bool)
    last_kept = None  # the last piece kept so far: a dropped run is judged against the data around it
    for p in range(starts.size):
        short = stops[p] - starts[p] <= OUTLIER_RUN
        before = None if last_kept is None else tg[stops[last_kept] - 1]
        after = tg[starts[p + 1]] if p + 1 < starts.size else None
        if short and before is not None and after is not None:
            drop = abs(after - before) <= jump
        elif short and before is None and after is not None:
            drop = _cut_off(tg[starts[p]], tg[starts[p + 1]:stops[p + 1]])
        elif short and after is None and before is not None:
            drop = _cut_off(tg[stops[p] - 1], tg[starts[last_kept]:stops[last_kept]])
        else:
            drop = False
        if drop:
            out[starts[p]:stops[p]] = True
        else:
            last_kept = p
    bad[good[out]] = True
    return bad


def _cut_off(end: float, body: np.ndarray) -> bool:
    """Whether a short run at one end of a stream, at time `end`, is damaged rather than data: the
    stream's `body` next to it is longer than the run, and the run lies inside the body's span (out
    of order) or farther from it than the body's own span (a far-off stamp; an early sample before
    a logger pause is kept)."""
    if body.size <= OUTLIER_RUN:
        return False
    lo, hi = body.min(), body.max()
    return lo <= end <= hi or min(abs(end - lo), abs(end - hi)) > hi - lo


def plausible_order(t: np.ndarray) -> tuple[np.ndarray, int]:
    """(indices of the samples kept, in time order, number of damaged stamps dropped).

    Damaged stamps (`time_outliers`) go first; of the rest, `increasing` keeps the first of each
    repeated stamp and drops samples that go back in time.
    """
    t = np.asarray(t, dtype=float)
    damaged = time_outliers(t)
    ok = np.flatnonzero(~damaged)
    return ok[increasing(t[ok])], int(damaged.sum())


def damaged_stamp_note(source: str, n: int) -> str:
    """The note for `n` samples of `source` dropped by `plausible_order`."""
    return (f"{source}: {n} sample(s) with a damaged time stamp (far from both neighbours, or not finite) "
            "dropped")


def increasing(t: np.ndarray) -> np.ndarray:
    """Indices that keep the first of each repeated time stamp and drop samples that go back in time."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.arange(0)
    running_max = np.maximum.accumulate(t)
    keep = np.ones(t.size, dtype=bool)
    keep[1:] = t[1:] > running_max[:-1]
    return np.flatnonzero(keep)


def last_state_per_time(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted times, indices) keeping, of samples sharing a time stamp, the last one: the state then."""
    t = np.asarray(t, dtype=float)
    order = np.argsort(t, kind="stable")
    ts = t[order]
    keep = np.ones(ts.size, dtype=bool)
    keep[:-1] = ts[1:] != ts[:-1]
    return ts[keep], order[keep]


def resample_linear(t_src: np.ndarray, values: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of `values` (shape (n_src,)) onto `t_new`, ignoring NaN samples.

    Outside the source span the first / last finite value is held (``numpy.interp``); a source
    with no finite value gives NaN.
    """
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return np.full(len(t_new), np.nan)
    return np.interp(t_new, np.asarray(t_src, dtype=float)[ok], v[ok])


def resample_previous(t_src: np.ndarray, values: np.ndarray, t_new: np.ndarray, initial) -> np.ndarray:
    """Previous-value (zero-order hold) resampling: each new time takes the last source value at or before it.

    Times before the first source sample take `initial`.
    """
    v = np.asarray(values)
    idx = np.searchsorted(np.asarray(t_src, dtype=float), t_new, side="right") - 1
    dtype = np.result_type(v.dtype, np.asarray(initial).dtype) if v.size else np.asarray(initial).dtype
    out = np.full(len(t_new), initial, dtype=dtype)
    ok = idx >= 0
    out[ok] = v[idx[ok]]
    return out


#: the spans (s) at which a clock counter wraps: uint32 µs, uint16 ms, uint32 ms
WRAP_MODULI_S = (2**32 * 1e-6, 2**16 * 1e-3, 2**32 * 1e-3)
#: a reset's later part is placed this many periods (of the slowest stream) after the earlier part
RESET_JOIN_PERIODS = 3.0
#: a drop of events' stamps (not periodic) longer than this (s) is a clock reset
EVENT_RESET_S = 1.0


def clock_jumps(t: np.ndarray, min_drop: float | None = None) -> list[int]:
    """Positions i where the stamps `t` (s, file order) go back by more than `JUMP_INTERVALS` periods
    and the samples from i on confirm it (more than `OUTLIER_RUN` of them before the next jump): a
    clock that was reset or wrapped, not a damaged stamp. With `min_drop` (s, for events, which are
    not periodic): every drop longer than it."""
    t = np.asarray(t, dtype=float)
    if min_drop is not None:  # events: any long drop
        return [int(j + 1) for j in np.flatnonzero(np.diff(t) < -min_drop)]
    if t.size < MIN_CHECKED:
        return []
    d = np.diff(t)
    positive = d[d > 0]
    if positive.size == 0:
        return []
    drop = JUMP_INTERVALS * float(np.median(positive))
    big = np.flatnonzero(np.abs(d) > drop)  # every jump, forward or back, bounds a run
    out = []
    for k, j in enumerate(big):
        if d[j] >= 0:
            continue
        nxt = big[k + 1] if k + 1 < big.size else t.size - 1
        prev = big[k - 1] if k > 0 else -1
        # both sides longer than an outlier run: a short run between jumps is damaged stamps instead
        if nxt - j > OUTLIER_RUN and j - prev > OUTLIER_RUN:
            out.append(int(j + 1))
    return out


def unwrap_clocks(stamps: dict, periodic: dict | None = None, positions: dict | None = None) -> tuple[dict, list[tuple]]:
    """Stamps (s, file order) of several streams of one clock with its resets and wraps undone.

    A drop that a counter's wrap explains (`WRAP_MODULI_S`, to within a few periods) adds the
    counter's span; any other confirmed drop (`clock_jumps`) is a reset (a reboot, a clock set back):
    the samples after it are placed `RESET_JOIN_PERIODS` periods of the slowest stream after the
    latest sample before it, the same shift for every stream (the j-th reset of each).

    Parameters
    ----------
    stamps : dict of str -> ndarray
        Stream name -> stamps (s) in file order.
    periodic : dict of str -> bool, optional
        Whether each stream is sampled periodically (events are not: a drop of more than
        `EVENT_RESET_S` counts for them); default all.
    positions : dict of str -> ndarray, optional
        Each sample's position in the file (byte offset, packet number): then an event stream, whose
        few stamps cannot show a reset (a landing 30 s after a clock set back 30 s looks in order),
        takes the shifts of the periodic streams' resets and wraps that come before it in the file.

    Returns
    -------
    stamps : dict of str -> ndarray
        The corrected stamps (the same arrays where nothing changed).
    events : list of (kind, name, position, before_s, after_s, shift_s)
        ``kind`` is ``"time_wrap"`` or ``"time_reset"``, in the stream's own file-order positions.
    """
    periodic = periodic or {}
    if positions is not None and any(not periodic.get(n, True) for n in stamps):
        return _unwrap_by_position(stamps, periodic, positions)
    jumps, periods = {}, {}
    for name, t in stamps.items():
        t = np.asarray(t, dtype=float)
        is_periodic = periodic.get(name, True)
        jumps[name] = clock_jumps(t, None if is_periodic else EVENT_RESET_S)
        d = np.diff(t)
        d = d[d > 0]
        if is_periodic and d.size:
            periods[name] = float(np.median(d))
    if not any(jumps.values()):
        return stamps, []
    join = RESET_JOIN_PERIODS * max(periods.values(), default=0.1)
    kinds = {}
    for name, positions in jumps.items():
        t = np.asarray(stamps[name], dtype=float)
        tol = JUMP_INTERVALS * periods.get(name, EVENT_RESET_S)
        kinds[name] = [next((m for m in WRAP_MODULI_S if 0 < t[i] + m - t[i - 1] <= tol), None) for i in positions]
    # the j-th reset of every stream gets one shift: the largest it needs to come after everything before it
    shifts: dict[int, float] = {}
    for name, positions in jumps.items():
        t = np.asarray(stamps[name], dtype=float)
        resets = [i for i, m in zip(positions, kinds[name]) if m is None]
        for j, i in enumerate(resets):
            shifts[j] = max(shifts.get(j, -np.inf), float(np.max(t[:i]) - t[i] + join))
    out, events = {}, []
    for name, positions in jumps.items():
        t = np.array(stamps[name], dtype=float)
        if not positions:
            out[name] = stamps[name]
            continue
        j = 0
        for i, m in zip(positions, kinds[name]):
            before, after = float(np.max(t[:i])), float(t[i])
            shift = m if m is not None else shifts[j]
            j += m is None
            t[i:] += shift
            events.append(("time_wrap" if m is not None else "time_reset", name, i, before, after, shift))
        out[name] = t
    return out, events


def _unwrap_by_position(stamps: dict, periodic: dict, positions: dict) -> tuple[dict, list[tuple]]:
    """`unwrap_clocks` of the periodic streams; each event stream shifted by the shifts of the periodic
    streams' clock events (the j-th of each, at the earliest file position any of them has it) that
    come before each of its samples in the file."""
    regular = {n: t for n, t in stamps.items() if periodic.get(n, True)}
    out, events = unwrap_clocks(regular)
    boundaries: dict[int, tuple[float, float]] = {}  # j -> (file position, shift)
    for name in regular:
        own = [e for e in events if e[1] == name]
        for j, (_, _, i, _, _, shift) in enumerate(own):
            at = float(np.asarray(positions[name])[i])
            if j not in boundaries or at < boundaries[j][0]:
                boundaries[j] = (at, shift)
    for name, t in stamps.items():
        if name in regular:
            continue
        where = np.asarray(positions[name], dtype=float)
        shift = np.zeros(where.size)
        for at, step in boundaries.values():
            shift[where >= at] += step
        out[name] = np.asarray(t, dtype=float) + shift if shift.any() else t
    return out, events


def clock_note(kind: str, name: str, before: float, after: float, shift: float, origin: float = 0.0) -> str:
    """The note of one `unwrap_clocks` event; times shown relative to `origin` (s)."""
    if kind == "time_wrap":
        return (f"{name}: the time stamps wrap around at {before - origin:.2f} s (a counter of {shift:.6g} s "
                f"overflows); unwrapped, the samples after it continue in order")
    return (f"{name}: the time stamps go back from {before - origin:.2f} s to {after - origin:.2f} s (the clock was "
            f"reset: a reboot or a clock set back); the samples after it are placed after the earlier ones, "
            f"{shift:.3f} s later, so their time relative to the earlier part is a guess and the rows across the "
            "join are marked repaired")
