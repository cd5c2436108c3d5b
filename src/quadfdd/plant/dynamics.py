"""The full nonlinear model (paper Eq. 3) with an explicit first-order motor per rotor.

All functions are vectorised over a leading batch axis (one row per simulated run).

State X = [psi, theta, phi, psi_dot, theta_dot, phi_dot, Omega_1..Omega_n] (rad, rad/s): the
stand's angles and their Euler-angle rates, in which the paper writes its model (the body rates
r, q, p follow from them, `quadfdd.vehicle.kinematics`).
Input V = applied (terminal) motor voltages (V). Per-rotor effectiveness arrays describe damage.

Torques, rows (yaw, pitch, roll), with H = sum_i spin_i J_i Omega_i the rotors' angular momentum:
- aerodynamic  tau_a = (-sum spin_i c_Q,i Omega_i, sum pitch_arm_i c_T,i Omega_i, sum roll_arm_i c_T,i Omega_i)
- body gyro    tau_b = ((Jxx-Jyy) theta_dot phi_dot, (Jzz-Jxx) psi_dot phi_dot, (Jyy-Jzz) psi_dot theta_dot)
- rotor gyro   tau_r = (-sum spin_i J_i dOmega_i/dt, +phi_dot H, -theta_dot H)
The rotor terms are -omega x (0, 0, H) and the reaction of the rotors' acceleration; with the
paper's Kt,c < 0 (front and back spinning along +z) they carry the opposite sign of the printed
Eq. 3 in all three channels (`docs/design-notes.md` § Errata): the magnitudes are the same.
The gyroscopic expressions are Euler's rigid-body equations (−ω × Jω, −ω × H) written in the body
rates; the paper, and this model, put the Euler-angle rates in their place (exact at level attitude).
The functions take whichever rates (yaw, pitch, roll) they are given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.vehicle.params import HoverParams

N_BODY = 6


@dataclass(frozen=True)
class RotorState:
    """Per-rotor physical coefficients for a batch of runs (healthy or damaged).

    Attributes
    ----------
    thrust : ndarray of shape (n_runs, n_motors)
        Thrust per rotor speed c_T,i (N·s/rad).
    drag : ndarray of shape (n_runs, n_motors)
        Drag torque per rotor speed c_Q,i (N·m·s/rad).
    inertia : ndarray of shape (n_runs, n_motors)
        Rotating inertia J_i (kg·m²).
    """

    thrust: np.ndarray
    drag: np.ndarray
    inertia: np.ndarray

    @classmethod
    def healthy(cls, params: HoverParams, n_runs: int) -> RotorState:
        shape = (n_runs, params.n_motors)
        return cls(np.full(shape, params.thrust_coeff), np.full(shape, params.drag_coeff),
                   np.full(shape, params.jr))

    @classmethod
    def damaged(cls, params: HoverParams, loss: np.ndarray) -> RotorState:
        """Rotors that lost a share `loss` (n_runs, n_motors) of their blades: thrust, drag and the
        propeller's part of the inertia scale by (1 - loss)."""
        loss = np.asarray(loss, dtype=float)
        return cls(params.thrust_coeff * (1 - loss), params.drag_coeff * (1 - loss),
                   params.jr * (1 - params.prop_inertia_share * loss))


# -- the physics, one function per force or torque -------------------------------------------------
# Elementwise arithmetic on numbers or arrays, calling nothing: numpy calls them on arrays over runs
# (the vectorised model below), `quadfdd.plant._compiled` has numba compile these very functions for
# the closed loop (one lane's numbers at a time). A change of the physics is a change here only.


def rotor_accel(drive_gain, emf_damping, drag, inertia, omega, volts):
    """dΩ/dt of a rotor: J dΩ/dt = drive_gain·V − emf_damping·Ω − c_Q·Ω."""
    return (drive_gain * volts - (emf_damping + drag) * omega) / inertia


def rotor_steady_speed(drive_gain, emf_damping, drag, volts):
    """The rotor speed a motor settles at under `volts`: drive_gain·V / (emf_damping + c_Q)."""
    return drive_gain * volts / (emf_damping + drag)


def rotor_shares(spin, pitch_arm, roll_arm, thrust, drag, inertia, omega, omega_dot):
    """One rotor's shares of the torques: (its drag torque along its spin, its thrust's moments about
    pitch and roll, its angular momentum along its spin, that momentum's rate). Summed over the rotors,
    the first three give the aerodynamic torques and the last two the rotor gyroscopic ones."""
    t = thrust * omega
    return spin * drag * omega, pitch_arm * t, roll_arm * t, spin * inertia * omega, spin * inertia * omega_dot


def aerodynamic(drag_sum, pitch_sum, roll_sum):
    """Aerodynamic torques (yaw, pitch, roll) from the rotors' summed shares: −Σ spin c_Q Ω, Σ arm c_T Ω."""
    return -drag_sum, pitch_sum, roll_sum


def body_gyroscopic(jxx, jyy, jzz, r, q, p):
    """Body gyroscopic torques (yaw, pitch, roll) from the rates about yaw r, pitch q, roll p (the body
    rates; the stand model passes ψ̇, θ̇, φ̇)."""
    return (jxx - jyy) * q * p, (jzz - jxx) * r * p, (jyy - jzz) * r * q


def rotor_gyroscopic(q, p, h, h_dot):
    """Rotor gyroscopic and reaction torques (yaw, pitch, roll) from the rotors' momentum H and its rate."""
    return -h_dot, p * h, -q * h


def restoring(inertia, stiffness, offset, angle):
    """The stand's restoring torque about one axis: J (k·angle + c), with k (rad/s² per rad) and c
    (rad/s²) of `HoverParams.restoring_stiffness` and `restoring_offset` (zero: no such moment)."""
    return inertia * (stiffness * angle + offset)


def disturbance_step(d, phi, sigma_step, noise):
    """One control step of the Ornstein–Uhlenbeck torque disturbance: φ·d + σ√(1 − φ²)·noise."""
    return phi * d + sigma_step * noise


def saturate(volts, v_min, v_max):
    """The amplifier's output limits."""
    return np.minimum(np.maximum(volts, v_min), v_max)


# -- the model vectorised over runs ----------------------------------------------------------------


def rotor_acceleration(params: HoverParams, omega, volts, rotors: RotorState):
    """dOmega/dt of each rotor (`rotor_accel` of the params and rotors)."""
    return rotor_accel(params.drive_gain, params.emf_damping, rotors.drag, rotors.inertia, omega, volts)


def steady_rotor_speed(params: HoverParams, volts, rotors: RotorState):
    """Rotor speeds at which each motor settles under `volts` (`rotor_steady_speed`)."""
    return rotor_steady_speed(params.drive_gain, params.emf_damping, rotors.drag, volts)


def fault_torque(params: HoverParams, volts, volts_cmd, rotors: RotorState):
    """Torque disturbance (yaw, pitch, roll) of actuator faults, (n_runs, 3), at steady rotor speeds.

    What the vehicle's rotors produce for the voltages the drive applies (with their actual, possibly
    damaged coefficients) minus what healthy rotors and drive produce for the commanded voltages:
    a rotor fault's lost thrust and drag, a drive fault's voltage error, with the controller's response
    in both voltages. Zero for a healthy vehicle and for sensor faults.
    """
    healthy = RotorState.healthy(params, np.shape(volts)[0])
    actual = aerodynamic_torques(params, steady_rotor_speed(params, volts, rotors), rotors)
    nominal = aerodynamic_torques(params, steady_rotor_speed(params, volts_cmd, healthy), healthy)
    return actual - nominal


def aerodynamic_torques(params: HoverParams, omega, rotors: RotorState):
    """Aerodynamic torques (yaw, pitch, roll) of shape (n_runs, 3) from rotor speeds."""
    return np.stack(_aerodynamic(params, omega, rotors), axis=-1)


def body_gyroscopic_torques(params: HoverParams, rates):
    """Body gyroscopic torques (yaw, pitch, roll) from rates (yaw, pitch, roll), (..., 3): (r, q, p) or the
    stand model's (psi_dot, theta_dot, phi_dot)."""
    return np.stack(_body_gyroscopic(params, rates), axis=-1)


def rotor_gyroscopic_torques(params: HoverParams, rates, omega, omega_dot, rotors: RotorState):
    """Rotor gyroscopic and reaction torques (yaw, pitch, roll), (..., 3)."""
    return np.stack(_rotor_gyroscopic(params, rates, omega, omega_dot, rotors), axis=-1)


def restoring_torques(params: HoverParams, angles):
    """The stand's restoring torques (yaw, pitch, roll) at `angles` (psi, theta, phi), (..., 3)."""
    return np.stack(_restoring(params, angles), axis=-1)


def _airframe_arrays(af) -> tuple:
    """(spin, pitch arms, roll arms, (Jzz, Jyy, Jxx)) of an airframe as float arrays."""
    jxx, jyy, jzz = af.inertia
    return (np.asarray(af.spin, dtype=float), np.asarray(af.pitch_arm, dtype=float),
            np.asarray(af.roll_arm, dtype=float), np.array([jzz, jyy, jxx], dtype=float))


# the (yaw, pitch, roll) columns of each torque: `full_dynamics` sums them without stacking
def _shares(params: HoverParams, omega, omega_dot, rotors: RotorState) -> tuple:
    """The rotors' `rotor_shares` summed over the rotors (the last axis)."""
    spin, pitch_arm, roll_arm, _ = _airframe_arrays(params.airframe)
    shares = rotor_shares(spin, pitch_arm, roll_arm, rotors.thrust, rotors.drag, rotors.inertia, omega,
                          0.0 if omega_dot is None else omega_dot)
    total = np.add.reduce  # ndarray.sum without its Python wrapper: the same sums
    return tuple(total(s, axis=-1) for s in shares)


def _aerodynamic(params: HoverParams, omega, rotors: RotorState) -> tuple:
    drag, pitch, roll, _, _ = _shares(params, omega, None, rotors)
    return aerodynamic(drag, pitch, roll)


def _body_gyroscopic(params: HoverParams, rates) -> tuple:
    jxx, jyy, jzz = params.airframe.inertia
    return body_gyroscopic(jxx, jyy, jzz, rates[..., 0], rates[..., 1], rates[..., 2])


def _rotor_gyroscopic(params: HoverParams, rates, omega, omega_dot, rotors: RotorState) -> tuple:
    _, _, _, h, h_dot = _shares(params, omega, omega_dot, rotors)
    return rotor_gyroscopic(rates[..., 1], rates[..., 2], h, h_dot)


def _restoring(params: HoverParams, angles) -> tuple:
    inertia = _airframe_arrays(params.airframe)[3]
    return tuple(restoring(inertia[k], params.restoring_stiffness[k], params.restoring_offset[k], angles[..., k])
                 for k in range(3))


def full_dynamics(params: HoverParams, x, volts, rotors: RotorState, disturbance=None):
    """Time derivative of the full state, shape (n_runs, 6 + n_motors).

    The torques' columns summed straight into one output array (the numpy closed loop calls this four
    times a step, where each small call counts), in the compiled loop's order: aerodynamic + body
    gyroscopic + rotor gyroscopic, + disturbance, + restoring, over the inertia.

    Parameters
    ----------
    x : ndarray of shape (n_runs, 6 + n_motors)
    volts : ndarray of shape (n_runs, n_motors)
        Applied voltages (already saturated).
    rotors : RotorState
    disturbance : ndarray of shape (n_runs, 3), optional
        External torques (yaw, pitch, roll), N·m.
    """
    out = np.empty(x.shape)
    angles = x[:, :3]
    rates = x[:, 3:N_BODY]
    omega = x[:, N_BODY:]
    out[:, :3] = rates
    omega_dot = out[:, N_BODY:]
    omega_dot[...] = rotor_acceleration(params, omega, volts, rotors)
    drag, pitch, roll, h, h_dot = _shares(params, omega, omega_dot, rotors)
    torque = out[:, 3:N_BODY]
    for k, (aero, body, rotor) in enumerate(zip(aerodynamic(drag, pitch, roll), _body_gyroscopic(params, rates),
                                                rotor_gyroscopic(rates[:, 1], rates[:, 2], h, h_dot))):
        torque[:, k] = aero + body + rotor
    if disturbance is not None:
        torque += disturbance
    for k, tau in enumerate(_restoring(params, angles)):
        torque[:, k] += tau
    torque /= _airframe_arrays(params.airframe)[3]
    return out


def quasi_static_dynamics(params: HoverParams, x6, volts):
    """The full model with the motors at steady state (Ω = k_omega·V): derivative of the 6 body states.

    This is the model the prior model linearises: its Jacobian at hover equals (A, B).
    """
    x6 = np.atleast_2d(x6)
    volts = np.atleast_2d(volts)
    rotors = RotorState.healthy(params, x6.shape[0])
    omega = params.k_omega * volts
    x = np.concatenate([x6, omega], axis=-1)
    xdot = full_dynamics(params, x, volts, rotors)
    return xdot[:, :N_BODY]
