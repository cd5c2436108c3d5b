"""Nonlinearity measure of a system from its steady-state response to sinusoids (paper Eq. 4).

The measure of Helbig, Marquardt and Allgöwer (2000) is how far a system's input-output behaviour
is from the best linear operator, relative to the output. Its harmonic lower bound drives the
system with u(t) = A sin(ωt), waits for the steady state y(t) = A0 + Σk Ak sin(kωt + φk), and
measures the share of the output that no linear operator could produce from that input: the DC
part and the harmonics k ≥ 2. A linear operator maps a sinusoid to a sinusoid of the same
frequency, so the fundamental is all the best linear operator can match.

Normalisation (the paper's Eq. 4 prints a ``1/A`` whose extraction is garbled; the cited sources
normalise by the output): the measure of one experiment is

    sqrt( (A0² + ½ Σ_{k≥2} Ak²) / (A0² + ½ Σ_{k≥1} Ak²) ),

the RMS of the output not at the input frequency over the RMS of the whole output, so it lies in
[0, 1] whatever the units. For ``y = u + 0.5 u²`` and ``u = sin(ωt)``: A0 = 0.25, A1 = 1, A2 = 0.25,
so the measure is sqrt(0.09375 / 0.59375) = 0.3974. With ``affine=True`` the best *affine*
operator may add a constant, so the DC part counts neither as nonlinear nor in the normalisation:
sqrt(½ Σ_{k≥2} Ak² / ½ Σ_{k≥1} Ak²) (0.2425 for the same map). The reported degree is the
supremum over the amplitude-frequency grid.

Power is taken over whole periods: the last `n_periods` periods of each frequency, after at least
`n_transient_periods` periods of the slowest one. The harmonic amplitudes come from a least-squares
fit of DC and harmonics 1..`n_harmonics` on that window, which equals the FFT bins when a period
spans a whole number of samples and stays exact (for band-limited outputs) when it does not.

Before the analysis the response must be periodic: the first and the last analysed period are
fitted separately and must agree to `periodic_tol`. A growing response (an open-loop unstable
plant such as the hover's double integrators) or a transient that has not died out is refused:
measure such a plant in closed loop.

Operating point (`offset`): the input becomes ``offset + A sin(ωt)`` and the output the deviation
``y - y0`` from the system's response ``y0`` to the constant input ``offset`` (simulated in the same
call, as one extra row). The measure then says how far the term is from a linear map in
deviation variables around the operating point, which is what a linearization there can offer.
A vector `offset` drives a multi-input system: every input is held at its offset and the sinusoid
is added to input `channel` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.model._checks import as_float_array, positive_int

#: fewest samples per period of the fastest sinusoid (the harmonic fit needs the 2nd harmonic)
MIN_SAMPLES_PER_PERIOD = 8


@dataclass(frozen=True)
class NonlinearityResult:
    """The nonlinearity measure over an amplitude-frequency grid.

    Attributes
    ----------
    amplitudes : ndarray of shape (n_amplitudes,)
        Sinusoid amplitudes A, in the input's unit.
    frequencies : ndarray of shape (n_frequencies,)
        Angular frequencies ω (rad/s).
    measure : ndarray of shape (n_amplitudes, n_frequencies)
        Lower bound of the nonlinearity measure for each (A, ω), in [0, 1].
    dc : ndarray of shape (n_amplitudes, n_frequencies)
        DC part A0 of the steady-state (deviation) output.
    harmonic_amplitudes : ndarray of shape (n_amplitudes, n_frequencies, n_harmonics)
        Amplitudes A1..A_n_harmonics of the steady-state output; NaN above the Nyquist limit.
    affine : bool
        Whether affine operators were allowed (DC dropped).
    """

    amplitudes: np.ndarray
    frequencies: np.ndarray
    measure: np.ndarray
    dc: np.ndarray
    harmonic_amplitudes: np.ndarray
    affine: bool

    @property
    def sup(self) -> float:
        """The nonlinearity degree: the supremum of the measure over the grid."""
        return float(np.max(self.measure))

    @property
    def argmax(self) -> tuple[float, float]:
        """The (amplitude, frequency) at which the supremum is reached."""
        i, j = np.unravel_index(np.argmax(self.measure), self.measure.shape)
        return float(self.amplitudes[i]), float(self.frequencies[j])

    def to_frame(self):
        """One row per (amplitude, frequency): columns amplitude, frequency, measure, dc, A1..An."""
        import pandas as pd

        a, w = np.meshgrid(self.amplitudes, self.frequencies, indexing="ij")
        data = {"amplitude": a.ravel(), "frequency": w.ravel(), "measure": self.measure.ravel(),
                "dc": self.dc.ravel()}
        for k in range(self.harmonic_amplitudes.shape[2]):
            data[f"A{k + 1}"] = self.harmonic_amplitudes[:, :, k].ravel()
        return pd.DataFrame(data)

    def plot(self, ax=None):
        """Plot the measure against frequency, one line per amplitude; returns the figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 4))
        else:
            fig = ax.figure
        for amp, row in zip(self.amplitudes, self.measure):
            ax.semilogx(self.frequencies, row, marker="o", label=f"A = {amp:g}")
        ax.set_xlabel("frequency ω (rad/s)")
        ax.set_ylabel("nonlinearity measure")
        ax.set_ylim(0, 1.05)
        ax.set_title(f"sup = {self.sup:.4f} at A = {self.argmax[0]:g}, ω = {self.argmax[1]:g}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
        return fig


def nonlinearity_measure(system, amplitudes, frequencies, *, dt: float, n_periods: int = 4,
                         n_transient_periods: int = 10, transient_time: float = 0.0,
                         affine: bool = False, offset=None,
                         channel: int = 0, n_harmonics: int = 10, periodic_tol: float = 1e-3,
                         atol: float = 0.0) -> NonlinearityResult:
    """Harmonic lower bound of the nonlinearity measure of `system`, swept over amplitudes and frequencies.

    Parameters
    ----------
    system : callable ``system(u, t) -> y``
        The system, vectorised over experiments. `u` has shape ``(n_signals, n_t)`` (scalar or no
        `offset`) or ``(n_signals, n_inputs, n_t)`` (vector `offset`), one row per experiment; `t`
        has shape ``(n_t,)``, uniform with step `dt` from 0. Returns `y` of shape
        ``(n_signals, n_t)``. A static map is just an elementwise function of `u`.
    amplitudes : array-like of shape (n_amplitudes,)
        Positive sinusoid amplitudes.
    frequencies : array-like of shape (n_frequencies,)
        Positive angular frequencies (rad/s).
    dt : float
        Sampling period of the simulation (s).
    n_periods : int
        Whole periods of each frequency analysed at the end of the run (at least 2, so that
        periodicity can be checked).
    n_transient_periods : int
        Periods of the slowest frequency simulated before the analysis window; faster sinusoids
        get a longer transient in periods.
    transient_time : float
        Least transient (s) before the analysis window, whatever the frequencies: set it to a few
        settling times of a closed loop swept at high frequencies only.
    affine : bool
        Allow affine operators: the DC part is dropped from the measure and its normalisation.
    offset : float or array-like of shape (n_inputs,), optional
        Operating point. The input is ``offset + A sin(ωt)`` and the output the deviation from
        the response to the constant `offset`. A vector drives a multi-input system (see `channel`).
    channel : int
        With a vector `offset`, the index of the input that carries the sinusoid.
    n_harmonics : int
        Harmonics fitted (DC and 1..n_harmonics); fewer when the sampling does not allow them.
    periodic_tol : float
        Largest relative change allowed between the first and the last analysed period.
    atol : float
        Experiments whose output RMS is at most `atol` count as the zero map, which is linear
        (measure 0); the default counts only an output that is exactly zero.

    Returns
    -------
    NonlinearityResult
        The measure for every (A, ω), its supremum ``.sup`` and ``.argmax``.

    Raises
    ------
    QuadfddError
        On bad arguments, an output of the wrong shape or not finite, or a response that is not
        periodic in steady state.
    """
    amps = _positive_vector("amplitudes", amplitudes)
    freqs = _positive_vector("frequencies", frequencies)
    if not (np.isscalar(dt) and np.isfinite(dt) and dt > 0):
        raise QuadfddError(f"dt must be a positive number of seconds, got {dt!r}")
    n_periods = positive_int("n_periods", n_periods, minimum=2)
    n_transient_periods = positive_int("n_transient_periods", n_transient_periods, minimum=0)
    n_harmonics = positive_int("n_harmonics", n_harmonics, minimum=2)
    if not periodic_tol > 0:
        raise QuadfddError(f"periodic_tol must be positive, got {periodic_tol!r}")
    samples_fastest = 2 * np.pi / (freqs.max() * dt)
    if samples_fastest < MIN_SAMPLES_PER_PERIOD:
        raise QuadfddError(
            f"dt = {dt:g} s gives only {samples_fastest:.1f} samples per period at ω = {freqs.max():g} "
            f"rad/s; use dt <= {2 * np.pi / (freqs.max() * MIN_SAMPLES_PER_PERIOD):.3g} s or lower frequencies"
        )

    if not (np.isscalar(transient_time) and transient_time >= 0):
        raise QuadfddError(f"transient_time must be a non-negative number of seconds, got {transient_time!r}")
    slowest = 2 * np.pi / freqs.min()
    duration = max(n_transient_periods * slowest, float(transient_time)) + n_periods * slowest
    t = np.arange(int(np.ceil(duration / dt)) + 1) * dt
    amp_grid, freq_grid = np.meshgrid(amps, freqs, indexing="ij")
    excitation = amp_grid.reshape(-1, 1) * np.sin(freq_grid.reshape(-1, 1) * t)
    u, has_baseline = _inputs(excitation, offset, channel)
    y = _call(system, u, t, n_rows=u.shape[0])
    if has_baseline:
        y = y[:-1] - y[-1]
    y = y.reshape(len(amps), len(freqs), len(t))

    measure = np.zeros((len(amps), len(freqs)))
    dc = np.zeros_like(measure)
    harm = np.full((len(amps), len(freqs), n_harmonics), np.nan)
    for j, w in enumerate(freqs):
        per_period = 2 * np.pi / (w * dt)
        n_win = int(round(n_periods * per_period))
        k_max = min(n_harmonics, int(per_period // 2) - 1)
        yw, tw = y[:, j, -n_win:], t[-n_win:]
        zero = np.sqrt(np.mean(yw**2, axis=1)) <= atol
        _check_periodic(yw[~zero], tw, w, k_max, int(round(per_period)), periodic_tol, amps[~zero])
        measure[:, j], dc[:, j], harm[:, j, :k_max] = _measure_window(yw, tw, w, k_max, affine)
        measure[zero, j] = 0.0
    return NonlinearityResult(amps, freqs, measure, dc, harm, bool(affine))


def _measure_window(y: np.ndarray, t: np.ndarray, w: float, k_max: int, affine: bool):
    """Measure, DC and harmonic amplitudes of each row of `y` over a window of whole periods.

    Returns arrays of shapes (n_rows,), (n_rows,) and (n_rows, k_max).
    """
    coef, residual_power = _harmonic_fit(y, t, w, k_max)
    amp_k = np.hypot(coef[1:k_max + 1], coef[k_max + 1:]).T
    # power from the fitted spectrum (Parseval over whole periods) plus what the fit left out:
    # exact even when the window is a fraction of a sample off whole periods
    total = coef[0] ** 2 + 0.5 * np.sum(amp_k**2, axis=1) + residual_power
    denom = total - coef[0] ** 2 if affine else total
    numer = np.clip(denom - 0.5 * amp_k[:, 0] ** 2, 0.0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        measure = np.where(denom > 0, np.sqrt(numer / denom), 0.0)
    return np.clip(measure, 0.0, 1.0), coef[0], amp_k


def _positive_vector(name: str, value) -> np.ndarray:
    arr = as_float_array(name, np.atleast_1d(value), ndim=1)
    if np.any(arr <= 0):
        raise QuadfddError(f"{name} must all be positive, got {arr.tolist()}")
    return arr


def _inputs(excitation: np.ndarray, offset, channel: int) -> tuple[np.ndarray, bool]:
    """The input array handed to the system, and whether its last row is the constant baseline."""
    if offset is None:
        return excitation, False
    off = as_float_array("offset", offset, ndim=(0, 1))
    n_sig, n_t = excitation.shape
    if off.ndim == 0:
        u = np.full((n_sig + 1, n_t), float(off))
        u[:n_sig] += excitation
        return u, True
    if isinstance(channel, bool) or not isinstance(channel, (int, np.integer)) or not 0 <= channel < off.size:
        raise QuadfddError(f"channel must be an input index in 0..{off.size - 1}, got {channel!r}")
    u = np.broadcast_to(off[None, :, None], (n_sig + 1, off.size, n_t)).copy()
    u[:n_sig, channel] += excitation
    return u, True


def _call(system, u: np.ndarray, t: np.ndarray, n_rows: int) -> np.ndarray:
    if not callable(system):
        raise QuadfddError(f"system must be a callable system(u, t) -> y, got {type(system).__name__}")
    y = np.asarray(system(u, t), dtype=float)
    if y.shape != (n_rows, len(t)):
        raise QuadfddError(
            f"system returned an array of shape {y.shape}; it must return one output row per input "
            f"row, shape ({n_rows}, {len(t)})"
        )
    if not np.all(np.isfinite(y)):
        raise QuadfddError(
            "system output is not finite (NaN or overflow): the response diverged; an open-loop "
            "unstable plant must be measured in closed loop"
        )
    return y


def _basis(t: np.ndarray, w: float, k_max: int) -> np.ndarray:
    """Columns 1, cos(kωt), sin(kωt) for k = 1..k_max: shape (n_t, 2 k_max + 1)."""
    kwt = np.outer(t, w * np.arange(1, k_max + 1))
    return np.hstack([np.ones((len(t), 1)), np.cos(kwt), np.sin(kwt)])


def _harmonic_fit(y: np.ndarray, t: np.ndarray, w: float, k_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares DC and harmonic coefficients of each row of `y` and the residual mean square.

    Returns coefficients of shape (2 k_max + 1, n_rows), ordered DC, cos 1..k_max, sin 1..k_max,
    and the mean square of what they leave unexplained, shape (n_rows,).
    """
    basis = _basis(t, w, k_max)
    # Normal equations: over (nearly) whole periods the basis is nearly orthogonal, its Gram
    # matrix close to N·diag(1, ½, ..., ½), so this is as accurate as an SVD solve and much faster.
    coef = np.linalg.solve(basis.T @ basis, basis.T @ y.T)
    residual = y - (basis @ coef).T
    return coef, np.mean(residual**2, axis=1)


def _check_periodic(y, t, w, k_max, n_one, tol, amps):
    """Refuse a response whose first and last analysed periods differ by more than `tol`."""
    if y.shape[0] == 0:
        return
    first = _harmonic_fit(y[:, :n_one], t[:n_one], w, k_max)[0]
    last = _harmonic_fit(y[:, -n_one:], t[-n_one:], w, k_max)[0]
    scale = np.linalg.norm(last, axis=0)
    change = np.linalg.norm(first - last, axis=0) / np.where(scale > 0, scale, 1.0)
    worst = int(np.argmax(change))
    if change[worst] > tol:
        raise QuadfddError(
            f"the response to A = {amps[worst]:g}, ω = {w:g} rad/s is not periodic in steady state "
            f"(its last analysed period differs from the first by {change[worst]:.2g}, tolerance "
            f"{tol:g}): the system is unstable or drifting (measure an open-loop unstable plant in "
            "closed loop), or its transient has not died out (raise n_transient_periods or "
            "transient_time)"
        )
