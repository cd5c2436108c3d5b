"""The physical motor: a first-order lag from voltage to rotor speed (it estimates rotor speeds without ESC rpm).

A first-order lag from the motor "voltage" V (normalised command × battery voltage) to the rotor
speed Omega, the same form as the hover-stand plant (``HoverParams.k_omega``, ``tau_m``):

    tau · dOmega/dt = k_omega · V − Omega

It is discretised exactly for a voltage held constant over each sample interval (zero-order hold):
Omega[k+1] = a · Omega[k] + (1 − a) · k_omega · V[k], a = exp(−dt / tau). Columns computed with it are
listed in ``FlightLog.meta["estimated"]``: they carry the command's information, not a measurement.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from quadfdd.errors import QuadfddError

#: 920 rpm/V (a common 10-inch-prop multirotor motor) at 80 % of its no-load speed, in rad/s per V
DEFAULT_K_OMEGA = 920.0 * 2.0 * np.pi / 60.0 * 0.8
#: spin-up time constant of a small brushless motor with its propeller (s)
DEFAULT_TAU = 0.05


@dataclass(frozen=True)
class MotorLag:
    """First-order motor: voltage -> rotor speed.

    Attributes
    ----------
    k_omega : float
        Steady-state rotor speed per volt (rad/s/V). Default 77.1 (920 rpm/V at 80 % of no-load speed).
    tau : float
        Time constant (s). Default 0.05.
    """

    k_omega: float = DEFAULT_K_OMEGA
    tau: float = DEFAULT_TAU

    def __post_init__(self):
        for name in ("k_omega", "tau"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise QuadfddError(f"MotorLag.{name} must be a positive number, got {value!r}")

    def steady_speed(self, voltage):
        """Rotor speed (rad/s) the motor settles at under a constant `voltage` (V)."""
        return self.k_omega * np.asarray(voltage, dtype=float)

    def decay(self, dt: float) -> float:
        """Share of the rotor speed that survives one interval `dt` (s): exp(-dt / tau)."""
        return float(np.exp(-dt / self.tau))

    def step(self, omega, voltage, dt: float):
        """Rotor speed after `dt` seconds under `voltage` held constant, starting from `omega`."""
        a = self.decay(dt)
        return a * np.asarray(omega, dtype=float) + (1.0 - a) * self.steady_speed(voltage)

    def simulate(self, voltage: np.ndarray, dt: float) -> np.ndarray:
        """Rotor speeds along a uniformly sampled voltage, starting at the steady state of the first sample.

        Parameters
        ----------
        voltage : ndarray of shape (n,) or (n, n_motors)
        dt : float
            Sample interval (s).

        Returns
        -------
        omega : ndarray, same shape as `voltage`
        """
        from scipy.signal import lfilter, lfiltic

        target = self.steady_speed(voltage)
        if target.shape[0] == 0:
            return target.copy()
        a = self.decay(dt)
        b_coef, a_coef = [0.0, 1.0 - a], [1.0, -a]
        cols = target.reshape(target.shape[0], -1)
        out = np.empty_like(cols)
        for j in range(cols.shape[1]):
            x = cols[:, j]
            zi = lfiltic(b_coef, a_coef, y=[x[0]], x=[x[0]])
            out[:, j], _ = lfilter(b_coef, a_coef, x, zi=zi)
        return out.reshape(target.shape)

    def to_dict(self) -> dict:
        """The parameters as a JSON-able dict."""
        return {k: float(v) for k, v in asdict(self).items()}
