"""The flight condition a model was trained in, and the take-off transient: which samples of a flight
the causal scorer (`quadfdd.flight.scoring.scorer`) scores, and which rows training learns from."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from quadfdd.core import schema

#: a segment is scored once its median voltage has been near the training median this long (s)
HOVER_HOLD_S = 1.0


def condition(cols, n_motors: int) -> tuple[np.ndarray, np.ndarray]:
    """The flight condition of each sample: (median motor voltage in V, commanded tilt in rad).

    The motor "voltage" of a log is the normalised command times the battery voltage, so the median
    voltage follows the thrust as the battery sags (the normalised command rises); the median is robust
    to one motor working harder (a damaged propeller). The commanded tilt is the attitude setpoint's
    (the absolute tilt when the log has no setpoint). Both describe the manoeuvre, not the fault.
    """
    v = np.column_stack([np.asarray(cols[c], dtype=float) for c in schema.voltages(n_motors)])
    throttle = np.median(v, axis=1)
    if all(r in cols for r in schema.REFS[1:]):
        th, ph = np.asarray(cols["theta_ref"], dtype=float), np.asarray(cols["phi_ref"], dtype=float)
    else:
        th, ph = np.asarray(cols["theta"], dtype=float), np.asarray(cols["phi"], dtype=float)
    return throttle, np.hypot(th, ph)


@dataclass
class Envelope:
    """What the healthy training flight covered: bounds of the median motor voltage and the commanded tilt.

    A sample is inside when its median voltage lies within [median (1 − margin), hi (1 + margin)] (below
    it the vehicle descends: the landing, which training leaves out by the same margin) and its
    commanded tilt below hi_tilt (1 + 10 margin) + 0.5°, lo and hi the 0.5 % and 99.5 % quantiles of
    the training samples. A segment's scoring starts once its median voltage has come within `margin`
    of the training median (`reached`) for `HOVER_HOLD_S`: the end of the take-off climb, as the scorer sees it
    causally.
    """

    throttle_lo: float
    throttle_hi: float
    tilt_hi: float
    margin: float
    throttle_median: float = float("nan")

    @classmethod
    def fit(cls, cols, n_motors: int, margin: float) -> Envelope:
        throttle, tilt = condition(cols, n_motors)
        return cls(float(np.quantile(throttle, 0.005)), float(np.quantile(throttle, 0.995)),
                   float(np.quantile(tilt, 0.995)), float(margin), float(np.median(throttle)))

    def reached(self, throttle) -> np.ndarray:
        """Whether the median voltage is within `margin` of the training flight's median (hover reached)."""
        return np.abs(np.asarray(throttle) / self.throttle_median - 1.0) <= self.margin

    def bounds(self) -> dict:
        m = self.margin
        return {"throttle": [self.throttle_median * (1 - m), self.throttle_hi * (1 + m)],
                "tilt_deg": math.degrees(self.tilt_hi * (1 + 10 * m) + math.radians(0.5))}

    def inside(self, throttle, tilt) -> np.ndarray:
        b = self.bounds()
        return (throttle >= b["throttle"][0]) & (throttle <= b["throttle"][1]) & (tilt <= math.radians(b["tilt_deg"]))

    def miss(self, throttle, tilt, airborne) -> str:
        """Why a flight with median voltages `throttle` and commanded tilts `tilt` (rad) over its `airborne`
        samples left nothing inside the envelope to score: where the flight flew against where the model's
        training flew (another vehicle, payload, battery or manoeuvre), or "" when it flew inside."""
        throttle, tilt = np.asarray(throttle, dtype=float)[airborne], np.asarray(tilt, dtype=float)[airborne]
        throttle, tilt = throttle[np.isfinite(throttle)], tilt[np.isfinite(tilt)]
        if throttle.size == 0:
            return "it has no airborne sample (armed, not landed, above the minimum throttle)"
        b = self.bounds()
        med, near = float(np.median(throttle)), float(np.mean(self.reached(throttle)))
        said = []
        hover = (f"its training flights hovered at {self.throttle_median:.3g} V and {100 * near:.1f} % of its airborne "
                 f"samples came within {100 * self.margin:.0f} % of that")
        if not b["throttle"][0] <= med <= b["throttle"][1]:
            said.append(f"its airborne median motor voltage, {med:.3g} V, lies outside the model's {b['throttle'][0]:.3g}"
                        f"..{b['throttle'][1]:.3g} V ({hover})")
        elif near < 0.01:
            said.append(f"its airborne median motor voltage, {med:.3g} V, never came near the model's hover, so scoring "
                        f"never began ({hover})")
        over = float(np.mean(tilt > math.radians(b["tilt_deg"]))) if tilt.size else 0.0
        if over > 0.5:
            said.append(f"{100 * over:.0f} % of its airborne samples command more tilt than the model's "
                        f"{b['tilt_deg']:.1f} deg")
        if not said:
            return ""
        return "; ".join(said) + ": another vehicle, payload, battery or manoeuvre than the model's training flights"

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of the envelope (see `quadfdd.core.persist`): its bounds, no arrays."""
        return asdict(self), {}

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> Envelope:
        """Restore from `to_bundle`; refuses bounds that `fit` could not have written."""
        env = cls(**{k: float(meta[k]) for k in ("throttle_lo", "throttle_hi", "tilt_hi", "margin", "throttle_median")})
        if not (np.isfinite([env.throttle_lo, env.throttle_hi, env.tilt_hi, env.margin, env.throttle_median]).all()
                and 0 <= env.throttle_lo <= env.throttle_median <= env.throttle_hi and env.tilt_hi >= 0
                and 0 <= env.margin < 1):  # the margin a model option allows (`FlightFDD.envelope_margin`)
            raise ValueError(f"the envelope {meta} is not one fit could write")
        return env


class Settling:
    """The take-off transient of one airborne segment: its first `settle_s` seconds, and until the median
    motor voltage has stayed within the envelope's margin of the training median for `HOVER_HOLD_S`
    (the hover reached). The scorer and the training data pass through the same rule."""

    def __init__(self, settle_s: float):
        self.settle_s = settle_s
        self.start = self.near = None
        self.done = False

    def step(self, t: float, reached: bool) -> bool:
        """Whether the sample at `t` is still settling."""
        if self.start is None:
            self.start = t
        if not self.done:
            self.near = (self.near if self.near is not None else t) if reached else None
            self.done = (t >= self.start + self.settle_s and self.near is not None
                         and t - self.near >= HOVER_HOLD_S - 1e-9)
        return not self.done

    def steps(self, t, reached) -> np.ndarray:
        """`step` of each sample in turn; once settled, every later sample is (and changes nothing): no loop
        over them."""
        t, reached = np.asarray(t), np.asarray(reached)
        out = np.zeros(len(t), dtype=bool)
        for i in range(len(t)):
            if self.done and self.start is not None:
                break
            out[i] = self.step(float(t[i]), bool(reached[i]))
        return out

    @classmethod
    def mask(cls, t, reached, settle_s: float) -> np.ndarray:
        """Settling flags of one segment's samples."""
        return cls(settle_s).steps(t, reached)
