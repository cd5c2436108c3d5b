"""Sensors of the hover stand: quantised encoders, the derivative filter for rates, noisy readings."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from quadfdd.core.errors import QuadfddError

ENCODER_STEP = 2 * np.pi / 8192  # rad: 8192 counts per revolution


@dataclass(frozen=True)
class SensorConfig:
    """What is measured and how well.

    Attributes
    ----------
    encoder_step : float
        Angle quantisation (rad); 0 disables it.
    rates : {"filter", "true"}
        Euler-angle rates from the Quanser derivative filter on the quantised angles, or the true ones.
    filter_hz, filter_zeta : float
        Natural frequency (Hz) and damping of the second-order derivative filter (Quanser: 20 Hz, 0.6).
    voltage_noise : float
        Standard deviation of the voltage readings (V).
    omega_noise : float
        Standard deviation of the rotor-speed readings (rad/s): an ESC / tachometer reading.
    """

    encoder_step: float = ENCODER_STEP
    rates: str = "filter"
    filter_hz: float = 20.0
    filter_zeta: float = 0.6
    voltage_noise: float = 0.01
    omega_noise: float = 2.0

    def __post_init__(self):
        if self.rates not in ("filter", "true"):
            raise QuadfddError(f"SensorConfig.rates must be 'filter' or 'true', got {self.rates!r}")
        for name in ("encoder_step", "voltage_noise", "omega_noise"):
            if getattr(self, name) < 0:
                raise QuadfddError(f"SensorConfig.{name} must be >= 0")


def quantize(angle, step: float):
    """Encoder reading of `angle`: the nearest multiple of `step` (identity when step is 0)."""
    if step == 0:
        return angle
    return np.round(angle / step) * step


def filter_step(z0, z1, y, ad, bd, c):
    """One period of the derivative filter in state form: (rate estimate, next z0, next z1) for the
    input `y`; elementwise, so numpy runs it over arrays and numba compiles it for the closed loop."""
    rate = z0 * c[0] + z1 * c[1]
    return (rate, z0 * ad[0, 0] + z1 * ad[0, 1] + y * bd[0], z0 * ad[1, 0] + z1 * ad[1, 1] + y * bd[1])


class DerivativeFilter:
    """H(s) = wn² s / (s² + 2 ζ wn s + wn²), discretised exactly for a zero-order-held input.

    State z of shape (n_runs, n_channels, 2); `step(y)` returns the rate estimate for the current
    sample and advances the state by one period.
    """

    def __init__(self, dt: float, hz: float, zeta: float, shape):
        wn = 2 * np.pi * hz
        a = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
        b = np.array([0.0, 1.0])
        big = np.zeros((3, 3))
        big[:2, :2], big[:2, 2] = a * dt, b * dt
        e = expm(big)
        self.ad, self.bd = e[:2, :2], e[:2, 2]
        self.c = np.array([0.0, wn**2])
        self.z = np.zeros(tuple(shape) + (2,))

    def step(self, y):
        out, z0, z1 = filter_step(self.z[..., 0], self.z[..., 1], y, self.ad, self.bd, self.c)
        self.z = np.stack([z0, z1], axis=-1)
        return out
