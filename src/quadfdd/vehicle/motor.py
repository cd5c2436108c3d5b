"""The physical motor: a first-order lag from voltage to rotor speed (it estimates rotor speeds without ESC rpm).

A first-order lag from the motor "voltage" V (normalised command × battery voltage) to the rotor
speed Omega, the same form as the hover-stand plant (``HoverParams.k_omega``, ``tau_m``):

    tau · dOmega/dt = k_omega · V − Omega

It is discretised exactly for a voltage held constant over each sample interval (zero-order hold):
Omega[k+1] = a · Omega[k] + (1 − a) · k_omega · V[k], a = exp(−dt / tau). A command logged at sample k
acts from that sample on, so the speed at sample k answers the commands up to k − 1 (the simulator's
loop logs its state before the new voltage acts, the same way). `first_order_lag` is that one
discretisation, for every place that lags a signal (the log readers' estimated rotor speeds, the
effectiveness model, the rig's identification). Columns computed with it are listed in
``FlightLog.meta["estimated"]``: they carry the command's information, not a measurement.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import asdict, dataclass

import numpy as np

from quadfdd.core.errors import QuadfddError

#: 920 rpm/V (a common 10-inch-prop multirotor motor) at 80 % of its no-load speed, in rad/s per V
DEFAULT_K_OMEGA = 920.0 * 2.0 * np.pi / 60.0 * 0.8
#: spin-up time constant of a small brushless motor with its propeller (s)
DEFAULT_TAU = 0.05


def first_order_lag(x, dt: float, tau: float, state=None):
    """The first-order lag ``tau · dy/dt = x − y`` of samples `x` each held until the next, exact.

    y[k+1] = a · y[k] + (1 − a) · x[k] with a = exp(−dt / tau), along axis 0; ``tau <= 0`` is no lag
    (y = x).

    Parameters
    ----------
    x : ndarray of shape (n, ...)
    dt : float
        Sample interval (s).
    tau : float
        Time constant (s).
    state : ndarray of shape (1, ...), optional
        y at the first sample; default ``x[:1]``, as if the first sample had held before.

    Returns
    -------
    y : ndarray, same shape as `x`
    next_state : ndarray of shape (1, ...)
        y at the sample after the last: the `state` of the next chunk of the same signal.
    """
    x = np.asarray(x, dtype=float)
    if tau <= 0 or len(x) == 0:
        return x.copy(), x[-1:] if len(x) else state
    a = float(np.exp(-dt / tau))
    zi = x[:1] if state is None else np.asarray(state, dtype=float)
    return linear_filter([0.0, 1.0 - a], [1.0, -a], x, zi)


#: values (samples × columns) of IIR filters a process runs in Python floats before it imports lfilter:
#: the loop costs about 0.4 µs a value, importing scipy.signal 0.5-1 s, so a command that reads and scores
#: a few logs never imports it, and a long-running one (a fleet, a benchmark) pays for it once
PYTHON_BUDGET_VALUES = 1_000_000
_python_values = 0


def _in_python(size: int) -> bool:
    """Whether an IIR filter over `size` values runs in Python (counted against the budget)."""
    global _python_values
    if size == 0 or "scipy.signal" in sys.modules or _python_values + size > PYTHON_BUDGET_VALUES:
        return False
    _python_values += size
    return True


def linear_filter(b, a, x, zi):
    """``scipy.signal.lfilter(b, a, x, axis=0, zi=zi)`` for ``a[0] == 1``: (y, the final state), with
    lfilter's own arithmetic, bit for bit, without importing scipy.signal (0.5-1 s) where that is cheaper.

    lfilter runs a recursive (IIR) filter in direct form II transposed, sample by sample
    (y = z₀ + b₀x, zⱼ = zⱼ₊₁ + bⱼ₊₁x − aⱼ₊₁y), and an FIR filter over an array as ``numpy.convolve`` of
    each column plus the state. Both run here: one sample (a live stream's chunk: without lfilter's
    per-call cost, about 20 µs, five filters a sample), an array in Python floats until the process has
    filtered `PYTHON_BUDGET_VALUES` values so (a few logs), an FIR filter over any array; past that budget,
    or once scipy.signal is imported anyway, an IIR filter over an array goes to lfilter.
    """
    x = np.asarray(x, dtype=float)
    n = max(len(a), len(b))
    if len(a) < 2 and len(x) != 1:
        return _fir(np.asarray(b, dtype=float), x, np.asarray(zi, dtype=float))
    if len(x) != 1 and not _in_python(x.size):
        from scipy.signal import lfilter

        return lfilter(b, a, x, axis=0, zi=zi)
    b = np.concatenate([np.asarray(b, dtype=float), np.zeros(n - len(b))])
    a = np.concatenate([np.asarray(a, dtype=float), np.zeros(n - len(a))])
    zi = np.asarray(zi, dtype=float)
    if len(x) != 1:
        return _df2t_columns(b, a, x, zi)
    row = x[0]
    y = zi[0] + b[0] * row
    z = np.empty_like(zi)
    for j in range(n - 2):
        z[j] = zi[j + 1] + row * b[j + 1] - y * a[j + 1]
    z[n - 2] = row * b[n - 1] - y * a[n - 1]
    return y[None], z


def _fir(b, x, zi):
    """`linear_filter` of an FIR filter over an array, as lfilter computes it: each column convolved with
    `b`, the state added to the first outputs; the final state is the convolution's tail."""
    full = np.apply_along_axis(lambda col: np.convolve(b, col), 0, x)
    full[:len(zi)] += zi
    return full[:len(x)], full[len(x):]


def _df2t_columns(b, a, x, zi):
    """`linear_filter` of an array, column by column in Python floats (lfilter's order of operations)."""
    n = len(b)
    shape = x.shape
    cols = x.reshape(len(x), -1).T.tolist()
    state = zi.reshape(n - 1, -1)
    y, z = np.empty((len(cols), len(x))), np.empty_like(state)
    b, a = b.tolist(), a.tolist()
    b0, b1, a1 = b[0], b[1], a[1]
    for c, col in enumerate(cols):
        out = []
        if n == 2:  # first order, the common case: one state
            z0 = float(state[0, c])
            for v in col:
                yk = z0 + b0 * v
                z0 = v * b1 - yk * a1
                out.append(yk)
            z[0, c] = z0
        else:
            zc = state[:, c].tolist()
            for v in col:
                yk = zc[0] + b0 * v
                for j in range(n - 2):
                    zc[j] = zc[j + 1] + v * b[j + 1] - yk * a[j + 1]
                zc[n - 2] = v * b[n - 1] - yk * a[n - 1]
                out.append(yk)
            z[:, c] = zc
        y[c] = out
    return y.T.reshape(shape), z.reshape(zi.shape)


@functools.lru_cache(maxsize=256)
def _decay(dt: float, tau: float) -> float:
    # a live stream steps by the same few intervals (whole ms) again and again: numpy's exp once per interval
    return float(np.exp(-dt / tau))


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
        return _decay(dt, self.tau)

    def step(self, omega, voltage, dt: float):
        """Rotor speed after `dt` seconds under `voltage` held constant, starting from `omega`; lists of plain
        floats (one sample of each motor, as the live stream steps them) give a list, by the same arithmetic."""
        a = self.decay(dt)
        if type(omega) is list and type(voltage) is list:
            k = self.k_omega
            return [a * w + (1.0 - a) * (k * v) for w, v in zip(omega, voltage)]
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
        return first_order_lag(self.steady_speed(voltage), dt, self.tau)[0]

    def to_dict(self) -> dict:
        """The parameters as a JSON-able dict."""
        return {k: float(v) for k, v in asdict(self).items()}
