"""Reader of the Tennessee Eastman Process benchmark in the Braatz layout.

Files (Chiang, Russell, Braatz 2000; Downs & Vogel 1993): ``d00.dat`` holds 500 healthy training
samples *stored transposed* (52 rows × 500 columns); ``dNN_te.dat`` (NN = 00..21) hold 960 test
samples × 52 variables each, ``d00_te`` healthy and ``dNN_te`` with fault IDV(NN) introduced after
sample 160. Sampling every 3 minutes. Columns: XMEAS(1..41), then XMV(1..11).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError, UsageError

N_VARIABLES = 52
#: test samples before the fault is introduced (the fault acts from sample 161 on, 1-based)
FAULT_ONSET = 160
FAULTS = tuple(range(22))
SAMPLE_PERIOD_MIN = 3.0


def variable_names() -> list[str]:
    """The 52 TEP variable names: XMEAS(1)..XMEAS(41), XMV(1)..XMV(11)."""
    return [f"XMEAS({i})" for i in range(1, 42)] + [f"XMV({i})" for i in range(1, 12)]


def fault_name(fault: int) -> str:
    """``"normal"`` for 0, else ``"IDV(k)"``."""
    return "normal" if fault == 0 else f"IDV({fault})"


@dataclass(frozen=True)
class TEPData:
    """Training and test sets of the TEP benchmark.

    Attributes
    ----------
    train : DataFrame of shape (500, 52)
        Healthy training samples (``d00.dat``, transposed back).
    test : dict of int to DataFrame of shape (960, 52)
        Test samples per fault number (0 = healthy).
    onset : int
        Number of healthy samples at the start of each test set (160).
    """

    train: pd.DataFrame
    test: dict[int, pd.DataFrame] = field(default_factory=dict)
    onset: int = FAULT_ONSET


def read_tep_file(path) -> pd.DataFrame:
    """Read one Braatz ``.dat`` file as samples × 52 named variables (transposing d00.dat).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    DataFrame of shape (n_samples, 52)
    """
    path = Path(path)
    try:
        values = np.loadtxt(path, ndmin=2)
    except FileNotFoundError as exc:
        raise UsageError(f"TEP file {path} does not exist") from exc
    except (ValueError, OSError) as exc:
        raise QuadfddError(f"cannot read TEP file {path}: {exc}") from exc
    if values.shape[1] != N_VARIABLES and values.shape[0] == N_VARIABLES:
        values = values.T  # d00.dat is stored variables × samples
    if values.shape[1] != N_VARIABLES:
        raise QuadfddError(f"TEP file {path} has shape {values.shape}; expected samples × "
                           f"{N_VARIABLES} variables")
    return pd.DataFrame(values, columns=variable_names())


def load_tep(data_dir, faults=None) -> TEPData:
    """Load ``d00.dat`` and the test files ``dNN_te.dat`` found in `data_dir`.

    Parameters
    ----------
    data_dir : str or path-like
        Folder holding the Braatz files.
    faults : iterable of int, optional
        Test sets to load (0..21). By default every ``dNN_te.dat`` present; asking for one that
        is absent is an error.

    Returns
    -------
    TEPData
    """
    folder = Path(data_dir)
    if not folder.is_dir():
        raise UsageError(f"TEP data folder {folder} does not exist")
    if not (folder / "d00.dat").is_file():
        raise UsageError(f"{folder} holds no d00.dat: point to the folder of the Braatz TEP files")
    wanted = FAULTS if faults is None else tuple(int(f) for f in faults)
    unknown = [f for f in wanted if f not in FAULTS]
    if unknown:
        raise QuadfddError(f"unknown TEP fault number(s) {unknown}; they run from 0 to 21")
    paths = {f: folder / f"d{f:02d}_te.dat" for f in wanted}
    absent = [p.name for p in paths.values() if not p.is_file()]
    if faults is not None and absent:
        raise UsageError(f"{folder} lacks the test file(s) {absent}")
    test = {f: read_tep_file(p) for f, p in paths.items() if p.is_file()}
    if not test:
        raise UsageError(f"{folder} holds no test files dNN_te.dat")
    return TEPData(train=read_tep_file(folder / "d00.dat"), test=test)
