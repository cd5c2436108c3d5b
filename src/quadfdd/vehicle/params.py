"""Physical parameters of the hover stand (paper Table 5) and the motor model the paper leaves out."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

from quadfdd.core.errors import QuadfddError
from quadfdd.vehicle.airframe import Airframe, quanser_hover


@dataclass(frozen=True)
class HoverParams:
    """Parameters of a quadrotor on a 3-DOF hover stand, SI units.

    Attributes
    ----------
    kf : float
        Propeller force-thrust constant Kf (N/V): steady-state thrust per volt.
    kq : float
        Magnitude of the counter-rotation torque-thrust constant |Kt,c| (N·m/V): steady-state drag
        torque per volt. The paper's signed Kt,c = -0.0036 is ``kt_c``; the sign is carried by the
        airframe's spin directions.
    jr : float
        Rotor (motor + propeller) moment of inertia Jr (kg·m²).
    airframe : Airframe
        Motor layout, lever arms (l = 0.197 m) and body inertia (Jxx, Jyy, Jzz).
    tau_m : float
        Motor time constant (s) from voltage to rotor speed. The paper gives none; 0.05 s is typical
        of the stand's DC motors.
    k_omega : float
        Steady-state rotor speed per volt (rad/s/V).
    prop_inertia_share : float
        Share of jr that is the propeller's (lost with the blades in a rotor-damage fault).
    v_min, v_max : float
        Voltage saturation of the amplifier (V).
    v_base : float
        Base (hover) voltage of every motor (V).
    restoring_stiffness : tuple of 3 floats
        The stand's restoring stiffness k on (psi, theta, phi): angular acceleration per radian of
        angle (rad/s² per rad; negative restores). Table 5 has none (zeros); the measured rig has.
    restoring_offset : tuple of 3 floats
        The stand's constant angular acceleration c on (psi, theta, phi) (rad/s²: imbalance, cables).
        The restoring torque about each axis is J·(k·angle + c) (`quadfdd.plant.dynamics.restoring`).
    """

    kf: float = 0.1188
    kq: float = 0.0036
    jr: float = 1.91e-6
    airframe: Airframe = field(default_factory=quanser_hover)
    tau_m: float = 0.05
    k_omega: float = 200.0
    prop_inertia_share: float = 0.5
    v_min: float = 0.0
    v_max: float = 24.0
    v_base: float = 3.5
    restoring_stiffness: tuple = (0.0, 0.0, 0.0)
    restoring_offset: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for name in ("kf", "kq", "jr", "tau_m", "k_omega"):
            if not getattr(self, name) > 0:
                raise QuadfddError(f"HoverParams.{name} must be positive, got {getattr(self, name)}")
        for name in ("restoring_stiffness", "restoring_offset"):
            value = getattr(self, name)
            try:
                ok = len(value) == 3 and all(math.isfinite(float(v)) for v in value)
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise QuadfddError(f"HoverParams.{name} must be 3 finite numbers (psi, theta, phi), got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        if not 0 <= self.prop_inertia_share < 1:
            raise QuadfddError("HoverParams.prop_inertia_share must lie in [0, 1)")
        if not self.v_min <= self.v_base <= self.v_max:
            raise QuadfddError(f"base voltage {self.v_base} V lies outside the saturation {self.v_min}..{self.v_max} V")
        if self.emf_damping <= 0:
            raise QuadfddError(
                f"motor time constant tau_m={self.tau_m} s is too long for the propeller drag: the "
                f"back-EMF damping Jr/tau_m - kq/k_omega = {self.emf_damping:.3g} must be positive"
            )

    # -- derived motor / rotor constants ------------------------------------------------------
    # Rotor: jr dΩ/dt = drive_gain·V − emf_damping·Ω − drag_coeff·Ω. The total damping jr/tau_m
    # gives the time constant; drive_gain makes the steady state Ω = k_omega·V.

    @property
    def kt_c(self) -> float:
        """The paper's signed Kt,c (N·m/V)."""
        return -self.kq

    @property
    def n_motors(self) -> int:
        return self.airframe.n_motors

    @property
    def thrust_coeff(self) -> float:
        """Thrust per rotor speed c_T = Kf / k_omega (N·s/rad)."""
        return self.kf / self.k_omega

    @property
    def drag_coeff(self) -> float:
        """Drag torque per rotor speed c_Q = kq / k_omega (N·m·s/rad)."""
        return self.kq / self.k_omega

    @property
    def total_damping(self) -> float:
        """Total rotor damping jr / tau_m (N·m·s/rad)."""
        return self.jr / self.tau_m

    @property
    def emf_damping(self) -> float:
        """Back-EMF share of the damping (N·m·s/rad)."""
        return self.total_damping - self.drag_coeff

    @property
    def drive_gain(self) -> float:
        """Motor torque per volt at standstill (N·m/V)."""
        return self.k_omega * self.total_damping

    @property
    def omega_base(self) -> float:
        """Rotor speed at the base voltage (rad/s)."""
        return self.k_omega * self.v_base

    def with_(self, **changes) -> HoverParams:
        """A copy with some fields changed."""
        return replace(self, **changes)


def params_to_dict(params: HoverParams) -> dict:
    """The parameters as plain JSON data (the airframe nested), for model bundles."""
    d = asdict(params)
    d["airframe"] = airframe_to_dict(params.airframe)
    return d


def params_from_dict(d: dict) -> HoverParams:
    """Inverse of `params_to_dict` (JSON lists back to the airframe's tuples)."""
    d = dict(d)
    try:
        return HoverParams(airframe=airframe_from_dict(d.pop("airframe")), **d)
    except (KeyError, TypeError, AttributeError) as exc:
        raise QuadfddError(f"saved vehicle parameters are incomplete or malformed ({exc}); save the model again") from None


def airframe_to_dict(airframe: Airframe) -> dict:
    """The airframe as plain JSON data, for model bundles."""
    return asdict(airframe)


def airframe_from_dict(d: dict) -> Airframe:
    """Inverse of `airframe_to_dict` (JSON lists back to tuples); `Airframe` checks the values."""
    try:
        return Airframe(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})
    except (TypeError, AttributeError) as exc:
        raise QuadfddError(f"a saved airframe is incomplete or malformed ({exc}); save the model again") from None


def paper_params() -> HoverParams:
    """Table 5 of the paper (the default)."""
    return HoverParams()


def quanser_params() -> HoverParams:
    """Quanser's exact constants for the 3 DOF Hover (l = 0.19685 m, Jxx = Jyy = 0.055222, Jzz = 0.110445)."""
    return HoverParams(airframe=quanser_hover(l=0.19685, inertia=(0.055222, 0.055222, 0.110445)))


def quanser_hover_measured() -> HoverParams:
    """The measured Quanser rig: Table 5 with the gains, motor time constant and restoring moment
    identified on it (the rig-matched plant).

    Numbers from ``benchmarks/rig.py`` (``quadfdd rig ../shared/data/quanser_hover``, output-error
    identification with restoring terms over 0.5 s windows, its "measured preset" line). Only the
    ratios are identifiable: Kf·l/Jxx = 0.1004 rad/s²/V, Kf·l/Jyy = 0.0761, |Kt,c|/Jzz = 0.0223,
    τ_m = 0.0547 s; l and Jzz stay Table 5's, Kf is the mean implied by the two tilt gains, Jxx and
    Jyy meet each gain. v_base is the record's mean voltage. The stand's restoring stiffness k and
    offset c per axis (ψ, θ, φ) are the identified ones: with them the full model follows the rig
    within 2° over 2 s free runs (README, the rig tables).
    """
    return HoverParams(kf=0.024735, kq=0.0024509, tau_m=0.054671, v_base=2.8432,
                       airframe=quanser_hover(inertia=(0.048523, 0.064008, 0.110)),
                       restoring_stiffness=(-0.85198, -5.77329, -7.46653),
                       restoring_offset=(-0.003427, -0.013766, -0.027737))


PARAM_PRESETS = {"paper": paper_params, "table5": paper_params, "quanser": quanser_params,
                 "measured": quanser_hover_measured}
