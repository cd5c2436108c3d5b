"""Nonlinearity of the hover's minor-effect terms, measured on the closed loop (SPEC §2.3).

The open-loop attitude dynamics are double integrators, whose response to a sinusoid grows
without bound (the measure refuses it). So each term is measured as the stand flies: the LQR
loop of the simulator around hover, a sinusoid added to the attitude reference, and the term's
value read off the true state. The plant's functions (`full_dynamics`, the torque terms, RK4 at
the 500 Hz control rate with the voltages held over a step) do the work; sensors are ideal and
there is no disturbance, so that the steady-state response is exactly periodic.

**Design: one excitation for every term.** The sinusoid drives the yaw, pitch and roll references
together (direction ``(1, 1, 1)`` by default): every product of two rates and every rotor term is
then excited by the same experiment, so one vectorised simulation of the whole amplitude-frequency
grid serves all six terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.errors import QuadfddError
from quadfdd.model.nonlinearity import NonlinearityResult, nonlinearity_measure
from quadfdd.model.terms import Term
from quadfdd.plant.controller import LQRController
from quadfdd.plant.dynamics import N_BODY, RotorState, full_dynamics
from quadfdd.plant.params import HoverParams
from quadfdd.plant.simulate import CONTROL_RATE, rk4_step

#: steps logged before the terms are evaluated on them at once (bounds memory: 100 rows × 500 × 8)
CHUNK = 500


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
    gain = controller.gain(params)
    x_ref = controller.reference()
    direction = np.asarray(direction, dtype=float)
    n = u.shape[0]
    rotors = RotorState.healthy(params, n)
    x = np.zeros((n, N_BODY + params.n_motors))
    x[:, :N_BODY] = x_ref
    x[:, N_BODY:] = params.omega_base
    out = np.empty((len(terms), n, u.shape[1]))
    n_t = u.shape[1]
    states = np.empty((min(CHUNK, n_t), n, N_BODY + params.n_motors))
    volts = np.empty((min(CHUNK, n_t), n, params.n_motors))
    ref = np.tile(x_ref, (n, 1))
    rhs = lambda z: full_dynamics(params, z, v, rotors)  # noqa: E731  (reads the held v of this step)
    for k in range(n_t):
        ref[:, :3] = x_ref[:3] + u[:, k:k + 1] * direction
        v = controller.command(params, x[:, :N_BODY], ref, gain)  # the simulator's control law
        states[k % CHUNK], volts[k % CHUNK] = x, v
        if k % CHUNK == CHUNK - 1 or k == n_t - 1:
            _evaluate(params, terms, states[:k % CHUNK + 1], volts[:k % CHUNK + 1], out[:, :, k - k % CHUNK:k + 1])
        x = rk4_step(rhs, x, dt)
    return out


def _evaluate(params, terms, states, volts, out) -> None:
    """Fill `out` (n_terms, n, n_chunk) with the terms' values over a chunk of logged steps."""
    n_chunk, n, width = states.shape
    flat = states.transpose(1, 0, 2).reshape(n * n_chunk, width)
    v = volts.transpose(1, 0, 2).reshape(n * n_chunk, -1)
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
