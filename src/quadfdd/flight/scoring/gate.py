"""Which samples of a flight the causal scorer may read (`SampleGate`): step 1 of
`quadfdd.flight.scoring.scorer`, the numpy reference of the compiled `sample_core.gate_rows`."""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.flight.scoring.envelope import condition
from quadfdd.flight.scoring.verdict import Counts


class SampleGate:
    """Which samples of a flight the scorer may read: every value it reads finite, the setpoints of the
    angles scored as tracking errors present, the vehicle airborne (armed, not landed, above the model's
    minimum throttle); counts the others in `counts`."""

    def __init__(self, need: list, refs: list, n_motors: int, min_throttle: float, counts: Counts):
        self.need, self.refs, self.n_motors, self.min_throttle = need, refs, n_motors, min_throttle
        self.counts = counts

    def check(self, cols) -> None:
        missing = [c for c in self.need if c not in cols]
        if missing:
            raise QuadfddError(f"the samples lack the column(s) {', '.join(missing)} the model reads")

    def kinds(self, cols, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per sample: 1 airborne and usable, 0 usable on the ground, -1 unusable; with the throttle and
        the commanded tilt (`condition`)."""
        usable = np.ones(n, dtype=bool)
        for c in self.need + ([schema.BATTERY_V] if schema.BATTERY_V in cols else []):
            usable &= np.isfinite(np.asarray(cols[c], dtype=float))
        has_ref = np.ones(n, dtype=bool)
        for r in self.refs:
            has_ref &= np.isfinite(np.asarray(cols[r], dtype=float)) if r in cols else np.zeros(n, dtype=bool)
        throttle, tilt = condition(cols, self.n_motors)
        bat = np.asarray(cols[schema.BATTERY_V], dtype=float) if schema.BATTERY_V in cols else None
        airborne = (throttle / np.maximum(bat, 1e-9) if bat is not None else throttle) >= self.min_throttle
        # a flag the source does not know (None, NaN) neither grounds nor disarms the vehicle
        if schema.ARMED in cols:
            airborne &= ~_is(cols[schema.ARMED], False)
        if schema.LANDED in cols:
            airborne &= ~_is(cols[schema.LANDED], True)
        good = usable & has_ref
        self.counts.unusable += int(np.sum(~usable))
        self.counts.no_setpoint += int(np.sum(usable & ~has_ref))
        self.counts.grounded += int(np.sum(good & ~airborne))
        return np.where(good & airborne, 1, np.where(good, 0, -1)), throttle, tilt

    def unusable(self) -> None:
        """Count a sample the caller could not even read (no time stamp)."""
        self.counts.unusable += 1


def _is(values, flag: bool) -> np.ndarray:
    """Per sample: is the flag known and equal to `flag` (None and NaN are unknown)."""
    v = np.asarray(values)
    if v.dtype == bool:
        return v == flag
    out = np.zeros(v.shape, dtype=bool)
    for i, x in enumerate(v.ravel()):
        if x is not None and not (isinstance(x, float) and x != x):
            out[i] = bool(x) == flag
    return out
