"""The measured rig as healthy test data: the stages fitted on the first part of the record, scored on the rest.

There is no faulty rig record, so what real data can say is how often the monitors alarm on a healthy
stand. The pipeline is `DoubleGranularityFDD` with the paper's fine set, once with the hybrid model's
secondary variables and once with the physics formulas', both with the rig-matched parameters. The
record is cut into runs of `RUN_S` seconds (the false-alarm budget counts runs, the calibration holds
each training run out in turn; the hybrid model's subspace term is identified over runs of that
length), monitored about one global mean (they do not start alike). The record has no rotor speeds; the rotor variables and
the hybrid model's rotor terms use the speeds the identified motor lag gives for the measured voltages
(`quadfdd.vehicle.motor.MotorLag` with the parameters' k_omega and tau_m), an estimate, not a reading.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.data.dataset import sample_period
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import StageVariables
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.vehicle.motor import MotorLag
from quadfdd.vehicle.params import HoverParams

#: share of the record the stages are fitted on (the rest is scored)
TRAIN_SHARE = 0.65
#: length of the runs the record is cut into (s): 6 or more fit in the training part
RUN_S = 2.0
#: 500 Hz -> 50 Hz, as the paper's experiment
DECIMATE = 10


def with_rotor_speeds(frame: pd.DataFrame, params: HoverParams) -> pd.DataFrame:
    """`frame` with the rotor speeds the motor lag of `params` gives for its voltages (when it has none)."""
    cols = schema.rotor_speeds(params.n_motors)
    if set(cols) <= set(frame.columns):
        return frame
    dt = sample_period(frame)
    omega = MotorLag(params.k_omega, params.tau_m).simulate(frame[schema.voltages(params.n_motors)].to_numpy(), dt)
    return frame.assign(**dict(zip(cols, omega.T)))


def split(frame: pd.DataFrame, share: float = TRAIN_SHARE, run_s: float = RUN_S) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(first part, rest) of a one-run record at `share` of its duration, each cut into runs of `run_s`
    seconds (each from t = 0; a last piece shorter than half a run is dropped)."""
    t = frame[schema.TIME].to_numpy(dtype=float) - float(frame[schema.TIME].iloc[0])
    cut = share * t[-1]
    parts = []
    for lo, hi, first_id in ((0.0, cut, 0), (cut, t[-1] + 1e-9, 1000)):
        inside = (t >= lo) & (t < hi)
        piece = frame[inside].copy()
        rel = t[inside] - lo
        block = np.floor(rel / run_s).astype(int)
        piece[schema.RUN] = first_id + block
        piece[schema.TIME] = rel - block * run_s
        counts = piece.groupby(schema.RUN).size()
        keep = counts[counts >= 0.5 * run_s / sample_period(t)].index
        parts.append(piece[piece[schema.RUN].isin(keep)].reset_index(drop=True))
    return parts[0], parts[1]


def healthy_scores(frame: pd.DataFrame, params: HoverParams, share: float = TRAIN_SHARE) -> list[dict]:
    """One row per secondary-variable source: the verdict on the held-out part and each stage's share of
    samples over its limits."""
    train, test = split(with_rotor_speeds(frame, params), share)
    rows = []
    for secondary in ("hybrid", "physics"):
        try:
            fdd = DoubleGranularityFDD(params=params, variables=StageVariables(fine="paper", secondary=secondary),
                                       centering="global", window=RunWindow(decimate=DECIMATE)).fit(train)
        except QuadfddError as exc:  # said, not hidden: what the real record does to the fit is a result
            rows.append({"secondary": secondary, "training runs": int(train[schema.RUN].nunique()),
                         "held-out runs": int(test[schema.RUN].nunique()), "not fitted": str(exc)})
            continue
        diags = fdd.diagnose(test)
        row = {"secondary": secondary, "training runs": int(train[schema.RUN].nunique()),
               "held-out runs": len(diags), "calibration": fdd.calibration_.get("status"),
               "runs alarmed": sum(bool(d.detected) for d in diags)}
        for stage in fdd.variables_:
            over = [np.asarray(d.stages[stage].over_limit()) for d in diags if stage in d.stages]
            row[f"{stage} samples over limit"] = round(float(np.mean(np.concatenate(over))), 3) if over else None
        rows.append(row)
    return rows


NOTE = ("There is no faulty rig record: the rig can only say how often the monitors alarm on a healthy stand. "
        "Fitted on the first {share:.0%} of the record, scored on the rest, in runs of {run_s:g} s; rotor speeds "
        "estimated by the identified motor lag. The detection stage (angles and voltages) is the same with either secondary "
        "variables, so is the verdict; the coarse and fine stages differ.")
