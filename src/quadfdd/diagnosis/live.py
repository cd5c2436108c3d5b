"""Online scoring of a live sample stream with a fitted `FlightFDD` (`quadfdd live`).

Each sample (a dict with the columns of a flight-log frame, as `quadfdd.io.mavlink_stream` yields
them) is scored as it arrives:

1. samples while disarmed, landed or below the model's ``min_throttle`` are skipped (not airborne);
2. the angles are transformed as in training (angle − setpoint, or the heading high-passed by the
   same `HeadingHighPass` recursion);
3. the secondary variables of that one sample (aerodynamic and body gyroscopic torques; drive
   residuals when ``Vc*`` are sent) are computed, and each stage's T² and SPE come from
   `PCAMonitor.score_one`: O(m·A) per sample and stage. The rotor stage, whose variables need the
   rotor-speed history (derivatives, the motor model), is not scored live;
   All live stages are folded at construction into one precomputed affine map of the sample's
   values and the three body-gyro products (`LinearStages`), so scoring a sample is a few
   matrix–vector products and no DataFrame; a model whose live variables are not of that form (or
   that form is not found exactly) is scored through the secondary-variable transform as before;
4. the persistence rule of the offline pipeline: a stage alarms when `persistence` consecutive
   samples are over a limit, and clears after as many inside;
5. `verdict_samples` samples after a detection alarm, the offline procedure diagnoses the buffered
   recent samples (up to `buffer_seconds`) and the verdict (channels, component type, motors) is
   reported once per alarm episode. With ``background=True`` the verdict is computed in a worker
   thread, so sampling never waits for it: its event is returned by a later `update` (or `close`).
"""

from __future__ import annotations

import math
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.diagnosis.flight import HeadingHighPass, monitor_frame
from quadfdd.errors import QuadfddError
from quadfdd.io.timeline import thresholds as seg_defaults
from quadfdd.monitoring.kernels import stacked_statistics

LIVE_STAGES = ("detection", "coarse", "motor")


@dataclass
class LiveEvent:
    """Something the live monitor reports: ``alarm``, ``clear`` or ``verdict``.

    Attributes
    ----------
    kind : str
    t : float
        Sample time (s, the stream's clock).
    stage : str
    message : str
    data : dict
    """

    kind: str
    t: float
    stage: str
    message: str
    data: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "t": self.t, "stage": self.stage, "message": self.message, **self.data}


class LinearStages:
    """Every live stage's inputs, scaling and loadings folded into stacked matrices, built once.

    A stage's variables are, per sample, affine in the sample's values ``u`` (time, transformed
    angles, rates, voltages, commanded voltages when sent) and the three body-gyro products of the
    rates: ``x_s = C_s w`` with ``w = [u, θ̇φ̇, ψ̇φ̇, ψ̇θ̇, 1]``. `C_s` is identified from the
    secondary-variable transform itself (probes at zero, unit vectors and pairs of rates) and checked
    on random samples, so the physics stays in one place; `build` returns None when some stage is not
    of this form, and the caller keeps the transform. Folding the monitors' mean, scale and loadings
    in gives, per sample, z = M w, t = Pᵀ z (block-diagonal), T² = L (t∘t), e = z − P t,
    SPE = E (e∘e).

    Attributes
    ----------
    keys : list of str
        The sample columns, in the order of ``u``.
    """

    #: positions of the rates multiplied in the gyro products, within schema.RATES
    PAIRS = ((1, 2), (0, 2), (0, 1))

    def __init__(self, keys, coefficients, monitors):
        self.keys = list(keys)
        blocks, loadings, inv_lam, spe_rows = [], [], [], []
        for c, mon in zip(coefficients, monitors):
            inv_scale = 1.0 / mon.scale_
            block = c * inv_scale[:, None]
            block[:, -1] -= mon.mean_ * inv_scale  # the constant column carries the centring
            blocks.append(block)
            loadings.append(mon.components_)
            inv_lam.append(1.0 / mon.eigenvalues_[: mon.n_components_])
            spe_rows.append(np.full(mon.n_features_in_, 1.0 if mon.n_components_ < mon.n_features_in_ else 0.0))
        self.m_ = np.ascontiguousarray(np.vstack(blocks))
        self.pt_ = _block_diagonal(loadings)  # (A_total, m_total): scores t = Pᵀ z
        self.p_ = np.ascontiguousarray(self.pt_.T)
        self.l_ = _block_diagonal([row[None, :] for row in inv_lam])
        self.e_ = _block_diagonal([row[None, :] for row in spe_rows])
        self.inv_t2_limit_ = np.array([1.0 / mon.t2_limit_ for mon in monitors])
        self.inv_spe_limit_ = np.array([1.0 / mon.spe_limit_ if mon.spe_limit_ > 0 else 0.0 for mon in monitors])

    @classmethod
    def build(cls, keys, stage_inputs, monitors, rng_seed: int = 0):
        """Identify the affine-plus-gyro map of `stage_inputs` (a function of a dict of the `keys`
        returning one array per stage); None if the map does not reproduce it."""
        keys = list(keys)
        k = len(keys)
        rates = [keys.index(r) for r in schema.RATES]

        def evaluate(u):
            return stage_inputs(dict(zip(keys, u.tolist())))

        def columns(u):
            return np.concatenate(evaluate(u))

        eye = np.eye(k)
        try:
            base = columns(np.zeros(k))
            linear = [columns(eye[i]) - base for i in range(k)]
            single = {i: linear[i] + base for i in rates}
            quad = [columns(eye[rates[a]] + eye[rates[b]]) - single[rates[a]] - single[rates[b]] + base
                    for a, b in cls.PAIRS]
            c = np.column_stack([*linear, *quad, base])
            rng = np.random.default_rng(rng_seed)
            for _ in range(3):
                u = rng.standard_normal(k) * 3.0
                want, got = columns(u), c @ cls.monomials(u, rates)
                if not np.all(np.abs(want - got) <= 1e-9 * (1.0 + np.abs(want))):
                    return None
        except (QuadfddError, KeyError, ValueError, IndexError, ZeroDivisionError, FloatingPointError):
            return None
        sizes = np.cumsum([0, *(mon.n_features_in_ for mon in monitors)])
        return cls(keys, [c[a:b] for a, b in zip(sizes[:-1], sizes[1:])], monitors)

    @classmethod
    def monomials(cls, u, rates):
        r = [u[i] for i in rates]
        return np.array([*u, *(r[a] * r[b] for a, b in cls.PAIRS), 1.0])

    def statistics(self, w) -> tuple[np.ndarray, np.ndarray]:
        """T² and SPE of every stage for one monomial vector `w`."""
        return stacked_statistics(self.m_, w, self.pt_, self.p_, self.l_, self.e_)


def _block_diagonal(blocks) -> np.ndarray:
    rows, cols = sum(b.shape[0] for b in blocks), sum(b.shape[1] for b in blocks)
    out, i, j = np.zeros((rows, cols)), 0, 0
    for b in blocks:
        out[i:i + b.shape[0], j:j + b.shape[1]] = b
        i, j = i + b.shape[0], j + b.shape[1]
    return out


class LiveMonitor:
    """Scores samples one by one with a fitted `FlightFDD`.

    Parameters
    ----------
    model : FlightFDD
        Fitted.
    verdict_samples : int
        Samples after a detection alarm before the verdict is computed.
    buffer_seconds : float
        Recent history kept for the verdict.
    background : bool, default False
        Compute verdicts in a worker thread so that `update` never waits for one (tens of ms); a
        verdict's event is then returned by the first `update` after it is ready, or by `close`.

    Attributes
    ----------
    n_seen, n_scored : int
        Samples received, and scored (airborne).
    n_skipped : int
        Samples skipped because a value they need is missing or not finite (NaN, inf).
    events : list of LiveEvent
    """

    def __init__(self, model, verdict_samples: int = 10, buffer_seconds: float = 30.0, background: bool = False):
        model._check_fitted()
        if int(verdict_samples) != verdict_samples or verdict_samples < 1:
            raise QuadfddError(f"verdict_samples must be a whole number >= 1, got {verdict_samples}")
        self.model = model
        self.fdd = model.fdd_
        self.verdict_samples = int(verdict_samples)
        self.buffer_seconds = float(buffer_seconds)
        self.background = bool(background)
        self.stages = [s for s in LIVE_STAGES if s in self.fdd.monitors_]
        self.min_throttle = (model.segment or {}).get("min_throttle", seg_defaults.MIN_THROTTLE)
        self.n_motors = model.airframe_.n_motors
        self._heading = HeadingHighPass(model.heading_tau)
        self._over = dict.fromkeys(self.stages, 0)
        self._inside = dict.fromkeys(self.stages, 0)
        self._alarmed = dict.fromkeys(self.stages, False)
        self._since_alarm = None
        self._buffer: deque = deque()
        self.n_seen = self.n_scored = self.n_skipped = 0
        self.events: list[LiveEvent] = []
        m = self.n_motors
        self._volts = schema.voltages(m)
        self._base_keys = [schema.TIME, *schema.ANGLES, *schema.RATES, *self._volts]
        self._required = [*self._base_keys, schema.BATTERY_V]
        self._optional = [*schema.commanded(m), *schema.REFS]
        self._angle_modes = [(i + 1, angle, ref, self.model.angles_used_[angle])
                             for i, (angle, ref) in enumerate(zip(schema.ANGLES, schema.REFS))]
        self._maps: dict = {}  # commanded columns present -> LinearStages or None
        self._executor = None
        self._pending: deque = deque()
        for keys in (self._base_keys, self._base_keys + schema.commanded(m)):
            linear = self._linear_map(keys)  # built now rather than on the first airborne samples
            if linear is not None:  # and the compiled kernel loaded (about 1 s) before any sample
                linear.statistics(LinearStages.monomials([0.0] * len(keys), _RATE_POSITIONS))

    @property
    def notes(self) -> list[str]:
        out = []
        if "rotor" in self.fdd.monitors_:
            out.append("the rotor stage is not scored live (its variables need the rotor-speed history)")
        return out

    def _airborne(self, s: dict) -> bool:
        if s.get(schema.ARMED) is False or s.get(schema.LANDED) is True:
            return False
        volts = [float(s[k]) for k in self._volts]
        # the mean as np.mean takes it (left to right under 8 terms), without its per-call cost
        return s[schema.BATTERY_V] > 0 and sum(volts) / len(volts) / s[schema.BATTERY_V] >= self.min_throttle

    def _values(self, s: dict) -> tuple[list, list]:
        """(column names, float values) of the sample's row: angles transformed as in training."""
        keys = self._base_keys + [k for k in schema.commanded(self.n_motors) if k in s]
        values = [float(s[k]) for k in keys]
        for i, angle, ref, how in self._angle_modes:
            if how == "error":
                if s.get(ref) is None:
                    raise QuadfddError(f"the model uses the angle error {angle} − {ref}, but the stream sends no "
                                       "attitude setpoint (ATTITUDE_TARGET); fit a model with --angles raw")
                values[i] -= float(s[ref])
            elif how == "highpass":
                values[i] = self._heading.step(values[0], values[i])
        return keys, values

    def _row(self, s: dict) -> dict:
        return dict(zip(*self._values(s)))

    def _usable(self, s: dict) -> bool:
        """Every value the scoring reads is a finite number (a NaN would stick in the heading filter)."""
        try:
            values = [float(s[k]) for k in self._required]
            values += [float(v) for k in self._optional if (v := s.get(k)) is not None]
        except (KeyError, TypeError, ValueError):
            return False
        # one sum: finite exactly when every term is, unless huge finite terms overflow it
        return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)

    def _stage_inputs(self, row: dict) -> list[np.ndarray]:
        """Each live stage's variables for one row, through the secondary-variable transform."""
        frame = pd.DataFrame([row])
        feats = pd.concat([frame, self.fdd.secondary_.transform(frame)], axis=1).iloc[0]
        return [feats[self.fdd.variables_[stage]].to_numpy(dtype=float) for stage in self.stages]

    def _linear_map(self, keys) -> LinearStages | None:
        signature = tuple(keys)
        if signature not in self._maps:
            self._maps[signature] = LinearStages.build(keys, self._stage_inputs,
                                                       [self.fdd.monitors_[s] for s in self.stages])
        return self._maps[signature]

    def _statistics(self, keys, values) -> tuple[list, list]:
        linear = self._linear_map(keys)
        if linear is not None:
            t2, spe = linear.statistics(LinearStages.monomials(values, _RATE_POSITIONS))
            return t2.tolist(), spe.tolist()
        t2, spe = [], []
        for stage, x in zip(self.stages, self._stage_inputs(dict(zip(keys, values)))):
            a, b = self.fdd.monitors_[stage].score_one(x)
            t2.append(a)
            spe.append(b)
        return t2, spe

    def update(self, sample: dict) -> list[LiveEvent]:
        """Score one sample; returns the events it caused (often none). Unusable samples are counted
        in `n_skipped` and otherwise ignored."""
        self.n_seen += 1
        events = self._ready_verdicts()
        if not self._usable(sample):
            self.n_skipped += 1
            self.events += events
            return events
        if not self._airborne(sample):
            self.events += events
            return events
        keys, values = self._values(sample)
        self.n_scored += 1
        t = values[0]
        self._buffer.append((t, keys, values))
        while self._buffer and t - self._buffer[0][0] > self.buffer_seconds:
            self._buffer.popleft()
        for stage, t2, spe in zip(self.stages, *self._statistics(keys, values)):
            mon = self.fdd.monitors_[stage]
            ratio = max(t2 / mon.t2_limit_, spe / mon.spe_limit_ if mon.spe_limit_ > 0 else 0.0)
            events += self._persistence(stage, t, ratio, t2, spe)
        if self._since_alarm is not None:
            self._since_alarm += 1
            if self._since_alarm == self.verdict_samples:
                events += self._start_verdict(t)
        self.events += events
        return events

    def close(self) -> list[LiveEvent]:
        """Wait for the verdicts still being computed; returns their events (background mode)."""
        events = []
        while self._pending:
            events.append(self._pending.popleft().result())
        if self._executor is not None:
            self._executor.shutdown()
            self._executor = None
        self.events += events
        return events

    def _ready_verdicts(self) -> list[LiveEvent]:
        events = []
        while self._pending and self._pending[0].done():
            events.append(self._pending.popleft().result())
        return events

    def _start_verdict(self, t) -> list[LiveEvent]:
        rows = [dict(zip(keys, values)) for _, keys, values in self._buffer]
        if not self.background:
            return [self._verdict(t, rows)]
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="quadfdd-verdict")
        self._pending.append(self._executor.submit(self._verdict, t, rows))
        return []

    def _persistence(self, stage, t, ratio, t2, spe) -> list[LiveEvent]:
        k = self.fdd.persistence
        if ratio > 1.0:
            self._over[stage] += 1
            self._inside[stage] = 0
        else:
            self._inside[stage] += 1
            self._over[stage] = 0
        data = {"t2": t2, "spe": spe, "ratio": ratio}
        if not self._alarmed[stage] and self._over[stage] >= k:
            self._alarmed[stage] = True
            if stage == "detection":
                self._since_alarm = 0
            return [LiveEvent("alarm", t, stage, f"{stage} over its limit for {k} samples ({ratio:.1f} x limit)", data)]
        if self._alarmed[stage] and self._inside[stage] >= k:
            self._alarmed[stage] = False
            if stage == "detection":
                self._since_alarm = None
            return [LiveEvent("clear", t, stage, f"{stage} back inside its limits for {k} samples", data)]
        return []

    def _verdict(self, t, rows) -> LiveEvent:
        frame = monitor_frame(pd.DataFrame(rows).assign(steady=True), 0)
        try:
            diag = self.fdd.diagnose(frame)[0]
        except QuadfddError as exc:
            return LiveEvent("verdict", t, "fine", f"no verdict: {exc}")
        return LiveEvent("verdict", t, "fine", diag.verdict(),
                         {"channels": diag.channels, "component_type": diag.component_type,
                          "components": diag.components, "component_names": diag.component_names})


_RATE_POSITIONS = [1 + len(schema.ANGLES) + i for i in range(len(schema.RATES))]  # in the sample's values
