"""Select the analysable part of a flight log, and split it into training and scoring parts.

A **flight** is a maximal run of consecutive samples that are

- *armed*: the ``armed`` column is true (skipped with ``armed=False``);
- *airborne*: the mean normalised motor command, mean(V_i) / battery_v, is at least `min_throttle`
  (above ground idle), and the land detector, when the log has one (``landed``), says not landed.

Its first `skip_start` seconds (take-off, climb) are dropped. Within it, a sample is **steady** when
the tilt from level, arccos(cos(theta)·cos(phi)), is at most `max_tilt` and every body rate is at
most `max_rate` in magnitude. A flight is an analysable **segment** when it holds at least
`min_duration` seconds of steady samples.

Steadiness does not cut a segment short: a fault that upsets the vehicle must stay in the data to be
scored. It marks the samples fit for training (the ``steady`` column that `Segments.select` adds and
`split_train` uses).

Defaults (`quadfdd.logs.timeline.thresholds`): ``armed=True``, ``min_throttle=0.15``, ``max_tilt=30°``,
``max_rate=1.0 rad/s``, ``min_duration=5 s``, ``skip_start=2 s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.data.dataset import sample_period
from quadfdd.logs.conversions import tilt_angle
from quadfdd.logs.timeline.thresholds import MAX_RATE, MAX_TILT, MIN_DURATION, MIN_THROTTLE, SKIP_START

if TYPE_CHECKING:
    import pandas as pd

STEADY = "steady"


@dataclass(frozen=True)
class Segment:
    """One analysable flight.

    Attributes
    ----------
    start, stop : float
        First and last time (s, the frame's ``t``) of the segment, inclusive.
    steady_seconds : float
        Number of its steady samples × the sample interval (s); a fully steady segment of n samples
        gives n·dt, one interval more than ``stop - start``.
    n_samples : int
    repaired_seconds : float
        Number of its rows marked ``repaired`` by the reader × the sample interval (s).
    """

    start: float
    stop: float
    steady_seconds: float
    n_samples: int
    repaired_seconds: float = 0.0

    @property
    def duration(self) -> float:
        """stop - start (s)."""
        return self.stop - self.start


class Segments:
    """The analysable segments of one frame, with the masks that found them.

    Attributes
    ----------
    segments : list of Segment
        In time order.
    steady : ndarray of shape (n_samples,), bool
        Steady samples of the frame (everywhere, not only inside segments).
    flight : ndarray of shape (n_samples,), bool
        Armed and airborne samples.
    thresholds : dict
        The thresholds used.
    """

    def __init__(self, segments, steady, flight, thresholds):
        self.segments = list(segments)
        self.steady = steady
        self.flight = flight
        self.thresholds = thresholds

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self):
        return iter(self.segments)

    def __getitem__(self, i) -> Segment:
        return self.segments[i]

    @property
    def best(self) -> Segment:
        """The segment with the most steady flight."""
        return max(self.segments, key=lambda s: s.steady_seconds)

    def select(self, frame: pd.DataFrame, segment: Segment | None = None) -> pd.DataFrame:
        """Rows of `frame` inside `segment` (default `best`), with a bool ``steady`` column added.

        `frame` must be the frame the segments were found in.
        """
        if len(frame) != len(self.steady):
            raise QuadfddError(
                f"these segments were found in a frame of {len(self.steady)} rows, not {len(frame)}; "
                f"select from the same frame"
            )
        seg = segment or self.best
        t = frame[schema.TIME].to_numpy()
        inside = (t >= seg.start) & (t <= seg.stop)
        out = frame.loc[inside].copy()
        out[STEADY] = self.steady[inside]
        return out

    def to_dict(self) -> dict:
        """JSON-able description: thresholds and segments."""
        return {"thresholds": dict(self.thresholds),
                "segments": [{"start_s": round(s.start, 6), "stop_s": round(s.stop, 6),
                              "duration_s": round(s.duration, 6), "steady_s": round(s.steady_seconds, 6),
                              "n_samples": s.n_samples, "repaired_s": round(s.repaired_seconds, 6)} for s in self]}


def select_segment(frame: pd.DataFrame, *, armed: bool = True, min_throttle: float = MIN_THROTTLE,
                   max_tilt: float = MAX_TILT, max_rate: float = MAX_RATE, min_duration: float = MIN_DURATION,
                   skip_start: float = SKIP_START) -> Segments:
    """Find the armed, airborne flights of a log frame that hold enough steady flight.

    Parameters
    ----------
    frame : pandas.DataFrame
        A `FlightLog.frame`: needs ``t``, the angles, the body rates ``r, q, p``, ``V1..Vn``, ``battery_v`` and (with
        ``armed=True``) ``armed``; uses ``landed`` when present.
    armed : bool
        Require the armed flag.
    min_throttle : float
        Minimum mean normalised motor command (0..1) to count as airborne.
    max_tilt : float
        Maximum tilt from level (rad) of a steady sample.
    max_rate : float
        Maximum magnitude of each body rate (rad/s) of a steady sample.
    min_duration : float
        Minimum steady time (s) a segment must hold.
    skip_start : float
        Seconds dropped at the start of each flight.

    Returns
    -------
    Segments
        At least one segment.

    Raises
    ------
    QuadfddError
        No segment: the message names the threshold that failed and by how much.
    """
    thresholds = {"armed": bool(armed), "min_throttle": float(min_throttle), "max_tilt": float(max_tilt),
                  "max_rate": float(max_rate), "min_duration": float(min_duration),
                  "skip_start": float(skip_start)}
    _check_thresholds(thresholds)
    t = _column(frame, schema.TIME)
    if t.size < 2:
        raise QuadfddError(f"the frame has {t.size} rows; a segment needs at least two")
    dt = sample_period(t)
    throttle = _throttle(frame)
    is_armed = _column(frame, schema.ARMED).astype(bool) if armed else np.ones(t.size, dtype=bool)
    landed = frame[schema.LANDED].to_numpy(dtype=bool) if schema.LANDED in frame else np.zeros(t.size, bool)
    flight = is_armed & (throttle >= min_throttle) & ~landed
    tilt = tilt_angle(_column(frame, "theta"), _column(frame, "phi"))
    rate = np.max(np.abs(np.column_stack([_column(frame, c) for c in schema.BODY_RATES])), axis=1)
    steady = (tilt <= max_tilt) & (rate <= max_rate)

    runs = [(i0, i1) for i0, i1 in _runs(flight)]
    trimmed = []
    for i0, i1 in runs:
        j0 = i0 + int(np.searchsorted(t[i0:i1 + 1], t[i0] + skip_start - 1e-9))
        if j0 <= i1:
            trimmed.append((j0, i1))
    repaired = frame[schema.REPAIRED].to_numpy(dtype=bool) if schema.REPAIRED in frame else np.zeros(t.size, bool)
    found = [Segment(float(t[a]), float(t[b]), float(np.sum(steady[a:b + 1]) * dt), int(b - a + 1),
                     float(np.sum(repaired[a:b + 1]) * dt)) for a, b in trimmed]
    found = [s for s in found if s.steady_seconds >= min_duration - 1e-9]
    if not found:
        raise QuadfddError(_why_none(t, dt, is_armed, throttle, landed, flight, trimmed, tilt, rate, steady,
                                     thresholds, armed))
    return Segments(found, steady, flight, thresholds)


class Split(NamedTuple):
    """Training rows and scoring rows of one log."""

    train: pd.DataFrame
    score: pd.DataFrame


def split_train(frame: pd.DataFrame, train_seconds: float) -> Split:
    """Train on the first `train_seconds` of `frame` and score the rest.

    With a ``steady`` column (from `Segments.select`) only steady rows are kept for training; the
    scoring part keeps every row. A labelled frame must not train past its fault onset.

    Returns
    -------
    Split
        ``(train, score)`` data frames.
    """
    try:
        seconds = float(train_seconds)
    except (TypeError, ValueError):
        seconds = float("nan")
    if not (np.isfinite(seconds) and seconds > 0):
        raise QuadfddError(f"train_seconds must be a positive number, got {train_seconds!r}")
    t = _column(frame, schema.TIME)
    if t.size == 0:
        raise QuadfddError("the frame is empty; nothing to split")
    cut = t[0] + seconds
    if cut >= t[-1]:
        raise QuadfddError(
            f"its analysable flight lasts {t[-1] - t[0]:.1f} s: training on its first {seconds:g} s leaves nothing "
            "to score; train on fewer seconds (--train-seconds) or on healthy flights of the vehicle (--train)"
        )
    if schema.FAULT_ONSET in frame:
        onset = float(frame[schema.FAULT_ONSET].iloc[0])
        if np.isfinite(onset) and cut > onset:
            raise QuadfddError(
                f"the first {seconds:g} s reach past the fault onset at t = {onset:.2f} s "
                f"({onset - t[0]:.1f} s into the frame); train on fewer seconds"
            )
    early = t < cut
    train = frame.loc[early]
    if STEADY in frame:
        train = train.loc[train[STEADY].to_numpy(dtype=bool)]
    if train.empty:
        raise QuadfddError(f"no steady sample in the first {seconds:g} s; train on more seconds")
    return Split(train, frame.loc[~early])


def _check_thresholds(th: dict) -> None:
    for name in ("min_throttle", "max_tilt", "max_rate", "min_duration", "skip_start"):
        if not np.isfinite(th[name]) or th[name] < 0:
            raise QuadfddError(f"{name} must be a non-negative number, got {th[name]!r}")


def _column(frame: pd.DataFrame, name: str) -> np.ndarray:
    if name not in frame:
        raise QuadfddError(f"the frame has no {name!r} column, which segment selection needs; "
                           f"use a frame from quadfdd.logs.read.read_log")
    return frame[name].to_numpy()


def _throttle(frame: pd.DataFrame) -> np.ndarray:
    volts = [c for c in frame.columns if c.startswith("V") and c[1:].isdigit()]
    if not volts:
        raise QuadfddError("the frame has no motor voltage columns V1..Vn, which segment selection needs")
    battery = _column(frame, schema.BATTERY_V).astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = frame[volts].to_numpy(dtype=float).mean(axis=1) / battery
    return np.nan_to_num(u, nan=0.0)


def _runs(mask: np.ndarray):
    """(first, last) indices of each run of True in `mask`."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), stops.tolist()))


def _why_none(t, dt, is_armed, throttle, landed, flight, trimmed, tilt, rate, steady, th, armed) -> str:
    """Which threshold left no segment, and by how much."""
    if armed and not is_armed.any():
        return ("no analysable segment: the vehicle is never armed in this log, so it holds no flight (from Python, "
                "select_segment(frame, armed=False) ignores the arming record)")
    armed_s = is_armed.sum() * dt
    if not (is_armed & (throttle >= th["min_throttle"])).any():
        return (f"no analysable segment: armed for {armed_s:.1f} s but the mean motor command never reaches "
                f"min_throttle={th['min_throttle']:g} (highest while armed: {throttle[is_armed].max():.3f})")
    if not flight.any():
        return (f"no analysable segment: the land detector reports landed whenever the vehicle is armed "
                f"with throttle above {th['min_throttle']:g}")
    longest_flight = max((b - a + 1) * dt for a, b in _runs(flight))
    if not trimmed:
        return (f"no analysable segment: the longest flight lasts {longest_flight:.1f} s, all of it inside "
                f"skip_start={th['skip_start']:g} s")
    a, b = max(trimmed, key=lambda ab: np.sum(steady[ab[0]:ab[1] + 1]))
    span = slice(a, b + 1)
    steady_s = float(np.sum(steady[span]) * dt)
    tilt_ok = float(np.mean(tilt[span] <= th["max_tilt"]) * 100)
    rate_ok = float(np.mean(rate[span] <= th["max_rate"]) * 100)
    return (f"no analysable segment: the best flight ({t[a]:.1f}..{t[b]:.1f} s after skip_start) holds "
            f"{steady_s:.1f} s of steady flight, less than min_duration={th['min_duration']:g} s; tilt stayed "
            f"within max_tilt={np.degrees(th['max_tilt']):.0f}° for {tilt_ok:.0f} % of it (largest "
            f"{np.degrees(tilt[span].max()):.0f}°), rates within max_rate={th['max_rate']:g} rad/s for "
            f"{rate_ok:.0f} % (largest {rate[span].max():.2f} rad/s)")
