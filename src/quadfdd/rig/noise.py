"""The simulator's sensor model against the rig: angle quantisation and the rate noise spectrum."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.signal import welch

from quadfdd.core import schema
from quadfdd.data.dataset import sample_period
from quadfdd.plant.controller import LQRController
from quadfdd.plant.simulate import simulate
from quadfdd.vehicle.params import HoverParams
from quadfdd.vehicle.sensors import ENCODER_STEP

#: a stretch of the record where every reference holds still (s)
HOLD = (1.5, 4.9)


def quantisation(frame: pd.DataFrame, step: float = ENCODER_STEP) -> dict:
    """Share of the angles on the encoder grid, and the smallest nonzero change between samples (rad)."""
    ang = frame[schema.ANGLES].to_numpy()
    on_grid = float(np.mean(np.abs(ang / step - np.round(ang / step)) < 1e-6))
    d = np.abs(np.diff(ang, axis=0))
    smallest = float(d[d > 1e-12].min()) if np.any(d > 1e-12) else float("nan")
    return {"on_grid_share": on_grid, "smallest_change_rad": smallest, "encoder_step_rad": step}


def rate_spectra(frame: pd.DataFrame, params: HoverParams, hold=HOLD, seed: int = 0) -> dict:
    """Welch spectra (rad²/s² per Hz) of the rates in a hold: measured, and simulated at a constant setpoint.

    The simulated run holds the measured mean references of the stretch with the simulator's
    sensors (encoder quantisation, the 20 Hz derivative filter) and torque disturbance.
    """
    t = frame[schema.TIME].to_numpy()
    sel = (t >= hold[0]) & (t < hold[1])
    dt = sample_period(t)
    meas = frame.loc[sel, schema.EULER_RATES].to_numpy()
    setpoint = tuple(frame.loc[sel, schema.REFS].mean().to_numpy())
    n = int(sel.sum())
    settle = int(round(1.5 / dt))
    sim = simulate(1, samples=n + settle, params=params, log_rate=1 / dt, seed=seed,
                   controller=LQRController(setpoint=setpoint), x0=np.r_[setpoint, 0, 0, 0])
    simr = sim.rates[0, settle:]
    nper = min(512, n)
    f, pm = welch(meas - meas.mean(axis=0), fs=1 / dt, nperseg=nper, axis=0)
    _, ps = welch(simr - simr.mean(axis=0), fs=1 / dt, nperseg=nper, axis=0)
    return {"freq_hz": f, "measured": pm, "simulated": ps, "hold_s": hold,
            "rms_measured": meas.std(axis=0), "rms_simulated": simr.std(axis=0)}
