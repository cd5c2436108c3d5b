"""Nonlinearity of the hover's minor-effect terms, measured on the closed loop (paper Eq. 4, Remarks 1-3).

The open-loop attitude dynamics are double integrators, whose response to a sinusoid grows
without bound (the measure refuses it). So each term is measured as the stand flies: the LQR
loop of the simulator around hover, a sinusoid added to the attitude reference, and the term's
value read off the true state. The simulator's closed loop (`quadfdd.plant.simulate`: the
controller's one control law, RK4 at the 500 Hz control rate with the voltages held over a step)
does the work, one run per experiment; sensors are ideal and there is no disturbance, so that the
steady-state response is exactly periodic.

**Design: one excitation for every term.** The sinusoid drives the yaw, pitch and roll references
together (direction ``(1, 1, 1)`` by default): every product of two rates and every rotor term is
then excited by the same experiment, so one vectorised simulation of the whole amplitude-frequency
grid serves all six terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.nonlinearity import NonlinearityResult, nonlinearity_measure
from quadfdd.model.hybrid.terms import Term
from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import N_BODY
from quadfdd.plant.simulate import CONTROL_RATE, simulate
from quadfdd.vehicle.params import HoverParams
from quadfdd.vehicle.sensors import SensorConfig

#: steps whose terms are evaluated at once (bounds the temporary arrays: 100 rows × 500 × 8)
CHUNK = 500
#: the sweep measures the plant, not its sensors: true angles and rates, noise-free readings
IDEAL_SENSORS = SensorConfig(encoder_step=0.0, rates="true", voltage_noise=0.0, omega_noise=0.0)


@dataclass(frozen=True)
class Sweep:
    """An amplitude-frequency grid for the closed-loop measure.

    Attributes
    ----------
    amplitudes : tuple of float
        Reference amplitudes (rad). Kept small: the yaw gain is ~112 V/rad, so beyond ~1° the
        voltages saturate and the measure reports the saturation.
    frequencies : tuple of float
        Angular frequencies (rad/s), below the loop's bandwidth so the rates stay moderate.
    n_periods, n_transient_periods, transient_time
        Passed to `nonlinearity_measure`; 3 s of transient is ~8 time constants of the slowest
        closed-loop pole (-2.7 rad/s).
    """

    amplitudes: tuple
    frequencies: tuple
    n_periods: int = 2
    n_transient_periods: int = 1
    transient_time: float = 3.0

    @classmethod
    def grid(cls, n: int, low_frequency: float = 0.5) -> Sweep:
        """An n × n grid: 0.05°..0.5° and `low_frequency`..10 rad/s (log-spaced)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise QuadfddError(f"the sweep size must be a whole number >= 1, got {n!r}")
        amps = np.deg2rad(np.linspace(0.05, 0.5, n)) if n > 1 else np.deg2rad([0.25])
        freqs = np.geomspace(low_frequency, 10.0, n) if n > 1 else np.array([2.0])
        return cls(tuple(amps.tolist()), tuple(freqs.tolist()))


def closed_loop_terms(params: HoverParams, terms, u: np.ndarray, t: np.ndarray, *,
                      controller: LQRController | None = None, direction=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Values of `terms` in the closed loop whose attitude reference is ``setpoint + u * direction``.

    The loop is the simulator's (`quadfdd.plant.simulate`), one run per experiment, with ideal
    sensors (true angles and rates), no disturbance, logged at every control step and started at
    the reference with the rotors at their base speed.

    Parameters
    ----------
    params : HoverParams
    terms : sequence of Term
    u : ndarray of shape (n_signals, n_t)
        Reference deviation (rad) of each experiment, sampled at the control rate.
    t : ndarray of shape (n_t,)
        Sample times, step ``1 / CONTROL_RATE``.
    controller : LQRController, optional
    direction : array-like of shape (3,)
        Weights of the deviation on the (yaw, pitch, roll) references.

    Returns
    -------
    ndarray of shape (n_terms, n_signals, n_t)
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 2:
        raise QuadfddError(f"the reference deviations must be 2-D (n_signals, n_t), got shape {u.shape}")
    dt = 1.0 / CONTROL_RATE
    if len(t) > 1 and not np.isclose(t[1] - t[0], dt):
        raise QuadfddError(f"the closed loop runs at {CONTROL_RATE:g} Hz: sample the sweep with dt = {dt:g} s")
    controller = controller or LQRController()
    x_ref = controller.reference()
    direction = np.asarray(direction, dtype=float)
    n, n_t = u.shape
    # one setpoint per control step and experiment: (n_t, n_signals, 3)
    setpoints = x_ref[:3] + u.T[:, :, None] * direction
    x0 = np.concatenate([x_ref, np.full(params.n_motors, params.omega_base)])
    run = simulate(n, samples=n_t, params=params, controller=controller, sensors=IDEAL_SENSORS, dt=dt,
                   log_rate=CONTROL_RATE, disturbance=0.0, x0=x0, reference=setpoints)
    out = np.empty((len(terms), n, n_t))
    for start in range(0, n_t, CHUNK):
        stop = min(start + CHUNK, n_t)
        _evaluate(params, terms, run.state[:, start:stop], run.volts_true[:, start:stop], out[:, :, start:stop])
    return out


def _evaluate(params, terms, states, volts, out) -> None:
    """Fill `out` (n_terms, n, n_chunk) with the terms' values on `states` (n, n_chunk, width) and `volts`."""
    n, n_chunk, width = states.shape
    flat = states.reshape(n * n_chunk, width)
    v = volts.reshape(n * n_chunk, -1)
    for j, term in enumerate(terms):
        out[j] = term.value(params, flat[:, 3:N_BODY], flat[:, N_BODY:], v).reshape(n, n_chunk)


def measure_terms(params: HoverParams, terms, sweep: Sweep, *, controller: LQRController | None = None,
                  atol: float = 1e-12) -> dict[str, NonlinearityResult]:
    """The closed-loop nonlinearity of each term over `sweep`, from one shared simulation.

    Returns
    -------
    dict of str to NonlinearityResult
        By term name. A term that stays below `atol` (N·m RMS; the yaw body term when Jxx = Jyy)
        is the zero map, measure 0.
    """
    terms = list(terms)
    cache: dict = {}

    def system_of(j: int):
        def system(u, t):
            if "u" not in cache or cache["u"].shape != u.shape or not np.array_equal(cache["u"], u):
                cache["u"], cache["y"] = u.copy(), closed_loop_terms(params, terms, u, t, controller=controller)
            return cache["y"][j]
        return system

    return {term.name: nonlinearity_measure(
        system_of(j), sweep.amplitudes, sweep.frequencies, dt=1.0 / CONTROL_RATE, offset=0.0,
        n_periods=sweep.n_periods, n_transient_periods=sweep.n_transient_periods,
        transient_time=sweep.transient_time, atol=atol) for j, term in enumerate(terms)}


__all__ = ["Sweep", "Term", "closed_loop_terms", "measure_terms"]
