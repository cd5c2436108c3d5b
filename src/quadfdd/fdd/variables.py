"""Which variables each stage monitors, which channel or component each variable belongs to.

Stages (paper Section 4.4 and Tables 4 and 7):

- ``detection``: the primary variables, angles and terminal voltages;
- ``coarse``: angles, voltages, aerodynamic and body gyroscopic torques; the per-type contribution
  groups (angles, aerodynamic, body gyroscopic) each rank the channels;
- ``motor`` and ``rotor``: the fine level, with two variable sets:
  ``paper``: motor voltages; rotor gyroscopic torques and per-rotor angular momenta h_i. The motor
  voltages are the commanded ones ``Vc*`` where the data have them (what a Quanser hover logs: the
  controller's output; over unsaturated samples the four sum to 4 x the base voltage), else ``V*``
  (a flight log's commands turned into voltages);
  ``residual``: drive residuals r_drive_i; rotor-speed residuals r_omega_i;
  ``effectiveness``: effectiveness residuals r_eff_i (and trim residuals r_trim_i on free-flying
  vehicles) in the motor stage, from body rates and commands alone; no rotor stage (effectiveness
  cannot tell a damaged rotor from a weak motor: the component type reads "motor").

Which rates they come from (`quadfdd.model.secondary`): the gyroscopic torques ``tau_b_*``, ``tau_r_*``
from the Euler-angle rates ``psi_dot, theta_dot, phi_dot`` in simulation (the paper's model), from the
body rates ``r, q, p`` on flight logs (Euler's rigid-body equations); ``r_eff_*`` from the body rates
always. The detection stage reads no rates.
"""

from __future__ import annotations

import re

from quadfdd.core import schema
from quadfdd.model.secondary import per_motor, tau_names

FINE_SETS = ("paper", "residual", "effectiveness")
CHANNEL_OF_ANGLE = {"psi": "yaw", "theta": "pitch", "phi": "roll"}
TYPE_LABELS = {"angles": "attitude angles", "tau_a": "aerodynamic torques", "tau_b": "body gyroscopic torques"}


def stage_variables(n_motors: int, fine: str) -> dict[str, list[str]]:
    """Candidate variables of each stage (a stage keeps those the data have)."""
    v = schema.voltages(n_motors)
    coarse = schema.ANGLES + v + tau_names("a") + tau_names("b")
    if fine == "paper":  # `choose` falls back to V* when the data have no Vc* (`FALLBACK`)
        motor, rotor = schema.commanded(n_motors), tau_names("r") + per_motor("h", n_motors)
    elif fine == "residual":
        motor, rotor = per_motor("r_drive", n_motors), per_motor("r_omega", n_motors)
    elif fine == "effectiveness":
        motor, rotor = per_motor("r_eff", n_motors) + per_motor("r_trim", n_motors), []
    else:
        from quadfdd.core.errors import QuadfddError
        raise QuadfddError(f"unknown fine-level variable set {fine!r}; choose one of {FINE_SETS}")
    return {"detection": schema.ANGLES + v, "coarse": coarse, "motor": motor, "rotor": rotor}


def present(candidates: list[str], columns) -> list[str]:
    """The `candidates` the `columns` hold; commanded voltages ``Vc*`` none of which are there stand for
    the voltages ``V*`` (a flight log's commands, turned into voltages)."""
    columns = set(columns)
    have = [v for v in candidates if v in columns]
    if not have and candidates and all(re.fullmatch(r"Vc\d+", v) for v in candidates):
        have = [f"V{v[2:]}" for v in candidates if f"V{v[2:]}" in columns]
    return have


#: the names of the variables `channel_of`, `type_of` and `component_of` read
_CHANNEL = re.compile(r"tau_[abr]_(yaw|pitch|roll)")
_TYPE = re.compile(r"(tau_[ab])_(yaw|pitch|roll)")
_COMPONENT = re.compile(r"(?:Vc|V|h|r_omega|r_drive|r_eff|r_trim)(\d+)")


def channel_of(variable: str) -> str | None:
    """The channel (yaw, pitch, roll) a coarse variable belongs to, or None."""
    if variable in CHANNEL_OF_ANGLE:
        return CHANNEL_OF_ANGLE[variable]
    m = _CHANNEL.fullmatch(variable)
    return m.group(1) if m else None


def type_of(variable: str) -> str | None:
    """The variable type of a coarse variable: angles, tau_a, tau_b (voltages have none)."""
    if variable in CHANNEL_OF_ANGLE:
        return "angles"
    m = _TYPE.fullmatch(variable)
    return m.group(1) if m else None


def component_of(variable: str) -> int | None:
    """The motor / rotor number a fine variable names (V2, Vc2, h2, r_omega2, r_drive2 -> 2), or None."""
    m = _COMPONENT.fullmatch(variable)
    return int(m.group(1)) if m else None


#: the direction in which a lost effectiveness moves a fine variable's run mean: the loop commands more
#: of a weak drive or a damaged rotor (V, Vc up); an unloaded, damaged rotor spins faster at its voltage
#: (h = Jr·Omega and the rotor-speed residual up); a weak drive delivers less than commanded (the drive
#: residual V - Vc down). Variables without a stated direction are not explained by their signed shift.
LOSS_SIGN = {"V": 1.0, "Vc": 1.0, "h": 1.0, "r_omega": 1.0, "r_drive": -1.0}


def loss_sign(variable: str) -> float | None:
    """The `LOSS_SIGN` of a fine variable (Vc2 -> +1, r_drive3 -> -1), or None."""
    m = re.fullmatch(r"(Vc|V|h|r_omega|r_drive|r_eff|r_trim)(\d+)", variable)
    return LOSS_SIGN.get(m.group(1)) if m else None
