"""What the flight scorer keeps of its scored samples (`ScoredSeries`, for the report's charts) and what
scoring one airborne slice gave it (`Slice`), whichever path scored it."""

from __future__ import annotations

import numpy as np


class ScoredSeries:
    """Every scored sample's statistics, for the report's charts: time, the detection ratio (against the
    α-limits), the slow mean, the motor ratio, each stage's T² and SPE, the motor stage's variables. Kept as
    each chunk's arrays; `data` joins them (float arrays, ``motor_x`` one row a sample)."""

    def __init__(self, stages):
        self.stages = list(stages)
        self._keys = ("t", "ratio", "slow", "motor_ratio", *(f"{s}_{q}" for s in self.stages for q in ("t2", "spe")))
        self._chunks = {k: [] for k in (*self._keys, "motor_x")}

    def add(self, idx, t, ratio, slow, motor_ratio, stats, motor_x) -> None:
        """The scored samples `idx` of a chunk (copied: the chunk's arrays may be scratch the next one reuses;
        `motor_x`, the motor stage's variables, at those samples already, or None)."""
        c = self._chunks
        # (indexing by `idx` gives a new array: kept as it is, not copied twice)
        c["t"].append(np.asarray(t[idx], dtype=float))
        c["ratio"].append(np.asarray(ratio[idx], dtype=float))
        c["slow"].append(np.array(slow, dtype=float))
        c["motor_ratio"].append(np.asarray(motor_ratio[idx], dtype=float) if motor_ratio is not None
                                else np.full(len(idx), np.nan))
        for s in self.stages:
            c[f"{s}_t2"].append(np.asarray(stats[s][0][idx], dtype=float))
            c[f"{s}_spe"].append(np.asarray(stats[s][1][idx], dtype=float))
        if motor_x is not None:
            c["motor_x"].append(np.asarray(motor_x, dtype=float))

    @property
    def data(self) -> dict:
        """Every series so far as one array (key -> float array; ``motor_x``: (samples, the motor stage's
        variables), empty without a motor stage)."""
        out = {}
        for k, parts in self._chunks.items():
            if len(parts) != 1:  # joined once: the next read of an unchanged series is free
                parts[:] = [np.concatenate(parts) if parts else (np.empty((0, 0)) if k == "motor_x" else np.empty(0))]
            out[k] = parts[0]
        return out


class Slice:
    """What scoring an airborne slice gave (`FlightScorer._scored`, `_scored_core`): times `t`, the row of a
    loss of control `stop` (n: none), `scored` (the samples read), the scored rows `idx`, the `slow` mean
    and the rules' `events` at them, the `tally` of the samples read before the stop (settling, repaired,
    outside, scored), the recent samples' row `vectors` (with `vector_columns`: those columns of its rows), the
    detection `ratio` and `motor_ratio`;
    ``angles(i)`` the monitored angles of row i, ``statistics()`` each stage's (T², SPE) and the motor stage's
    variables at the scored rows (None without a motor stage)."""

    __slots__ = ("t", "stop", "scored", "idx", "slow", "events", "tally", "vectors", "ratio", "motor_ratio", "angles",
                 "statistics", "vector_columns")

    def __init__(self, t, stop, scored, idx, slow, events, tally, vectors, ratio, motor_ratio, angles, statistics,
                 vector_columns=None):
        self.t, self.stop, self.scored, self.idx, self.slow, self.events = t, stop, scored, idx, slow, events
        self.tally, self.vectors, self.ratio, self.motor_ratio = tally, vectors, ratio, motor_ratio
        self.angles, self.statistics, self.vector_columns = angles, statistics, vector_columns
