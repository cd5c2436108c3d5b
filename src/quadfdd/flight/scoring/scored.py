"""What the flight scorer keeps of its scored samples (`ScoredSeries`, for the report's charts) and what
scoring one airborne slice gave it (`Slice`), whichever path scored it."""

from __future__ import annotations

import numpy as np


class ScoredSeries:
    """Every scored sample's statistics, for the report's charts: time, the detection ratio (against the
    α-limits), the slow mean, the motor ratio, each stage's T² and SPE, the motor stage's variables."""

    def __init__(self, stages):
        self.stages = list(stages)
        self.data = {k: [] for k in ("t", "ratio", "slow", "motor_ratio", "motor_x")}
        self.data.update({f"{s}_{q}": [] for s in self.stages for q in ("t2", "spe")})

    def add(self, idx, t, ratio, slow, motor_ratio, stats, x) -> None:
        """The scored samples `idx` of a chunk."""
        d = self.data
        d["t"] += np.asarray(t[idx], dtype=float).tolist()
        d["ratio"] += np.asarray(ratio[idx], dtype=float).tolist()
        d["slow"] += np.asarray(slow, dtype=float).tolist()
        d["motor_ratio"] += (np.asarray(motor_ratio[idx], dtype=float).tolist() if motor_ratio is not None
                             else [float("nan")] * len(idx))
        for s in self.stages:
            d[f"{s}_t2"] += np.asarray(stats[s][0][idx], dtype=float).tolist()
            d[f"{s}_spe"] += np.asarray(stats[s][1][idx], dtype=float).tolist()
        if "motor" in x:
            d["motor_x"] += list(np.array(x["motor"][idx]))  # rows of one copy of the chunk


class Slice:
    """What scoring an airborne slice gave (`FlightScorer._scored`, `_scored_core`): times `t`, the row of a
    loss of control `stop` (n: none), `scored` (the samples read), the scored rows `idx`, the `slow` mean
    and the rules' `events` at them, the `tally` of the samples read before the stop (settling, repaired,
    outside, scored), the recent samples' row `vectors`, the detection `ratio` and `motor_ratio`;
    ``angles(i)`` the monitored angles of row i, ``statistics()`` each stage's (T², SPE) and variables."""

    __slots__ = ("t", "stop", "scored", "idx", "slow", "events", "tally", "vectors", "ratio", "motor_ratio", "angles",
                 "statistics")

    def __init__(self, t, stop, scored, idx, slow, events, tally, vectors, ratio, motor_ratio, angles, statistics):
        self.t, self.stop, self.scored, self.idx, self.slow, self.events = t, stop, scored, idx, slow, events
        self.tally, self.vectors, self.ratio, self.motor_ratio = tally, vectors, ratio, motor_ratio
        self.angles, self.statistics = angles, statistics
