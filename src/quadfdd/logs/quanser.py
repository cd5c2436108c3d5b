"""Reader for the measured Quanser 3 DOF Hover files (MAT v5) into the project's dataset schema.

The folder holds ``sample_data_{yaw,pitch,roll}.mat`` (columns t, desired, measured, degrees) and
``sample_data_{Vf,Vb,Vr,Vl}.mat`` (columns t, V) for the front, back, right and left motors.

**Mapping.** Motors follow the project's order (`docs/design-notes.md` § Motor order and channels):
V1 front, V2 right, V3 back, V4 left. The project's equations (paper Eq. 1, not its Section 2) drive
roll φ with V1 − V3 (front − back) and pitch θ with V2 − V4 (right − left). Quanser names the axis
the front/back pair tilts *pitch*, so the file ``pitch`` becomes the project's ``phi`` and the file
``roll`` its ``theta``; ``yaw`` is ``psi``. The data confirm the mapping and its signs: a
least-squares fit of each measured angle's acceleration on the voltage differences gives +0.042
rad/s²/V on Vf − Vb for the file's pitch, +0.045 on Vr − Vl for the file's roll and −0.029 on Vf +
Vb − Vr − Vl for yaw, the signs of ``prior_model`` (Kt,c < 0).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.vehicle.sensors import DerivativeFilter, SensorConfig

#: project angle column -> file stem (the file's axis name)
ANGLE_FILES = {"psi": "yaw", "theta": "roll", "phi": "pitch"}
#: project voltage column -> file stem (motor position)
VOLTAGE_FILES = {"V1": "Vf", "V2": "Vr", "V3": "Vb", "V4": "Vl"}
#: the encoder step of the files' angles (deg): 8192 counts per revolution
FILE_ENCODER_STEP_DEG = 360.0 / 8192


def _load(folder: Path, stem: str, n_cols: int) -> np.ndarray:
    from scipy.io import loadmat

    path = folder / f"sample_data_{stem}.mat"
    if not path.is_file():
        raise UsageError(f"{folder}: no file {path.name}; the Quanser hover folder needs "
                           "sample_data_{yaw,pitch,roll,Vf,Vb,Vr,Vl}.mat")
    try:
        mat = loadmat(path)
    except Exception as exc:  # scipy raises several types for a bad file: one message
        raise QuadfddError(f"{path}: cannot be read as a MAT v5 file ({exc.__class__.__name__}: {exc})") from exc
    key = f"data_{stem}"
    arr = mat.get(key)
    if arr is None:
        names = [k for k in mat if not k.startswith("__")]
        raise QuadfddError(f"{path}: holds no variable {key!r} (it has {names})")
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n_cols:
        raise QuadfddError(f"{path}: {key} has shape {arr.shape}; expected (n, {n_cols})")
    return arr


def read_quanser_hover(folder, sensors: SensorConfig | None = None) -> pd.DataFrame:
    """Read the measured hover rig into one run of the dataset schema.

    Parameters
    ----------
    folder : path
        The folder with the seven ``sample_data_*.mat`` files.
    sensors : SensorConfig, optional
        Its derivative filter (``filter_hz``, ``filter_zeta``; Quanser's 20 Hz, 0.6 by default)
        turns the measured angles into rates, as the plant's sensors do.

    Returns
    -------
    DataFrame
        Columns ``run`` (0), ``t`` (s), ``psi, theta, phi`` (rad), their Euler-angle rates ``psi_dot,
        theta_dot, phi_dot`` (rad/s; the stand has no gyro, so no body rates), ``V1..V4``
        (V) and the references ``psi_ref, theta_ref, phi_ref`` (rad), one row per 2 ms sample.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise UsageError(f"{folder}: no such folder (expected the Quanser hover MAT files)")
    sensors = sensors or SensorConfig()
    angles = {col: _load(folder, stem, 3) for col, stem in ANGLE_FILES.items()}
    volts = {col: _load(folder, stem, 2) for col, stem in VOLTAGE_FILES.items()}
    t = angles["psi"][:, 0]
    for name, arr in list(angles.items()) + list(volts.items()):
        if arr.shape[0] != len(t) or not np.allclose(arr[:, 0], t):
            raise QuadfddError(f"{folder}: the time column of {name} differs from yaw's; the files are "
                               "not one recording")
    dt = np.diff(t)
    if len(t) < 3 or not np.allclose(dt, dt[0], rtol=1e-6) or dt[0] <= 0:
        raise QuadfddError(f"{folder}: the samples are not evenly spaced in time")
    meas = np.deg2rad(np.column_stack([angles[c][:, 2] for c in schema.ANGLES]))
    ref = np.deg2rad(np.column_stack([angles[c][:, 1] for c in schema.ANGLES]))
    dfilt = DerivativeFilter(float(dt[0]), sensors.filter_hz, sensors.filter_zeta, (3,))
    rates = np.array([dfilt.step(row) for row in meas])
    data = {schema.RUN: np.zeros(len(t), dtype=int), schema.TIME: t}
    data.update(dict(zip(schema.ANGLES, meas.T)))
    data.update(dict(zip(schema.EULER_RATES, rates.T)))
    data.update({c: volts[c][:, 1] for c in schema.voltages()})
    data.update(dict(zip(schema.REFS, ref.T)))
    frame = pd.DataFrame(data)
    values = frame.drop(columns=[schema.RUN]).to_numpy()
    if not np.all(np.isfinite(values)):
        raise QuadfddError(f"{folder}: the files hold NaN or infinite values")
    return frame
