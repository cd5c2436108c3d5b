"""Closed-loop simulation of many runs at once: fixed-step RK4 at the control rate, zero-order hold.

Per control period: sensors read the true state, the LQR computes the commanded voltages, the drive
(and its faults) applies them, a random torque disturbance is drawn, and one RK4 step integrates
the full model with those inputs held.

Two loops run it: the numpy one below, vectorised over runs (the reference), and, when numba is
installed (the ``speed`` extra), `quadfdd.plant._compiled`, runs side by side in lanes and threads,
tested equal to the numpy loop to 1e-10 on the same seeds. Both call the same elementwise functions
for every force, torque, sensor, fault and the control law (`plant.dynamics`, `plant.faults`,
`plant.controller`, `vehicle.sensors`); the loops only compose them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import (
    N_BODY,
    RotorState,
    disturbance_step,
    fault_torque,
    full_dynamics,
    rotor_steady_speed,
    saturate,
)
from quadfdd.plant.faults import Fault, drive_output, effects_of, imbalance, sensor_error
from quadfdd.vehicle.kinematics import body_rates
from quadfdd.vehicle.params import HoverParams
from quadfdd.vehicle.sensors import DerivativeFilter, SensorConfig, quantize

CONTROL_RATE = 500.0  # Hz, the Quanser hardware loop
LOG_RATE = 50.0  # Hz: 155 samples cover 3.1 s, the closed-loop transient and a settled stretch
#: threads of the compiled closed loop (None: one per core); a pool worker sets 1
THREADS: int | None = None


def rk4_step(f, x, dt):
    """One classical Runge–Kutta step of x' = f(x)."""
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@dataclass
class SimResult:
    """Logged signals of a batch of runs, arrays of shape (n_runs, n_samples[, k]).

    Attributes
    ----------
    t : ndarray of shape (n_samples,)
    state : ndarray of shape (n_runs, n_samples, 6 + n_motors)
        True state [psi, theta, phi, psi_dot, theta_dot, phi_dot, Omega_1..n] (the Euler-angle rates).
    angles, rates : ndarray of shape (n_runs, n_samples, 3)
        Measured (quantised, possibly biased) angles and measured Euler-angle rates (psi_dot,
        theta_dot, phi_dot).
    volts, volts_true, volts_cmd : ndarray of shape (n_runs, n_samples, n_motors)
        Measured terminal voltages ``V*`` (what reaches the motors, after the drive and its faults), true
        applied voltages ``V*_true``, commanded voltages ``Vc*`` (the controller's output: what a Quanser
        hover logs, and what the paper's fine set monitors); `to_frame` names each in
        ``frame.attrs["voltages"]`` (`schema.voltage_kind`).
    omega : ndarray of shape (n_runs, n_samples, n_motors)
        Measured rotor speeds.
    faults : list of Fault or None, one per run
    fault_torque : ndarray of shape (n_runs, n_samples, 3)
        The actuator faults' torque disturbance (yaw, pitch, roll), N·m (`dynamics.fault_torque`):
        the ground truth of which channel a fault disturbs.
    """

    t: np.ndarray
    state: np.ndarray
    angles: np.ndarray
    rates: np.ndarray
    volts: np.ndarray
    volts_true: np.ndarray
    volts_cmd: np.ndarray
    omega: np.ndarray
    faults: list
    dt: float
    meta: dict = field(default_factory=dict)
    fault_torque: np.ndarray | None = None

    @property
    def n_runs(self) -> int:
        return self.state.shape[0]

    @property
    def body_rates(self) -> np.ndarray:
        """Measured body rates (r, q, p), (n_runs, n_samples, 3): the measured angles and Euler-angle
        rates through the exact kinematic relation (`vehicle.kinematics.body_rates`), the gyro the
        stand does not have."""
        return body_rates(self.angles, self.rates)

    @property
    def body_rates_true(self) -> np.ndarray:
        """True body rates (r, q, p) of the true state, (n_runs, n_samples, 3)."""
        return body_rates(self.state[..., :3], self.state[..., 3:N_BODY])

    def to_frame(self, run_ids=None, labels=None) -> pd.DataFrame:
        """One row per run and sample, columns as documented in `quadfdd.core.schema` and the README."""
        n_runs, n_s, _ = self.state.shape
        m = self.volts.shape[-1]
        run_ids = np.arange(n_runs) if run_ids is None else np.asarray(run_ids)
        labels = labels or [("healthy" if f is None else f.kind) for f in self.faults]
        cols: dict = {schema.RUN: np.repeat(run_ids, n_s), schema.TIME: np.tile(self.t, n_runs)}
        label_rows = []
        for lab, f in zip(labels, self.faults):
            info = {"fault_kind": "none", "fault_components": "", "fault_severity": 0.0,
                    "fault_onset": np.nan} if f is None else f.label()
            label_rows.append({"fault": lab, **info})
        for key in schema.LABEL_COLUMNS:
            cols[key] = np.repeat(np.array([r[key] for r in label_rows], dtype=object if key in
                                           ("fault", "fault_kind", "fault_components") else float), n_s)
        flat = lambda a: a.reshape(n_runs * n_s, -1)  # noqa: E731
        blocks = [
            (schema.ANGLES, self.angles), (schema.voltages(m), self.volts), (schema.EULER_RATES, self.rates),
            (schema.BODY_RATES, self.body_rates),
            (schema.rotor_speeds(m), self.omega), (schema.commanded(m), self.volts_cmd),
            (schema.true_of(schema.ANGLES + schema.EULER_RATES + schema.rotor_speeds(m)), self.state),
            (schema.true_of(schema.BODY_RATES), self.body_rates_true),
            (schema.true_of(schema.voltages(m)), self.volts_true),
        ]
        if self.fault_torque is not None:
            blocks.append((schema.FAULT_TORQUE, self.fault_torque))
        for names, arr in blocks:
            for name, col in zip(names, flat(arr).T):
                cols[name] = col
        frame = pd.DataFrame(cols)
        # which voltage each column is: terminal (V*, V*_true) or commanded (Vc*)
        frame.attrs["voltages"] = {c: schema.voltage_kind(c) for c in frame.columns if schema.voltage_kind(c)}
        return frame

    def plot(self, run: int = 0):
        """Angles (deg), voltages and rotor speeds of one run; returns the figure."""
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
        for k, name in enumerate(schema.ANGLES):
            axes[0].plot(self.t, np.rad2deg(self.angles[run, :, k]), label=name)
        axes[0].set_ylabel("angle (deg)")
        for i in range(self.volts.shape[-1]):
            axes[1].plot(self.t, self.volts[run, :, i], label=f"V{i + 1}")
            axes[2].plot(self.t, self.omega[run, :, i], label=f"Omega{i + 1}")
        axes[1].set_ylabel("voltage (V)")
        axes[2].set_ylabel("rotor speed (rad/s)")
        axes[2].set_xlabel("time (s)")
        for ax in axes:
            ax.legend(loc="upper right", fontsize=7, ncol=4)
        f = self.faults[run]
        fig.suptitle(f"run {run}: {'healthy' if f is None else f.kind + ' ' + str(f.components)}")
        return fig


def _check_positive(name, value):
    if not np.isfinite(value) or value <= 0:
        raise QuadfddError(f"{name} must be a positive number, got {value}")


def simulate(faults, *, samples: int = 155, params: HoverParams | None = None,
             controller: LQRController | None = None, sensors: SensorConfig | None = None,
             dt: float = 1 / CONTROL_RATE, log_rate: float = LOG_RATE, disturbance: float = 0.02,
             disturbance_tau: float = 0.05, seed=None, x0=None, reference=None,
             compiled: bool | None = None) -> SimResult:
    """Simulate one closed-loop run per entry of `faults` (None = healthy), all at once.

    Parameters
    ----------
    faults : list of Fault or None, or int
        One entry per run; an int n means n healthy runs.
    samples : int
        Logged samples per run, at `log_rate` (the first at t = 0).
    dt : float
        Control and integration step (s); the log period must be a whole number of steps.
    disturbance : float
        Standard deviation of the random torque disturbance, as a share of one motor's base torque
        on each channel (Kf·l·v_base for roll and pitch, kq·v_base for yaw).
    disturbance_tau : float
        Correlation time of the disturbance (s): an Ornstein–Uhlenbeck process (air flow, cables).
    seed : int or numpy.random.Generator
    x0 : ndarray of shape (6,) or (6 + n_motors,), optional
        Initial body state; default at rest at zero angles. With 6 entries the rotors start at the
        steady speed of the voltage the drive delivers at t = 0; with 6 + n_motors they start at
        the given speeds (rad/s).
    reference : callable or ndarray, optional
        The attitude setpoint (psi, theta, phi) in rad, default the controller's constant one:
        ``reference(t)`` at time t (s), returning shape (3,) or (n_runs, 3) (e.g. the measured rig's
        square waves), or an array sampled at every control step, shape (n_steps, 3) or
        (n_steps, n_runs, 3) with n_steps = (samples − 1) · steps per log period + 1.
    compiled : bool or None
        Run the compiled closed loop (numba, the ``speed`` extra); None (default) does when numba is
        installed, False runs the numpy loop. Both give the same numbers (to rounding).
    """
    params = params or HoverParams()
    controller = controller or LQRController()
    sensors = sensors or SensorConfig()
    faults, every = _checked_runs(faults, samples, dt, log_rate)
    rng = np.random.default_rng(seed)
    n_steps = (samples - 1) * every + 1
    setpoints = _setpoints(reference, controller.reference(), n_steps, len(faults), dt)
    loop = _Loop.start(params, controller, sensors, faults, dt, disturbance, disturbance_tau, rng, x0)
    logs = _empty_logs(loop.n, samples, params.n_motors)
    kernel = compiled_loop() if compiled is None or compiled else None
    if compiled and kernel is None:
        raise QuadfddError("the compiled simulator needs numba: pip install 'quadfdd[speed]'")
    if kernel is not None:
        _run_compiled(kernel, loop, setpoints, rng, every, n_steps, logs)
    else:
        _run_numpy(loop, setpoints, rng, every, n_steps, logs)
    return _result(logs, faults, rng, sensors, samples, every, dt, log_rate, disturbance)


def _checked_runs(faults, samples, dt, log_rate) -> tuple[list, int]:
    """(the runs' faults as a list, control steps per logged sample), or a QuadfddError saying what is wrong."""
    faults = [None] * faults if isinstance(faults, (int, np.integer)) else list(faults)
    if not faults:
        raise QuadfddError("nothing to simulate: give at least one run")
    if any(f is not None and not isinstance(f, Fault) for f in faults):
        raise QuadfddError("faults must be Fault objects or None; use quadfdd.plant.faults.fault_preset(name)")
    _check_positive("the time step dt", dt)
    _check_positive("the log rate", log_rate)
    if int(samples) != samples or samples < 1:
        raise QuadfddError(f"samples must be a positive whole number, got {samples}")
    every = 1.0 / (log_rate * dt)
    if abs(every - round(every)) > 1e-6 or round(every) < 1:
        raise QuadfddError(f"the log period 1/{log_rate} s must be a whole number of steps of {dt} s")
    return faults, int(round(every))


def _setpoints(reference, x_ref: np.ndarray, n_steps: int, n_runs: int, dt: float) -> np.ndarray:
    """The reference state at each control step: shape (1, 6) when constant, (n_steps, 6) when it changes
    alike for every run, (n_steps, n_runs, 6) when each run has its own."""
    if reference is None:
        return x_ref[None, :]
    if callable(reference):
        angles = np.array([np.asarray(reference(k * dt), dtype=float) for k in range(n_steps)])
    else:
        angles = np.asarray(reference, dtype=float)
    if angles.shape not in ((n_steps, 3), (n_steps, n_runs, 3)):
        raise QuadfddError(f"the reference gives setpoints of shape {angles.shape}; expected (3,) or "
                           f"(n_runs={n_runs}, 3) per step, over {n_steps} control steps")
    if not np.all(np.isfinite(angles)):
        raise QuadfddError("the reference holds NaN or infinite setpoints")
    return np.concatenate([angles, np.zeros(angles.shape[:-1] + (3,))], axis=-1)


class _Loop:
    """What stays fixed over a batch's closed loop, and the state it starts from."""

    @classmethod
    def start(cls, params, controller, sensors, faults, dt, disturbance, disturbance_tau, rng, x0) -> _Loop:
        self = cls()
        n, m = len(faults), params.n_motors
        self.params, self.controller, self.sensors, self.dt, self.n = params, controller, sensors, dt, n
        self.eff = eff = effects_of(faults, m)
        self.any_fault = any(f is not None for f in faults)
        self.gain = controller.gain(params)
        self.healthy = RotorState.healthy(params, n)
        self.damaged = RotorState.damaged(params, eff.blade_loss)
        af = params.airframe
        torque_scale = np.array([params.kq * params.v_base, params.kf * np.abs(af.pitch_arm).max() * params.v_base,
                                 params.kf * np.abs(af.roll_arm).max() * params.v_base])
        self.d_sigma = disturbance * torque_scale
        self.phi_ou = np.exp(-dt / disturbance_tau)
        self.x = _initial_state(params, eff, self.damaged, self.healthy, n, x0)
        self.dfilt = DerivativeFilter(dt, sensors.filter_hz, sensors.filter_zeta, (n, 3))
        self.dist = rng.standard_normal((n, 3)) * self.d_sigma
        self.stuck_at = eff.stuck_value.copy()
        self.vibrating = bool(np.any(eff.imbalance > 0))
        self.vib_amp = eff.imbalance * params.kf * np.abs(af.roll_arm).max() * params.v_base / params.omega_base**2
        self.rotor_angle = rng.uniform(0, 2 * np.pi, (n, m)) if self.vibrating else None
        return self


def _initial_state(params, eff, damaged: RotorState, healthy: RotorState, n: int, x0) -> np.ndarray:
    """The state [angles, rates, Omega_1..n] of every run at t = 0."""
    m = params.n_motors
    x = np.zeros((n, N_BODY + m))
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape not in ((N_BODY,), (N_BODY + m,)):
            raise QuadfddError(f"x0 must have 6 entries (angles and rates) or {N_BODY + m} (and rotor speeds), "
                               f"got shape {x0.shape}")
        x[:, :x0.shape[0]] = x0
        if x0.shape[0] > N_BODY:
            return x
    # rotors start at their own steady speed for the base voltage the drive delivers at t = 0: a
    # fault present from the first sample was there before logging started (no artificial spin-up)
    at0 = (eff.onset <= 0)[:, None]
    v0 = saturate(np.where(at0, drive_output(eff.drive_gain, eff.drive_bias, params.v_base), params.v_base),
                  params.v_min, params.v_max)
    v0 = np.where(at0 & eff.stuck & ~np.isnan(eff.stuck_value), eff.stuck_value, v0)
    drag0 = np.where(at0, damaged.drag, healthy.drag)
    x[:, N_BODY:] = rotor_steady_speed(params.drive_gain, params.emf_damping, drag0, v0)
    return x


def _empty_logs(n: int, samples: int, m: int) -> dict:
    return {k: np.empty((n, samples, w)) for k, w in
            (("state", N_BODY + m), ("angles", 3), ("rates", 3), ("v", m), ("vc", m), ("tau_f", 3))}


def _run_compiled(kernel, loop: _Loop, setpoints, rng, every: int, n_steps: int, logs: dict) -> None:
    """The closed loop in `_compiled.closed_loop`, filling `logs`."""
    params, eff, n, m = loop.params, loop.eff, loop.n, loop.params.n_motors
    af, sensors, dfilt = params.airframe, loop.sensors, loop.dfilt
    noise = rng.standard_normal((n_steps - 1, n, 3))  # the numpy loop's draws, in its order
    consts = np.zeros((4, max(m, 5)))
    consts[0, :5] = params.drive_gain, params.emf_damping, *af.inertia
    consts[1:, :m] = np.asarray(af.spin, dtype=float), np.asarray(af.pitch_arm), np.asarray(af.roll_arm)
    healthy, damaged = loop.healthy, loop.damaged
    restoring = np.array([params.restoring_stiffness, params.restoring_offset], dtype=float)
    args = (loop.x, consts, restoring, np.array([params.v_base, params.v_min, params.v_max]),
            np.stack([healthy.thrust, healthy.drag, healthy.inertia]),
            np.stack([np.broadcast_to(a, (n, m)) for a in (damaged.thrust, damaged.drag, damaged.inertia)]),
            eff.onset.astype(float), eff.drive_gain, eff.drive_bias, eff.stuck, eff.stuck_value, eff.sensor_bias,
            eff.sensor_drift, loop.vib_amp, loop.rotor_angle if loop.vibrating else np.zeros((n, m)), loop.vibrating,
            np.ascontiguousarray(loop.gain),
            np.ascontiguousarray(setpoints if setpoints.ndim == 3 else setpoints[:, None, :], dtype=float),
            np.array([sensors.encoder_step, 1.0 if sensors.rates == "filter" else 0.0]), dfilt.ad, dfilt.bd, dfilt.c,
            loop.dist, noise, loop.d_sigma, loop.phi_ou, loop.dt, every, n_steps, logs["state"], logs["angles"],
            logs["rates"], logs["v"], logs["vc"], logs["tau_f"])
    _in_threads(kernel, n, args)


def _run_numpy(loop: _Loop, setpoints, rng, every: int, n_steps: int, logs: dict) -> None:
    """The closed loop in numpy, vectorised over runs, filling `logs`: one control period per step."""
    params, eff, dt = loop.params, loop.eff, loop.dt
    x, dist, rotor_angle = loop.x, loop.dist, loop.rotor_angle
    for k in range(n_steps):
        t = k * dt
        active = t >= eff.onset - 1e-12
        ang, rates = _sense(loop, x, t, active)
        x_ref = setpoints[k] if len(setpoints) > 1 else setpoints[0]
        vc = loop.controller.command(params, np.concatenate([ang, rates], axis=1), x_ref, loop.gain)
        v = _drive(loop, vc, active)
        rotors = _select(active, loop.damaged, loop.healthy)
        if k % every == 0:
            j = k // every
            logs["state"][:, j], logs["angles"][:, j], logs["rates"][:, j] = x, ang, rates
            logs["v"][:, j], logs["vc"][:, j] = v, vc
            # a batch without faults applies the commanded voltages to healthy rotors: exactly zero
            logs["tau_f"][:, j] = fault_torque(params, v, vc, rotors) if loop.any_fault else 0.0
        if k == n_steps - 1:
            break
        x, rotor_angle = _integrate(loop, x, rotor_angle, v, rotors, dist, active)
        dist = disturbance_step(dist, loop.phi_ou, np.sqrt(1 - loop.phi_ou**2) * loop.d_sigma,
                                rng.standard_normal((loop.n, 3)))


def _sense(loop: _Loop, x, t: float, active) -> tuple[np.ndarray, np.ndarray]:
    """Measured angles (quantised, with sensor faults) and rates (derivative filter or true) of the state `x`."""
    eff, sensors = loop.eff, loop.sensors
    ang = quantize(x[:, :3], sensors.encoder_step)
    since = np.where(active, t - eff.onset, 0.0)[:, None]
    ang = ang + np.where(active[:, None], sensor_error(eff.sensor_bias, eff.sensor_drift, since), 0.0)
    # the filter's state feeds nothing else: with true rates it need not run
    return ang, (loop.dfilt.step(ang) if sensors.rates == "filter" else x[:, 3:N_BODY])


def _drive(loop: _Loop, vc, active) -> np.ndarray:
    """The voltages the drive applies for the commanded `vc`: its faults (gain, bias, stuck), then saturation."""
    eff, params = loop.eff, loop.params
    v = np.where(active[:, None], drive_output(eff.drive_gain, eff.drive_bias, vc), vc)
    newly = eff.stuck & active[:, None] & np.isnan(loop.stuck_at)
    loop.stuck_at[newly] = v[newly]
    v = np.where(eff.stuck & active[:, None], loop.stuck_at, v)
    return saturate(v, params.v_min, params.v_max)


def _integrate(loop: _Loop, x, rotor_angle, v, rotors, d_now, active):
    """One RK4 step of the full model with the voltages and the disturbance held: (state, rotor angles)."""
    params, m, dt = loop.params, loop.params.n_motors, loop.dt
    if loop.vibrating:
        amp = np.where(active[:, None], loop.vib_amp, 0.0)
        xa = rk4_step(lambda z: _with_imbalance(params, z, v, rotors, d_now, amp), np.hstack([x, rotor_angle]), dt)
        return xa[:, :N_BODY + m], xa[:, N_BODY + m:]
    return rk4_step(lambda z: full_dynamics(params, z, v, rotors, d_now), x, dt), rotor_angle


def _result(logs, faults, rng, sensors, samples, every, dt, log_rate, disturbance) -> SimResult:
    """The logged signals with the measurement noise of the voltage and rotor-speed readings added."""
    n, m = logs["v"].shape[0], logs["v"].shape[-1]
    noise_v = rng.standard_normal(logs["v"].shape) * sensors.voltage_noise
    noise_w = rng.standard_normal((n, samples, m)) * sensors.omega_noise
    return SimResult(
        t=np.arange(samples) * every * dt, state=logs["state"], angles=logs["angles"], rates=logs["rates"],
        volts=logs["v"] + noise_v, volts_true=logs["v"], volts_cmd=logs["vc"],
        omega=logs["state"][..., N_BODY:] + noise_w, faults=faults, dt=dt,
        meta={"control_rate_hz": 1 / dt, "log_rate_hz": log_rate, "disturbance": disturbance},
        fault_torque=logs["tau_f"],
    )


def _in_threads(kernel, n_runs: int, args) -> None:
    """Run `kernel(first, stop, *args)` over the runs, split into one range per core."""
    from concurrent.futures import ThreadPoolExecutor

    from quadfdd.core.threads import usable_cores

    cores = THREADS or usable_cores()
    parts = max(1, min(cores, n_runs // 8))  # a few runs do not pay for a thread
    bounds = np.linspace(0, n_runs, parts + 1).astype(int)
    if parts == 1:
        kernel(0, n_runs, *args)
        return
    with ThreadPoolExecutor(parts) as pool:
        for future in [pool.submit(kernel, a, b, *args) for a, b in zip(bounds[:-1], bounds[1:])]:
            future.result()


def compiled_loop():
    """`_compiled.closed_loop`, or None when numba is not installed."""
    try:
        from quadfdd.plant._compiled import closed_loop
    except ImportError:
        return None
    return closed_loop


def _with_imbalance(params, z, volts, rotors, disturbance, amp):
    """Derivative of [state, rotor angles] with the rotating torque of unbalanced rotors.

    `amp` (n_runs, n_motors) is the torque per (rad/s)² of each rotor; the torque rotates with the
    rotor angle in the roll-pitch plane (yaw unaffected)."""
    m = params.n_motors
    x, angle = z[:, :N_BODY + m], z[:, N_BODY + m:]
    omega = x[:, N_BODY:]
    pitch, roll, angle_rate = imbalance(amp, np.asarray(params.airframe.spin, dtype=float), omega, angle)
    vib = np.stack([np.zeros(len(z)), pitch.sum(-1), roll.sum(-1)], axis=-1)
    dx = full_dynamics(params, x, volts, rotors, disturbance + vib)
    return np.hstack([dx, angle_rate])


def _select(active, damaged: RotorState, healthy: RotorState) -> RotorState:
    if not active.any() or not np.any(damaged.thrust != healthy.thrust):
        return healthy
    a = active[:, None]
    return RotorState(np.where(a, damaged.thrust, healthy.thrust), np.where(a, damaged.drag, healthy.drag),
                      np.where(a, damaged.inertia, healthy.inertia))
