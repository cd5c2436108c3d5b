"""Between-flight variation of a held-out statistic, modelled explicitly: each training flight scored by
monitors of the others, an unusual flight named, and what a new flight will show.

`Calibrator` holds two held-out series of each stage's statistic for every 5 s block of the training
flights: the block scored by monitors fitted on every other row ("within": the rest of its own flight
included) and by monitors fitted on the *other flights* only ("across"). Their difference in level,

    b_f = mean log(across) − mean log(within)   over the blocks of flight f,

is how far the statistic rises because flight f was not in training: the flight-to-flight difference
(battery, payload, wind, a propeller remounted) a new flight will show. A hierarchical model of it:

- **The new flight**: b_new ~ N(m, τ²), m the mean of the usual flights' b_f (never below 0: a flight is
  not closer to a model it was left out of), τ their standard deviation, never below the floor τ₀.
- **The floor τ₀** is the offsets' own measurement error, not a tuning constant: each b_f is a mean over
  the flight's blocks, known to its standard error (the block-to-block spread of across − within over
  √blocks), and the flight-to-flight spread is not known more finely than one flight's offset is
  measured: two flights whose offsets agree by chance do not make the spread zero. What stretches of
  one flight differ by is already in the limits (the AR model of the within series).
- **One flight never sets the limits**: the limits come from m and τ (a mean and a spread over flights,
  with the bootstrap's sampling uncertainty), not from the largest level a held-out block reached;
  with N flights they are no wider than the N − 1 usual flights justify.
- **Unusual flight** (three training flights or more): flight f is unusual when its b_f lies beyond
  what the others show, b_f > m₋f + Z τ₋f √(1 + 1/n₋f) (`UNUSUAL_Z`, one-sided: the tail of a normal
  law at one in a thousand), in any stage. Here τ₋f is at least the standard deviation of the within
  series' block means (`BetweenFlights.block_sd`): a flight departs only when it differs from the others
  by more than stretches of one flight differ from each other, so two flights that happen to agree
  closely do not make a third unusual. The evidence names the variables whose mean moved most, in
  the other flights' standard deviations. With two flights nothing can tell which one is unusual: both
  stay, and their difference is in the limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: a flight whose level lies this many between-flight deviations beyond the others' is unusual (normal
#: one-sided tail 0.001; `benchmarks/flight_subsets.py --sensitivity` prints the verdicts against it)
UNUSUAL_Z = 3.09
#: variables named in an unusual flight's evidence
EVIDENCE_VARIABLES = 3


@dataclass
class BetweenFlights:
    """The between-flight model of one stage's held-out statistic.

    Attributes
    ----------
    offsets : dict flight -> float
        b_f of each training flight (log units).
    floor : float
        τ₀: the root-mean-square standard error of the offsets (log units).
    block_sd : float
        The within series' block-to-block standard deviation (log units): the least departure that
        makes a flight unusual, in units of `UNUSUAL_Z`.
    unusual : list
        Flights whose b_f lies beyond the others' (`UNUSUAL_Z`).
    """

    offsets: dict
    floor: float
    block_sd: float = 0.0
    unusual: list = field(default_factory=list)

    def usual(self) -> np.ndarray:
        return np.array([b for f, b in self.offsets.items() if f not in self.unusual], dtype=float)

    def mean_spread(self) -> tuple[float, float]:
        """(m, τ) of the new flight's offset from the usual flights' b_f."""
        return new_flight(self.usual(), self.floor)

    def to_dict(self) -> dict:
        m, tau = self.mean_spread()
        return {"offsets": {str(f): float(b) for f, b in self.offsets.items()}, "floor": float(self.floor),
                "block_sd": float(self.block_sd),
                "mean": m, "spread": tau, "unusual": [str(f) for f in self.unusual]}


def new_flight(offsets, floor: float) -> tuple[float, float]:
    """(m, τ) of a new flight's offset from a sample of flight offsets b_f: their mean (at least 0) and
    standard deviation (at least `floor`); no flight: (0, floor)."""
    b = np.asarray(offsets, dtype=float)
    if b.size == 0:
        return 0.0, float(floor)
    sd = float(np.std(b, ddof=1)) if b.size >= 2 else 0.0
    return max(float(np.mean(b)), 0.0), max(sd, float(floor))


def flight_offsets(within: list, across: list, block_flight) -> tuple[dict, dict]:
    """(b_f, its standard error) per flight: the across series' mean level minus the within series' over
    the flight's blocks (log units; each series is one block's log statistic), and the spread of the
    blocks' differences over √blocks."""
    out, se = {}, {}
    block_flight = np.asarray(block_flight)
    for f in np.unique(block_flight):
        idx = np.flatnonzero(block_flight == f)
        w = np.concatenate([within[i] for i in idx])
        a = np.concatenate([across[i] for i in idx])
        out[f] = float(np.mean(a) - np.mean(w))
        d = [float(np.mean(across[i]) - np.mean(within[i])) for i in idx]
        se[f] = float(np.std(d, ddof=1) / np.sqrt(len(d))) if len(d) >= 2 else 0.0
    return out, se


def block_sd(within: list) -> float:
    """The standard deviation of the within series' block means (log units; 0 for fewer than 2)."""
    means = [float(np.mean(y)) for y in within if len(y)]
    return float(np.std(means, ddof=1)) if len(means) >= 2 else 0.0


def unusual_flights(offsets: dict, floor: float, z: float | None = None) -> list:
    """Flights whose b_f lies beyond the others' by `z` (default `UNUSUAL_Z`) spreads (three flights or
    more), worst first."""
    z = UNUSUAL_Z if z is None else z
    if len(offsets) < 3:
        return []
    out = []
    for f, b in offsets.items():
        others = np.array([v for g, v in offsets.items() if g != f], dtype=float)
        m = float(np.mean(others))
        tau = max(float(np.std(others, ddof=1)), float(floor))
        excess = (b - m) / (tau * np.sqrt(1.0 + 1.0 / len(others)))
        if excess > z:
            out.append((excess, f))
    return [f for _, f in sorted(out, key=lambda e: -e[0])]


def model(within: list, across: list | None, block_flight, z: float | None = None) -> BetweenFlights:
    """The between-flight model of one stage from its held-out log series (`across` None: one flight)."""
    spread = block_sd(within)
    if across is None:
        return BetweenFlights({}, 0.0, spread)
    offsets, se = flight_offsets(within, across, block_flight)
    floor = float(np.sqrt(np.mean(np.square(list(se.values()))))) if se else 0.0
    return BetweenFlights(offsets, floor, spread, unusual_flights(offsets, max(floor, spread), z))


def departure_evidence(x: np.ndarray, names, flights, flight) -> list[tuple[str, float]]:
    """The variables whose mean over `flight`'s rows moved most from the other flights' (in the other
    flights' standard deviations), largest first: [(name, z), ...]."""
    flights = np.asarray(flights)
    mine, rest = x[flights == flight], x[flights != flight]
    if not len(mine) or len(rest) < 2:
        return []
    sd = np.std(rest, axis=0)
    z = (mine.mean(axis=0) - rest.mean(axis=0)) / np.where(sd > 0, sd, np.inf)
    order = np.argsort(-np.abs(z))[:EVIDENCE_VARIABLES]
    return [(str(names[j]), float(z[j])) for j in order if np.isfinite(z[j]) and z[j] != 0]
