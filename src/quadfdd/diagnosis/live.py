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
   matrix–vector products and no DataFrame: the sample's values are read into a preallocated array
   and one compiled call (`_live_kernel.step`, numba when installed) checks, transforms and scores
   it, applies the persistence rule and keeps it in a ring buffer for the verdict. A model whose
   live variables are not of that form (or that form is not found exactly) is scored through the
   secondary-variable transform as before;
4. the persistence rule of the offline pipeline: a stage alarms when `persistence` consecutive
   samples are over a limit, and clears after as many inside;
5. `verdict_samples` samples after a detection alarm, the offline procedure diagnoses the buffered
   recent samples (up to `buffer_seconds`) and the verdict (channels, component type, motors) is
   reported once per alarm episode. With ``background=True`` the verdict is computed in a worker
   thread, so sampling never waits for it: its event is returned by a later `update` (or `close`).
"""

from __future__ import annotations

import itertools
import operator
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadfdd import schema
from quadfdd.diagnosis import _live_kernel as _lk
from quadfdd.diagnosis.flight import monitor_frame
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


class _Path:
    """How samples that send one set of the optional columns are read and scored (built once)."""

    def __init__(self, monitor, present):
        sent = [k for k, p in zip(monitor._optional, present) if p]
        self.keys = monitor._base_keys + [k for k in monitor._commanded if k in sent]
        self.required = operator.itemgetter(*monitor._required)
        self.present = present
        self.linear = monitor._linear_map(self.keys)
        if self.keys not in monitor._signatures:
            monitor._signatures.append(self.keys)
        x_keys = [*monitor._required, *sent]
        self.getter = operator.itemgetter(*x_keys)
        self.absent = frozenset(monitor._optional) - set(sent)
        modes = {"error": _lk.ERROR, "highpass": _lk.HIGHPASS}
        ns = len(monitor.stages)
        layout = np.zeros(_lk.LAYOUT_SIZE, dtype=np.int64)
        layout[_lk.L_NU], layout[_lk.L_NX], layout[_lk.L_M] = len(self.keys), len(x_keys), monitor.n_motors
        layout[_lk.L_VOLT0], layout[_lk.L_BAT] = x_keys.index(monitor._volts[0]), x_keys.index(schema.BATTERY_V)
        layout[_lk.L_RATE0] = self.keys.index(schema.RATES[0])
        for i, (angle, ref) in enumerate(zip(schema.ANGLES, schema.REFS)):
            layout[_lk.L_MODE + i] = modes.get(monitor.model.angles_used_[angle], _lk.RAW)
            layout[_lk.L_REF + i] = x_keys.index(ref) if ref in sent else -1
        layout[_lk.L_PERSIST], layout[_lk.L_NS] = monitor.fdd.persistence, ns
        layout[_lk.L_SIG] = monitor._signatures.index(self.keys)
        self.nw = layout[_lk.L_NW] = len(self.keys) + len(LinearStages.PAIRS) + 1
        monitors = [monitor.fdd.monitors_[stage] for stage in monitor.stages]
        parts = [[monitor.min_throttle, monitor.model.heading_tau, monitor.buffer_seconds],
                 [mon.t2_limit_ for mon in monitors], [mon.spe_limit_ for mon in monitors]]
        if self.linear is not None:
            offset = sum(len(p) for p in parts)
            for slot, rows, matrix in ((_lk.L_OM, _lk.L_NZ, self.linear.m_), (_lk.L_OPT, _lk.L_NT, self.linear.pt_),
                                       (_lk.L_OP, None, self.linear.p_), (_lk.L_OL, None, self.linear.l_),
                                       (_lk.L_OE, None, self.linear.e_)):
                layout[slot] = offset
                if rows is not None:
                    layout[rows] = matrix.shape[0]
                parts.append(matrix.ravel())
                offset += matrix.size
        self.layout = layout
        self.model = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts])
        self.x = np.zeros(len(x_keys))
        self.work = np.zeros(self.nw + 3 * ns)

    def read(self, sample, optional) -> bool:
        """The sample's values into `x` (`optional`: its values of the optional columns, None where not
        sent); False when one is missing or not a number."""
        try:
            self.x[:] = self.required(sample) + tuple(itertools.compress(optional, self.present))
        except (KeyError, TypeError, ValueError):
            return False
        return True

    def read_same(self, sample) -> bool:
        """As `read` for a sample that sends the same optional columns as this path's (the usual
        case: one lookup of every column); False when it does not, or a value is not a number. A
        sent column holding None reads as NaN (unusable), so the caller reads such a sample again
        with `read`."""
        try:
            self.x[:] = self.getter(sample)
        except (KeyError, TypeError, ValueError):
            return False
        return self.absent.isdisjoint(sample.keys())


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
        self._since_alarm = None
        self.n_seen = self.n_scored = self.n_skipped = 0
        self.events: list[LiveEvent] = []
        m = self.n_motors
        self._volts = schema.voltages(m)
        self._commanded = schema.commanded(m)
        self._base_keys = [schema.TIME, *schema.ANGLES, *schema.RATES, *self._volts]
        self._required = [*self._base_keys, schema.BATTERY_V]
        self._optional = [*self._commanded, *schema.REFS]
        self._none = (None,) * len(self._optional)
        self._all_sent = (True,) * len(self._optional)
        self._maps: dict = {}  # the sample's columns -> LinearStages or None
        self._paths: dict = {}  # which optional columns are sent -> _Path
        self._last_path = None
        self._signatures: list = []  # the columns of a ring row, by the id in its last slot
        # the heading filter, the ring's head and length, and each stage's persistence counters
        self._state = np.zeros(_lk.S_STAGES + 3 * len(self.stages))
        self._ring = np.empty((256, len(self._base_keys) + m + 1))  # recent samples; doubles when full
        self._executor = None
        self._pending: deque = deque()
        for keys in (self._base_keys, self._base_keys + self._commanded):
            self._linear_map(keys)  # built now rather than on the first airborne samples
        if _lk.COMPILED:  # and the compiled step loaded (about 1 s) before any sample, on scratch arrays
            scratch = _Path(self, self._all_sent)
            _lk.step(scratch.x, scratch.layout, scratch.model, self._state.copy(), scratch.work,
                     self._ring.copy(), True)

    @property
    def notes(self) -> list[str]:
        out = []
        if "rotor" in self.fdd.monitors_:
            out.append("the rotor stage is not scored live (its variables need the rotor-speed history)")
        return out

    def _path(self, optional) -> _Path:
        present = self._all_sent if None not in optional else tuple(map(operator.is_not, optional, self._none))
        path = self._paths.get(present)
        if path is None:
            path = self._paths[present] = _Path(self, present)
        return path

    def _values(self, s: dict) -> tuple[list, list]:
        """(column names, float values) of the sample's row as `update` scores it: angles transformed
        as in training (this steps the heading filter, as scoring the sample would)."""
        optional = tuple(map(s.get, self._optional))
        path = self._path(optional)
        if not path.read(s, optional):
            raise QuadfddError("the sample lacks a value the scoring reads, or one is not a number")
        if _lk.transform(path.x, path.layout, path.model, self._state, path.work) == _lk.NO_SETPOINT:
            self._no_setpoint(path)
        return list(path.keys), path.work[: len(path.keys)].tolist()

    def _no_setpoint(self, path):
        for i, (angle, ref) in enumerate(zip(schema.ANGLES, schema.REFS)):
            if path.layout[_lk.L_MODE + i] == _lk.ERROR and path.layout[_lk.L_REF + i] < 0:
                raise QuadfddError(f"the model uses the angle error {angle} − {ref}, but the stream sends no "
                                   "attitude setpoint (ATTITUDE_TARGET); fit a model with --angles raw")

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

    def update(self, sample: dict) -> list[LiveEvent]:
        """Score one sample; returns the events it caused (often none). Unusable samples are counted
        in `n_skipped` and otherwise ignored."""
        self.n_seen += 1
        events = self._ready_verdicts() if self._pending else []
        path = self._last_path
        bits = self._score(path, sample) if path is not None and path.read_same(sample) else _lk.UNUSABLE
        if bits == _lk.UNUSABLE:  # or other optional columns than the last sample's: read it in full
            optional = tuple(map(sample.get, self._optional))
            path = self._last_path = self._path(optional)
            bits = self._score(path, sample) if path.read(sample, optional) else _lk.UNUSABLE
        if bits < 0:
            if bits == _lk.UNUSABLE:
                self.n_skipped += 1
            elif bits == _lk.NO_SETPOINT:
                self._no_setpoint(path)
            if events:
                self.events += events
            return events
        self.n_scored += 1
        if bits:
            if bits & _lk.RING_FULL:
                self._grow_ring()
            events += self._persistence_events(path, bits)
        if self._since_alarm is not None:
            self._since_alarm += 1
            if self._since_alarm == self.verdict_samples:
                events += self._start_verdict(float(path.work[0]))
        if events:
            self.events += events
        return events

    def _score(self, path, sample) -> int:
        """`_live_kernel.step` on the sample read into ``path.x``: event bits, or a negative code."""
        grounded = sample.get(schema.ARMED) is False or sample.get(schema.LANDED) is True
        if path.linear is not None:
            return _lk.step(path.x, path.layout, path.model, self._state, path.work, self._ring, grounded)
        return self._transform_step(path, grounded)

    def _transform_step(self, path, grounded) -> int:
        """`_live_kernel.step` with each stage's variables from the secondary-variable transform (for
        a model whose live variables are not an affine map of the sample and the gyro products)."""
        code = _lk.decode(path.x, path.layout, path.model, self._state, path.work, grounded)
        if code < 0:
            return code
        _lk.push(path.layout, path.model, self._state, path.work, self._ring)
        ns, w = len(self.stages), path.work
        row = dict(zip(path.keys, w[: len(path.keys)].tolist()))
        for g, (stage, x) in enumerate(zip(self.stages, self._stage_inputs(row))):
            w[path.nw + g], w[path.nw + ns + g] = self.fdd.monitors_[stage].score_one(x)
        bits = _lk.persist(path.layout, path.model, self._state, w)
        return bits | _lk.RING_FULL if self._state[_lk.S_COUNT] == self._ring.shape[0] else bits

    def _grow_ring(self):
        rows = self._ring_rows()
        self._ring = np.empty((2 * self._ring.shape[0], self._ring.shape[1]))
        self._ring[: len(rows)] = rows
        self._state[_lk.S_HEAD] = 0.0

    def _ring_rows(self) -> np.ndarray:
        head, count = int(self._state[_lk.S_HEAD]), int(self._state[_lk.S_COUNT])
        return self._ring[(head + np.arange(count)) % self._ring.shape[0]]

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
        rows = []
        for row in self._ring_rows():
            keys = self._signatures[int(row[-1])]
            rows.append(dict(zip(keys, row[: len(keys)].tolist())))
        if not self.background:
            return [self._verdict(t, rows)]
        if self._executor is None:
            self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="quadfdd-verdict")
        self._pending.append(self._executor.submit(self._verdict, t, rows))
        return []

    def _persistence_events(self, path, bits) -> list[LiveEvent]:
        """The alarm and clear events of `_live_kernel.persist`'s bits."""
        k, ns, w, t = self.fdd.persistence, len(self.stages), path.work, float(path.work[0])
        events = []
        for g, stage in enumerate(self.stages):
            if not (bits >> (2 * g)) & 3:
                continue
            t2, spe, ratio = (float(w[path.nw + j * ns + g]) for j in range(3))
            data = {"t2": t2, "spe": spe, "ratio": ratio}
            if (bits >> (2 * g)) & 1:
                if stage == "detection":
                    self._since_alarm = 0
                events.append(LiveEvent("alarm", t, stage, f"{stage} over its limit for {k} samples "
                                        f"({ratio:.1f} x limit)", data))
            else:
                if stage == "detection":
                    self._since_alarm = None
                events.append(LiveEvent("clear", t, stage, f"{stage} back inside its limits for {k} samples", data))
        return events

    def _verdict(self, t, rows) -> LiveEvent:
        frame = monitor_frame(pd.DataFrame(rows).assign(steady=True), 0)
        try:
            diag = self.fdd.diagnose(frame)[0]
        except QuadfddError as exc:
            return LiveEvent("verdict", t, "fine", f"no verdict: {exc}")
        return LiveEvent("verdict", t, "fine", diag.verdict(),
                         {"channels": diag.channels, "component_type": diag.component_type,
                          "components": diag.components, "component_names": diag.component_names})
