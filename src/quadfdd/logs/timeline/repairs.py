"""What a reader repaired, row by row: the ``repaired`` column and ``meta["repairs"]`` of a `FlightLog`.

A row of the time base is **repaired** when some monitored value (angles, rates, setpoints, motor
commands, battery voltage, rotor speeds) was not measured near that time:

- *gap*: the row lies inside an interval between two finite samples of its stream longer than
  `GAP_PERIODS` times the stream's period (the median interval between its samples; when packets
  failed their CRC, the mean interval times the share that passed: `stream_period`); the value was
  interpolated across it;
- *nan*: the same, where the interval is a stretch of NaN / inf samples (held or interpolated over);
- *held*: the row lies more than one period before the stream's first finite sample or after its
  last (the value is held from the nearest one);
- *reordered*: the row lies next to a sample the reader put back in time order.

Each repair is also described by a dict ``{"kind", "stream", "start_s", "stop_s", "n", "note"}``
(``n`` counts samples, packets or intervals, as the note says); readers add their own (``crc``,
``time_reset``, ``time_wrap``, ``format_change``, ``reordered``).
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema

#: an interval between samples longer than this many periods is a gap bridged by interpolation
GAP_PERIODS = 2.0
#: intervals longer than this many medians are pauses, left out of a lossy stream's mean interval
PAUSE_PERIODS = 20.0
#: stamps this close (s) are the same instant (float rounding of µs clocks)
SAME_TIME_S = 1e-6
#: at most this many repairs of one kind and stream are listed one by one; more are summarised in one
MAX_LISTED = 5


def repair(kind: str, stream: str, start_s, stop_s, n: int, note: str) -> dict:
    """One entry of ``meta["repairs"]``."""
    return {"kind": kind, "stream": stream, "start_s": None if start_s is None else float(start_s),
            "stop_s": None if stop_s is None else float(stop_s), "n": int(n), "note": note}


def stream_period(t: np.ndarray, received_share: float = 1.0) -> float:
    """The sending period (s) of a stream with stamps `t`: its median interval; when packets were
    lost (`received_share` < 1), the mean interval (pauses of more than `PAUSE_PERIODS` medians left
    out) times the share received, which is the sending period whatever the loss (a stream that lost
    99 % of its packets arrives 100× slower than it was sent). NaN with fewer than two stamps."""
    d = np.diff(np.asarray(t, dtype=float))
    d = d[d > 0]
    if d.size == 0:
        return float("nan")
    median = float(np.median(d))
    share = min(max(float(received_share), 0.0), 1.0)
    if share >= 1.0:
        return median
    return float(np.mean(d[d <= PAUSE_PERIODS * median])) * share


def stream_repairs(source: str, t: np.ndarray, values: dict, grid: np.ndarray, *, received_share: float = 1.0,
                   suspect=None, ends: bool = True) -> tuple[np.ndarray, list[dict]]:
    """(rows of `grid` repaired for this stream, the repairs found) of one continuous stream.

    Parameters
    ----------
    source : str
        The stream's topic or message, named in the notes.
    t : ndarray of shape (n,)
        The stream's increasing sample times (s).
    values : dict of str -> ndarray of shape (n,)
        Its signals; a sample with any non-finite value is not a measurement.
    grid : ndarray of shape (m,)
        The time base.
    received_share : float
        Share of the log's packets that arrived intact (1 without CRC failures).
    suspect : ndarray of shape (n,), bool, optional
        Samples the reader put back in order: the rows next to them are repaired.
    ends : bool
        Check the rows before the first and after the last finite sample (held values).
    """
    t = np.asarray(t, dtype=float)
    grid = np.asarray(grid, dtype=float)
    mask = np.zeros(grid.size, dtype=bool)
    found: list[dict] = []
    if t.size == 0 or grid.size == 0:
        return mask, found
    finite = np.ones(t.size, dtype=bool)
    for v in values.values():
        finite &= np.isfinite(np.asarray(v, dtype=float))
    period = stream_period(t, received_share)
    found += _nan_runs(source, t, finite)
    tf = t[finite]
    if tf.size == 0:
        return mask, found
    if not np.isfinite(period) or period <= 0:
        period = float("inf")
    k = np.searchsorted(tf, grid, side="right") - 1
    inside = (k >= 0) & (k < tf.size - 1)
    lengths = np.diff(tf)
    long_interval = lengths > GAP_PERIODS * period * (1 + 1e-6)  # exactly two periods is one lost sample
    rows_in_long = np.zeros(grid.size, dtype=bool)
    rows_in_long[inside] = long_interval[k[inside]]
    # a row on the interval's first sample is measured there (to within the clocks' rounding)
    on_sample = np.zeros(grid.size, dtype=bool)
    on_sample[k >= 0] = np.abs(grid[k >= 0] - tf[k[k >= 0]]) <= SAME_TIME_S
    rows_in_long &= ~on_sample
    mask |= rows_in_long
    # a row between two finite samples with a NaN sample between them is bridged across it, not measured (as the
    # NaN note says), however short the interval: one sample set aside of a 10 Hz stream leaves no long interval
    nan_count = np.cumsum(~finite)
    pos = np.flatnonzero(finite)
    bridged = np.zeros(grid.size, dtype=bool)
    bridged[inside] = ((nan_count[pos[1:]] - nan_count[pos[:-1]]) > 0)[k[inside]]
    mask |= bridged & ~on_sample
    if rows_in_long.any():
        found += _gap_repairs(source, t, finite, tf, lengths, long_interval, k, rows_in_long, period, received_share)
    if ends:
        early = grid < tf[0] - period
        late = grid > tf[-1] + period
        mask |= early | late
        for rows, where in ((early, "before its first"), (late, "after its last")):
            if rows.any():
                a, b = float(grid[rows][0]), float(grid[rows][-1])
                found.append(repair("held", source, a, b, int(rows.sum()),
                                    f"{source}: {int(rows.sum())} row(s) from {a:.2f} to {b:.2f} s lie {where} "
                                    f"sample; its value is held there and the rows are marked repaired"))
    if suspect is not None:
        idx = np.flatnonzero(np.asarray(suspect, dtype=bool)[finite])
        if idx.size:
            touched = np.zeros(tf.size, dtype=bool)  # intervals k that end or start at a suspect sample
            touched[idx] = True
            touched[np.maximum(idx - 1, 0)] = True
            near = np.zeros(grid.size, dtype=bool)
            ok = k >= 0
            near[ok] = touched[np.minimum(k[ok], tf.size - 1)]
            mask |= near
            if near.any():
                found.append(repair("reordered", source, float(tf[idx[0]]), float(tf[idx[-1]]), int(idx.size),
                                    f"{source}: {idx.size} sample(s) from {tf[idx[0]]:.2f} to {tf[idx[-1]]:.2f} s were "
                                    f"written after later ones and put back in time order; {int(near.sum())} row(s) "
                                    "next to them are marked repaired"))
    return mask, found


def _nan_runs(source: str, t: np.ndarray, finite: np.ndarray) -> list[dict]:
    """A `nan` repair per run of non-finite samples (summarised past `MAX_LISTED`)."""
    if finite.all():
        return []
    edges = np.diff(np.r_[0, (~finite).astype(np.int8), 0])
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    n_bad = int((~finite).sum())
    if starts.size <= MAX_LISTED:
        return [repair("nan", source, t[a], t[b], b - a + 1,
                       f"{source}: {b - a + 1} sample(s) with NaN or infinite values from {t[a]:.2f} to {t[b]:.2f} s; "
                       "they are not measurements: the rows across them are marked repaired")
                for a, b in zip(starts, stops)]
    return [repair("nan", source, t[starts[0]], t[stops[-1]], n_bad,
                   f"{source}: {n_bad} sample(s) with NaN or infinite values in {starts.size} stretches from "
                   f"{t[starts[0]]:.2f} to {t[stops[-1]]:.2f} s; they are not measurements: the rows across them "
                   "are marked repaired")]


def _gap_repairs(source, t, finite, tf, lengths, long_interval, k, rows_in_long, period, received_share):
    """`gap` repairs for the long intervals between finite samples that hold rows and no NaN sample
    (those are `nan` repairs)."""
    with_rows = np.zeros(tf.size - 1, dtype=bool)
    with_rows[np.unique(k[rows_in_long])] = True
    # intervals that contain a NaN sample are NaN stretches, already described
    nan_count = np.cumsum(~finite)
    pos = np.flatnonzero(finite)
    nan_inside = (nan_count[pos[1:]] - nan_count[pos[:-1]]) > 0
    gaps = np.flatnonzero(long_interval & with_rows & ~nan_inside)
    if gaps.size == 0:
        return []
    why = (f"longer than {GAP_PERIODS:g}× its period ({period:.3g} s"
           + (f", its mean interval × the {received_share:.1%} of packets that passed their CRC" if received_share < 1
              else "") + ")")
    if gaps.size <= MAX_LISTED:
        return [repair("gap", source, tf[g], tf[g + 1], 1,
                       f"{source} has a gap of {lengths[g]:.3g} s from t = {tf[g]:.2f} s, {why}; the time base "
                       "interpolates across it and marks those rows repaired") for g in gaps]
    g = gaps[np.argmax(lengths[gaps])]
    return [repair("gap", source, tf[gaps[0]], tf[gaps[-1] + 1], gaps.size,
                   f"{source} has {gaps.size} gaps {why} between {tf[gaps[0]]:.2f} and {tf[gaps[-1] + 1]:.2f} s "
                   f"(longest {lengths[g]:.3g} s at {tf[g]:.2f} s); the time base interpolates across them and marks "
                   "those rows repaired")]


def merge_repairs(repairs: list[dict]) -> list[dict]:
    """`repairs` without repeats (the attitude and the rates of one message report the same ones)."""
    seen, out = set(), []
    for r in repairs:
        key = (r["kind"], r["stream"], r["start_s"], r["stop_s"], r["n"])
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def set_aside_unphysical(stream) -> str | None:
    """Replace by NaN the values of `stream` (a `quadfdd.logs.raw.Stream`) beyond any physical value of
    their signal (`quadfdd.core.schema.PHYSICAL_BOUNDS`: a damaged sample, never a measurement), in place; the
    time base then bridges them as it does NaN (a stretch longer than a gap is marked repaired). Returns the
    note, or None."""
    found = []
    for name, values in stream.values.items():
        bound = schema.physical_bound(name)
        if bound is None or stream.discrete:
            continue
        v = np.asarray(values, dtype=float)
        over = np.isfinite(v) & ~(np.abs(v) <= bound[1])
        if over.any():
            v = v.copy()
            v[over] = np.nan
            stream.values[name] = v
            found.append(f"{int(over.sum())} of {name} (|{name}| > {bound[1]:g})")
    if not found:
        return None
    return (f"{stream.source}: values beyond any physical one set aside as damaged and bridged as missing samples: "
            f"{', '.join(found)}")
