"""The full nonlinear model (paper Eq. 3) with an explicit first-order motor per rotor.

All functions are vectorised over a leading batch axis (one row per simulated run).

State X = [psi, theta, phi, psi_dot, theta_dot, phi_dot, Omega_1..Omega_n] (rad, rad/s).
Input V = applied (terminal) motor voltages (V). Per-rotor effectiveness arrays describe damage.

Torques, rows (yaw, pitch, roll), with H = sum_i spin_i J_i Omega_i the rotors' angular momentum:
- aerodynamic  tau_a = (-sum spin_i c_Q,i Omega_i, sum pitch_arm_i c_T,i Omega_i, sum roll_arm_i c_T,i Omega_i)
- body gyro    tau_b = ((Jxx-Jyy) theta_dot phi_dot, (Jzz-Jxx) psi_dot phi_dot, (Jyy-Jzz) psi_dot theta_dot)
- rotor gyro   tau_r = (-sum spin_i J_i dOmega_i/dt, +phi_dot H, -theta_dot H)
The rotor terms are -omega x (0, 0, H) and the reaction of the rotors' acceleration; with the
paper's Kt,c < 0 (front and back spinning along +z) they carry the opposite sign of the printed
Eq. 3 in all three channels (`docs/design-notes.md` § Errata): the magnitudes are the same.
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


def rotor_acceleration(params: HoverParams, omega, volts, rotors: RotorState):
    """dOmega/dt of each rotor: J dΩ/dt = drive_gain·V − emf_damping·Ω − c_Q·Ω."""
    torque = params.drive_gain * volts - (params.emf_damping + rotors.drag) * omega
    return torque / rotors.inertia


def steady_rotor_speed(params: HoverParams, volts, rotors: RotorState):
    """Rotor speeds at which each motor settles under `volts`: drive_gain·V / (emf_damping + c_Q)."""
    return params.drive_gain * volts / (params.emf_damping + rotors.drag)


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
    """Body gyroscopic torques (yaw, pitch, roll) from rates (psi_dot, theta_dot, phi_dot), (..., 3)."""
    return np.stack(_body_gyroscopic(params, rates), axis=-1)


def rotor_gyroscopic_torques(params: HoverParams, rates, omega, omega_dot, rotors: RotorState):
    """Rotor gyroscopic and reaction torques (yaw, pitch, roll), (..., 3)."""
    return np.stack(_rotor_gyroscopic(params, rates, omega, omega_dot, rotors), axis=-1)


def _airframe_arrays(af) -> tuple:
    """(spin, pitch arms, roll arms, (Jzz, Jyy, Jxx)) of an airframe as float arrays."""
    jxx, jyy, jzz = af.inertia
    return (np.asarray(af.spin, dtype=float), np.asarray(af.pitch_arm, dtype=float),
            np.asarray(af.roll_arm, dtype=float), np.array([jzz, jyy, jxx], dtype=float))


# the (yaw, pitch, roll) columns of each torque: `full_dynamics` sums them without stacking
def _aerodynamic(params: HoverParams, omega, rotors: RotorState) -> tuple:
    spin, pitch_arm, roll_arm, _ = _airframe_arrays(params.airframe)
    thrust = rotors.thrust * omega
    total = np.add.reduce  # ndarray.sum without its Python wrapper: the same sums
    return (-total(spin * rotors.drag * omega, axis=-1), total(pitch_arm * thrust, axis=-1),
            total(roll_arm * thrust, axis=-1))


def _body_gyroscopic(params: HoverParams, rates) -> tuple:
    jxx, jyy, jzz = params.airframe.inertia
    r, q, p = rates[..., 0], rates[..., 1], rates[..., 2]
    return (jxx - jyy) * q * p, (jzz - jxx) * r * p, (jyy - jzz) * r * q


def _rotor_gyroscopic(params: HoverParams, rates, omega, omega_dot, rotors: RotorState) -> tuple:
    spin = _airframe_arrays(params.airframe)[0]
    h = np.add.reduce(spin * rotors.inertia * omega, axis=-1)
    h_dot = np.add.reduce(spin * rotors.inertia * omega_dot, axis=-1)
    q, p = rates[..., 1], rates[..., 2]
    return -h_dot, p * h, -q * h


def full_dynamics(params: HoverParams, x, volts, rotors: RotorState, disturbance=None):
    """Time derivative of the full state, shape (n_runs, 6 + n_motors).

    The torques' columns summed straight into one output array (the numpy closed loop calls this four
    times a step, where each small call counts); the same arithmetic as stacking the three torques.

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
    rates = x[:, 3:N_BODY]
    omega = x[:, N_BODY:]
    out[:, :3] = rates
    omega_dot = out[:, N_BODY:]
    omega_dot[...] = rotor_acceleration(params, omega, volts, rotors)
    torque = out[:, 3:N_BODY]
    for k, (aero, body, rotor) in enumerate(zip(_aerodynamic(params, omega, rotors), _body_gyroscopic(params, rates),
                                                _rotor_gyroscopic(params, rates, omega, omega_dot, rotors))):
        torque[:, k] = aero + body + rotor
    if disturbance is not None:
        torque += disturbance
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
