"""The Tennessee Eastman benchmark of a `PCAMonitor`: detection and false-alarm rates per fault."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError
from quadfdd.data.tep_data import SAMPLE_PERIOD_MIN, TEPData, fault_name, load_tep
from quadfdd.monitoring.pca import PCAMonitor

_RATES = ("t2_detection", "spe_detection", "any_detection", "t2_false_alarm", "spe_false_alarm",
          "any_false_alarm")


@dataclass(frozen=True)
class TEPEvaluation:
    """Rates of a monitor on the TEP test sets.

    Attributes
    ----------
    monitor : PCAMonitor
        The monitor fitted on ``d00.dat``.
    faults : ndarray of shape (k,)
        Fault numbers evaluated (0 = healthy test set).
    rates : ndarray of shape (k, 6)
        Per fault: detection rates after onset (T², SPE, either) and false-alarm rates before
        onset (T², SPE, either), as fractions.
    first_alarm : ndarray of shape (k,)
        Samples from onset to the first alarm of either statistic after onset (-1: none).
    onset : int
        Number of healthy samples at the start of each test set.
    """

    monitor: PCAMonitor
    faults: np.ndarray
    rates: np.ndarray
    first_alarm: np.ndarray
    onset: int

    def to_frame(self) -> pd.DataFrame:
        """One row per fault: name, the six rates (fractions) and the first-alarm delay (min)."""
        frame = pd.DataFrame(self.rates, columns=list(_RATES),
                             index=pd.Index(self.faults, name="fault"))
        frame.insert(0, "name", [fault_name(int(f)) for f in self.faults])
        delay = np.where(self.first_alarm >= 0, self.first_alarm * SAMPLE_PERIOD_MIN, np.nan)
        frame["first_alarm_min"] = delay
        return frame

    def to_dict(self) -> dict:
        """JSON-able summary: limits, components and the per-fault table."""
        frame = self.to_frame().reset_index()
        records = frame.astype(object).where(frame.notna(), None).to_dict(orient="records")
        return {"n_components": int(self.monitor.n_components_), "alpha": self.monitor.alpha,
                "t2_limit": self.monitor.t2_limit_, "spe_limit": self.monitor.spe_limit_,
                "onset": self.onset, "faults": records}

    def plot(self, ax=None):
        """Bar chart of T² and SPE detection rates per fault; returns the figure."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(10, 3.5))
        x = np.arange(self.faults.size)
        ax.bar(x - 0.2, 100 * self.rates[:, 0], width=0.4, label="T²")
        ax.bar(x + 0.2, 100 * self.rates[:, 1], width=0.4, label="SPE")
        ax.set_xticks(x, [str(int(f)) for f in self.faults])
        ax.set_xlabel("fault IDV(k)")
        ax.set_ylabel("detection rate after onset (%)")
        ax.set_ylim(0, 100)
        ax.legend()
        return ax.figure


def evaluate_tep(data, n_components=11, alpha: float = 0.99, t2_limit: str = "f",
                 spe_limit: str = "jackson-mudholkar") -> TEPEvaluation:
    """Fit a `PCAMonitor` on the TEP training set and score every test set.

    Parameters
    ----------
    data : TEPData or path-like
        Loaded data, or the folder of the Braatz files.
    n_components, alpha, t2_limit, spe_limit
        Passed to `PCAMonitor`.

    Returns
    -------
    TEPEvaluation
    """
    if not isinstance(data, TEPData):
        data = load_tep(data)
    _check_test_lengths(data)
    monitor = PCAMonitor(n_components=n_components, alpha=alpha, t2_limit=t2_limit,
                         spe_limit=spe_limit).fit(data.train)
    faults = np.array(sorted(data.test))
    rates, first = np.empty((faults.size, len(_RATES))), np.empty(faults.size, dtype=int)
    for row, fault in enumerate(faults):
        alarms = monitor.alarms(data.test[int(fault)])
        flags = alarms[["t2", "spe", "any"]].to_numpy()
        before, after = flags[: data.onset], flags[data.onset:]
        rates[row, :3], rates[row, 3:] = after.mean(axis=0), before.mean(axis=0)
        hits = np.flatnonzero(after[:, 2])
        first[row] = hits[0] if hits.size else -1
    return TEPEvaluation(monitor=monitor, faults=faults, rates=rates, first_alarm=first,
                         onset=data.onset)


def _check_test_lengths(data) -> None:
    """Every test set must hold samples on both sides of the onset, or its rates are 0/0."""
    short = {f: len(frame) for f, frame in sorted(data.test.items()) if len(frame) <= data.onset}
    if short:
        listed = ", ".join(f"d{f:02d}_te ({n} samples)" for f, n in short.items())
        raise QuadfddError(f"TEP test set(s) {listed} end before the fault onset at sample {data.onset}: "
                           f"a test set needs more than {data.onset} samples (the Braatz files hold 960)")
