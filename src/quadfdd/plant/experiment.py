"""Datasets of simulated runs: healthy and faulty groups as in the paper's experiment (Section 5)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError
from quadfdd.plant.faults import fault_preset
from quadfdd.plant.simulate import simulate


def make_dataset(healthy_runs: int = 15, faults=("A",), runs: int = 12, samples: int = 155, seed=0,
                 severity: float | None = None, onset: float = 0.0, **sim_kwargs) -> pd.DataFrame:
    """Simulate `healthy_runs` healthy runs and `runs` runs of each named fault, one frame.

    Run ids count from 0 over the healthy runs first, then each fault group in order. Column
    `fault` holds the group's name ("healthy", "A", "B", "rotor:2", ...).
    """
    if healthy_runs < 0 or runs < 0:
        raise QuadfddError("run counts must be >= 0")
    faults = [faults] if isinstance(faults, str) else list(faults)
    names = ["healthy"] * healthy_runs
    objs = [None] * healthy_runs
    for name in faults:
        f = fault_preset(name, severity=severity, onset=onset)
        names += [name] * runs
        objs += [f] * runs
    if not objs:
        raise QuadfddError("nothing to simulate: ask for at least one healthy or faulty run")
    res = simulate(objs, samples=samples, seed=seed, **sim_kwargs)
    return res.to_frame(run_ids=np.arange(len(objs)), labels=names)
