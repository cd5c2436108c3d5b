"""Rates over many diagnosed runs: detection, false alarms, delay, channel / type / component isolation.

Ground truth comes from the dataset's labels and the simulator's physics, never from inside the
procedure:
- the true component type of a fault kind: rotor -> rotor, motor and stuck -> motor, sensor -> none;
- the true components: the label's `fault_components`;
- the true channel, from physics (`physical_channels`): the axis whose mean fault torque (the
  simulator's `fault_torque_*` columns: lost thrust and drag, or the drive's voltage error, with the
  controller's response) is largest in units of that axis's healthy torque variability (the standard
  deviation of the healthy aerodynamic torque on that axis). Two axes within `TIE_SHARE` of each
  other are both true. For a sensor fault (no torque), the biased angle's channel. A diagnosis
  isolates the channel when its first candidate is a true one. The chance level of a class is the
  share of the three channels that count as true (1/3 for one true channel).
- The looser truth of earlier versions is kept beside it as ``channel_accuracy_acting``: every channel
  a faulty motor acts on (yaw always), whose chance level is 2/3 for one actuator and 1 for Fault B.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.fdd.budget.peak_limits import binomial_interval
from quadfdd.fdd.variables import CHANNEL_OF_ANGLE

TYPE_OF_KIND = {"rotor": "rotor", "motor": "motor", "stuck": "motor", "sensor": "none"}
AXES = schema.AXES
#: two axes whose normalised fault torques differ by less than this share of the larger are both true
TIE_SHARE = 0.10


def healthy_torque_spread(frame, params) -> np.ndarray:
    """Standard deviation (yaw, pitch, roll) of the healthy aerodynamic torque over the rows of `frame`.

    Uses the true rotor speeds (``Omega*_true``) when present, else the measured ones.
    """
    from quadfdd.core import schema
    from quadfdd.plant.dynamics import RotorState, aerodynamic_torques

    names = schema.rotor_speeds(params.n_motors)
    true = schema.true_of(names)
    omega = frame[true if all(c in frame for c in true) else names].to_numpy(dtype=float)
    tau = aerodynamic_torques(params, omega, RotorState.healthy(params, len(omega)))
    return tau.std(axis=0)


def physical_channels(run, spread) -> list[str] | None:
    """The channel(s) a run's fault disturbs most (module docstring); None without fault torque."""
    from quadfdd.core import schema

    if not all(c in run for c in schema.FAULT_TORQUE):
        return None
    z = np.abs(run[schema.FAULT_TORQUE].to_numpy(dtype=float).mean(axis=0)) / np.maximum(spread, 1e-300)
    if not np.any(z > 0):
        return None
    top = z.max()
    return sorted(AXES[i] for i in np.flatnonzero(z >= (1 - TIE_SHARE) * top))


def truth_of(label_row: dict, airframe, physical: list | None = None) -> dict:
    """Expected channels, component type and components of one labelled run.

    `physical`: the run's channels from physics (`physical_channels`); without it (or for a sensor
    fault) the channel truth is the acting set, as in earlier versions.
    """
    kind = label_row.get("fault_kind", "none")
    comps = str(label_row.get("fault_components", "") or "")
    if kind in ("none", "", None) or label_row.get("fault") == "healthy":
        return {"faulty": False}
    if kind == "sensor":
        chans = sorted({CHANNEL_OF_ANGLE[c] for c in comps.split(",") if c})
        return {"faulty": True, "channels": chans, "channels_acting": chans, "channel_truth": "sensor",
                "component_type": "none", "components": []}
    motors = [int(c) for c in comps.split(",") if c]
    acting = sorted({ch for m in motors for ch in airframe.channels_of_motor(m)})
    return {"faulty": True, "channels": physical or acting, "channels_acting": acting,
            "channel_truth": "physics" if physical else "acting", "component_type": TYPE_OF_KIND.get(kind, kind),
            "components": sorted(motors)}


def run_record(diag, truth: dict, t2_alarm_rate: float) -> dict:
    """One run's verdict against its truth."""
    rec = {"run": diag.run, "label": diag.label, "detected": diag.detected, "delay": diag.delay,
           "channels": diag.channels, "channel_by_type": diag.channel_by_type,
           "physics_channel": diag.physics_channel, "component_type": diag.component_type,
           "components": diag.components, "explained": diag.explained,
           "sample_alarm_rate": t2_alarm_rate}
    if truth.get("faulty"):
        first = diag.channels[0] if diag.channels else None
        rec["true_channels"] = truth["channels"]
        rec["channel_ok"] = first is not None and first in truth["channels"]
        rec["channel_acting_ok"] = first is not None and first in truth.get("channels_acting", truth["channels"])
        rec["channel_chance"] = len(truth["channels"]) / len(AXES)
        rec["channel_acting_chance"] = len(truth.get("channels_acting", truth["channels"])) / len(AXES)
        rec["type_ok"] = diag.component_type == truth["component_type"]
        rec["components_ok"] = sorted(diag.components) == truth["components"]
    return rec


def sample_alarm_rate(diag) -> float:
    """Share of the run's samples where the detection stage is over a limit."""
    return float(np.mean(diag.stages["detection"].over_limit()))


def summarize(diagnoses, labels: dict, airframe, physical: dict | None = None) -> dict:
    """Group runs by label and compute the rates.

    Parameters
    ----------
    diagnoses : list of Diagnosis
    labels : dict run -> dict of label columns (fault, fault_kind, fault_components, ...)
    physical : dict run -> list of str, optional
        Each run's channels from physics (`physical_channels`).
    """
    groups: dict = {}
    physical = physical or {}
    for d in diagnoses:
        lab = labels.get(d.run, {"fault": d.label or "unlabelled"})
        truth = truth_of(lab, airframe, physical.get(d.run))
        rec = run_record(d, truth, sample_alarm_rate(d))
        g = groups.setdefault(str(lab.get("fault", "unlabelled")), {"truth": truth, "runs": []})
        g["runs"].append(rec)
    out = {}
    for name, g in groups.items():
        out[name] = {**group_rates(g["runs"], g["truth"]), "runs": g["runs"]}
    return out


def group_rates(runs: list[dict], truth: dict) -> dict:
    """Rates of one group of run records (from `run_record`) that share a truth (from `truth_of`)."""
    det = [r for r in runs if r["detected"]]
    s = {"n_runs": len(runs), "detection_rate": len(det) / len(runs),
         "sample_alarm_rate": float(np.mean([r["sample_alarm_rate"] for r in runs]))}
    if truth.get("faulty"):
        s["expected"] = {k: v for k, v in truth.items() if k != "faulty"}
        delays = [r["delay"] for r in det if r["delay"] is not None]
        s["mean_delay_samples"] = float(np.mean(delays)) if delays else None
        for key in ("channel_ok", "channel_acting_ok", "type_ok", "components_ok"):
            vals = [r.get(key) for r in runs]  # None: a method that cannot answer this (N/A)
            s[key.replace("_ok", "_accuracy")] = None if any(v is None for v in vals) else float(np.mean(vals))
        for key in ("channel_chance", "channel_acting_chance"):
            vals = [r[key] for r in runs if r.get(key) is not None]
            s[key] = float(np.mean(vals)) if vals else None
        s["true_channel"] = _mode([",".join(r["true_channels"]) for r in runs if r.get("true_channels")])
        s["physics_channel"] = _mode([r["physics_channel"] for r in det])
        s["top_channel"] = _mode([r["channels"][0] for r in det if r["channels"]])
        types = sorted({t for r in det for t in r["channel_by_type"]})
        s["channel_by_type"] = {t: _mode([r["channel_by_type"].get(t) for r in det]) for t in types}
    else:
        s["false_alarm_rate"] = s["detection_rate"]
        s["false_alarm_ci95"] = list(binomial_interval(len(det), len(runs)))
    return s


def _mode(values):
    values = [v for v in values if v is not None]
    if not values:
        return None
    names, counts = np.unique(values, return_counts=True)
    return {str(n): int(c) for n, c in sorted(zip(names, counts), key=lambda x: -x[1])}


def labels_of(frame) -> dict:
    """run -> label dict, from a dataset's label columns."""
    from quadfdd.core import schema

    cols = [c for c in schema.LABEL_COLUMNS if c in frame.columns]
    if schema.RUN not in frame.columns or not cols:
        return {}
    first = frame.groupby(schema.RUN)[cols].first()
    return {int(r): row.to_dict() for r, row in first.iterrows()}
