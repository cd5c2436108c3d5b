"""Faults of the plant, each modelled where it happens physically.

A fault names the components it hits (1-based motor / rotor numbers, or an angle channel), a
severity and an onset time (s, default 0: present from the first sample, as in the paper). The
simulator turns the faults of a batch of runs into per-run effect arrays (`FaultEffects`).

Presets (paper Table 6): ``A`` front and back rotors damaged (blades broken: 30 % and 20 % of their
thrust and drag lost; rarely the same on two rotors), ``B`` front and left motors faulty (the drive
delivers 0.8 of the commanded voltage).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from quadfdd.core.errors import QuadfddError

CHANNELS = ("psi", "theta", "phi")


# -- what each fault does, elementwise (numpy calls these on arrays over runs, the compiled closed loop
#    `quadfdd.plant._compiled` has numba compile them): a fault's effect is written here only


def drive_output(gain, bias, volts_cmd):
    """The voltage a faulty drive delivers for the commanded one (gain 1, bias 0 when healthy)."""
    return gain * volts_cmd + bias


def sensor_error(bias, drift, since):
    """A faulty angle sensor's reading error `since` seconds after the onset."""
    return bias + drift * since


def imbalance(amp, spin, omega, angle):
    """An unbalanced rotor: its rotating torque about (pitch, roll), amp·Ω² turning with the rotor
    angle, and the rate of that angle (spin·Ω)."""
    mag = amp * omega**2
    return mag * np.cos(angle), mag * np.sin(angle), spin * omega


@dataclass
class FaultEffects:
    """Per-run physical effects of faults for a batch of `n_runs` runs with `n_motors` motors."""

    n_runs: int
    n_motors: int
    onset: np.ndarray = field(init=False)
    blade_loss: np.ndarray = field(init=False)
    imbalance: np.ndarray = field(init=False)
    drive_gain: np.ndarray = field(init=False)
    drive_bias: np.ndarray = field(init=False)
    stuck: np.ndarray = field(init=False)
    stuck_value: np.ndarray = field(init=False)
    sensor_bias: np.ndarray = field(init=False)
    sensor_drift: np.ndarray = field(init=False)

    def __post_init__(self):
        n, m = self.n_runs, self.n_motors
        self.onset = np.full(n, np.inf)
        self.blade_loss = np.zeros((n, m))
        self.imbalance = np.zeros((n, m))
        self.drive_gain = np.ones((n, m))
        self.drive_bias = np.zeros((n, m))
        self.stuck = np.zeros((n, m), dtype=bool)
        self.stuck_value = np.full((n, m), np.nan)  # NaN: frozen at the value commanded at onset
        self.sensor_bias = np.zeros((n, 3))
        self.sensor_drift = np.zeros((n, 3))


def _components(values, n_motors: int, what: str) -> tuple[int, ...]:
    comps = tuple(int(c) for c in np.atleast_1d(values))
    bad = [c for c in comps if not 1 <= c <= n_motors]
    if bad or not comps:
        raise QuadfddError(f"{what} numbers must lie in 1..{n_motors}, got {comps}")
    return comps


def _per_component(value, n: int, what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (n,):
        raise QuadfddError(f"{what}: give one value or one per component ({n}), got {np.ndim(value) and len(value)}")
    return arr


@dataclass(frozen=True)
class Fault:
    """Base of all faults: `components`, `onset` (s)."""

    kind: ClassVar[str] = "fault"
    components: tuple = ()
    onset: float = 0.0

    def apply(self, effects: FaultEffects, run: int) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def severity(self) -> float:
        """One number for the fault's size (used in labels and evaluation tables)."""
        raise NotImplementedError  # pragma: no cover

    def label(self) -> dict:
        """The dataset label columns of this fault."""
        return {"fault_kind": self.kind, "fault_components": ",".join(str(c) for c in self.components),
                "fault_severity": float(self.severity()), "fault_onset": float(self.onset)}

    def _start(self, effects: FaultEffects, run: int):
        if self.onset < 0:
            raise QuadfddError(f"fault onset must be >= 0 s, got {self.onset}")
        effects.onset[run] = min(effects.onset[run], self.onset)


@dataclass(frozen=True)
class RotorDamage(Fault):
    """Broken blades: rotor i loses a share `loss_i` of its thrust and drag coefficients and the
    matching part of the propeller inertia. The lighter-loaded motor spins faster at equal voltage.

    `imbalance` (optional, default 0) adds the vibration of the now unbalanced rotor: a torque on
    the roll and pitch axes rotating with the rotor angle, of amplitude `imbalance` × one motor's base
    roll torque (Kf·l·v_base) at the base rotor speed, growing with Ω². At 500 Hz the rotor frequency
    (about 110 Hz) is under-resolved by the loop and the sensors, as it is on the real stand.
    """

    kind: ClassVar[str] = "rotor"
    loss: object = 0.3
    imbalance: object = 0.0

    def apply(self, effects, run):
        self._start(effects, run)
        comps = _components(self.components, effects.n_motors, "rotor")
        loss = _per_component(self.loss, len(comps), "rotor loss")
        if np.any((loss <= 0) | (loss >= 1)):
            raise QuadfddError(f"rotor loss must lie in (0, 1), got {loss.tolist()}")
        imb = _per_component(self.imbalance, len(comps), "rotor imbalance")
        if np.any(imb < 0):
            raise QuadfddError(f"rotor imbalance must be >= 0, got {imb.tolist()}")
        effects.blade_loss[run, np.array(comps) - 1] = loss
        effects.imbalance[run, np.array(comps) - 1] = imb

    def severity(self):
        return float(np.max(self.loss))


@dataclass(frozen=True)
class MotorFault(Fault):
    """The drive delivers gain·V_commanded + bias to motor i instead of V_commanded."""

    kind: ClassVar[str] = "motor"
    gain: object = 0.8
    bias: object = 0.0

    def apply(self, effects, run):
        self._start(effects, run)
        comps = np.array(_components(self.components, effects.n_motors, "motor")) - 1
        gain = _per_component(self.gain, len(comps), "motor gain")
        if np.any(gain < 0):
            raise QuadfddError(f"motor gain must be >= 0, got {gain.tolist()}")
        effects.drive_gain[run, comps] = gain
        effects.drive_bias[run, comps] = _per_component(self.bias, len(comps), "motor bias")

    def severity(self):
        return float(np.max(np.abs(1 - np.atleast_1d(self.gain))) + np.max(np.abs(np.atleast_1d(self.bias))))


@dataclass(frozen=True)
class ActuatorStuck(Fault):
    """Motor i's voltage is stuck at `value` (V), or frozen at its value at onset when value is None."""

    kind: ClassVar[str] = "stuck"
    value: object = None

    def apply(self, effects, run):
        self._start(effects, run)
        comps = np.array(_components(self.components, effects.n_motors, "motor")) - 1
        effects.stuck[run, comps] = True
        if self.value is not None:
            effects.stuck_value[run, comps] = _per_component(self.value, len(comps), "stuck value")

    def severity(self):
        return 1.0


@dataclass(frozen=True)
class SensorBias(Fault):
    """An angle sensor reads bias + drift·(t − onset) too much; `components` = ("phi",) etc."""

    kind: ClassVar[str] = "sensor"
    bias: float = float(np.deg2rad(0.5))
    drift: float = 0.0

    def apply(self, effects, run):
        self._start(effects, run)
        for c in self.components:
            if c not in CHANNELS:
                raise QuadfddError(f"sensor faults hit an angle channel, one of {CHANNELS}; got {c!r}")
            effects.sensor_bias[run, CHANNELS.index(c)] = self.bias
            effects.sensor_drift[run, CHANNELS.index(c)] = self.drift

    def severity(self):
        return float(abs(self.bias))


def fault_preset(name: str, severity: float | None = None, onset: float = 0.0) -> Fault | None:
    """A fault by name.

    ``healthy`` (None), ``A``, ``B`` (paper Table 6), ``rotor:I`` (one damaged rotor, loss = severity,
    default 0.3), ``motor:I`` (gain 1 − severity, default 0.2), ``stuck:I``, ``sensor:CH`` (bias of
    `severity` degrees on channel psi/theta/phi, default 0.5).
    """
    key = name.strip()
    if key in ("healthy", "none", ""):
        return None
    if key == "A":
        loss = (0.3, 0.2) if severity is None else (severity, severity * 2 / 3)
        return RotorDamage(components=(1, 3), loss=loss, onset=onset)
    if key == "B":
        return MotorFault(components=(1, 4), gain=1 - (0.2 if severity is None else severity), onset=onset)
    kind, _, comp = key.partition(":")
    try:
        if kind == "rotor":
            return RotorDamage(components=(int(comp),), loss=0.3 if severity is None else severity, onset=onset)
        if kind == "motor":
            return MotorFault(components=(int(comp),), gain=1 - (0.2 if severity is None else severity), onset=onset)
        if kind == "stuck":
            return ActuatorStuck(components=(int(comp),), onset=onset)
    except ValueError:
        pass
    if kind == "sensor" and comp in CHANNELS:
        return SensorBias(components=(comp,), bias=float(np.deg2rad(0.5 if severity is None else severity)), onset=onset)
    raise QuadfddError(
        f"unknown fault {name!r}; use healthy, A, B, rotor:I, motor:I, stuck:I (I = 1..4) or "
        f"sensor:psi|theta|phi"
    )


def effects_of(faults, n_motors: int) -> FaultEffects:
    """Per-run effect arrays of a list of faults (None = healthy run)."""
    effects = FaultEffects(len(faults), n_motors)
    for run, fault in enumerate(faults):
        if fault is not None:
            fault.apply(effects, run)
    return effects
