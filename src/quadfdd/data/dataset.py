"""Reading and writing datasets: Parquet (needs the `parquet` extra) or CSV, chosen by suffix."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError, UsageError, require
from quadfdd.core.output import atomic_write

SUFFIXES = (".parquet", ".pq", ".csv")
#: the flight logs' suffixes (`quadfdd.logs.formats` reads them), named when one is given as a dataset
LOG_SUFFIXES = (".ulg", ".bin", ".tlog")


def data_suffix(path: Path, output: bool = False) -> str:
    """`path`'s dataset suffix (``.csv``, ``.parquet``, ``.pq``), else a UsageError saying what goes there; an
    `output` path with a flight log's suffix is told a dataset's suffixes (not how to read a log)."""
    suffix = path.suffix.lower()
    if output and suffix in LOG_SUFFIXES:
        raise UsageError(f"{path}: a dataset is written as .csv or .parquet, not as a flight log ({suffix}); give "
                         f"another output path (data.csv)")
    if suffix in LOG_SUFFIXES:  # a flight log where a dataset goes: say how it becomes one
        raise UsageError(f"{path} is a flight log, not a dataset: 'quadfdd log {path.name}' scores it as it is, or "
                         f"'quadfdd export {path.name} --out data.csv' writes it as a dataset")
    if suffix not in SUFFIXES:
        raise UsageError(f"{path}: unknown dataset format {suffix!r}; use .parquet or .csv")
    return suffix


def write_frame(frame: pd.DataFrame, path) -> Path:
    """Write a dataset atomically; refuses a path in a folder that does not exist (nothing is written)."""
    path = Path(path)
    suffix = data_suffix(path, output=True)
    if not path.parent.exists():
        raise QuadfddError(f"the folder {path.parent} does not exist; create it or choose another output path")
    if suffix != ".csv":
        require("pyarrow", "parquet")
    # a temporary file renamed into place: an interrupt never leaves a truncated dataset that reads back
    with atomic_write(path) as tmp:
        if suffix == ".csv":
            frame.to_csv(tmp, index=False)
        else:
            frame.to_parquet(tmp, index=False)
    return path


#: peak memory of reading a CSV, per byte of the file (pandas' parser holds the text and the columns)
CSV_PEAK_PER_BYTE = 3.0
#: peak memory of reading Parquet columns, per byte of their uncompressed data (Arrow buffers, then pandas)
PARQUET_PEAK_PER_BYTE = 2.0


def read_frame(path, required=(), columns=None, max_memory=None) -> pd.DataFrame:
    """Read a dataset and check that the `required` columns are there (naming the missing ones).

    Parquet is read by columns: `columns` (default every column that is not nested: no dataset
    column is a list or a struct). The memory it needs is estimated first from the row groups'
    metadata (the uncompressed size of those columns; for CSV from the file size, see
    `quadfdd.core.memory`) and a dataset whose estimate exceeds the limit is refused with it.
    """
    path = Path(path)
    suffix = data_suffix(path)
    if not path.exists():
        raise UsageError(f"{path}: no such file")
    if not path.is_file():
        raise UsageError(f"{path} is not a regular file (a folder, FIFO or device); give a .parquet or .csv file")
    from quadfdd.core.memory import check_memory

    try:
        if suffix == ".csv":
            check_memory(f"reading {path.name}", path.stat().st_size * CSV_PEAK_PER_BYTE, max_memory, option="")
            frame = pd.read_csv(path, usecols=columns)
        else:
            require("pyarrow", "parquet")
            frame = _read_parquet(path, columns, max_memory)
    except (QuadfddError, MemoryError):  # the memory bound says its own line (pyarrow's is a MemoryError too)
        raise
    except Exception as exc:  # parser errors of many kinds: one message
        raise QuadfddError(f"{path}: cannot be read as {suffix[1:]} ({exc.__class__.__name__}: {exc})") from exc
    check_columns(frame, required, where=str(path))
    return frame


def _read_parquet(path: Path, columns, max_memory) -> pd.DataFrame:
    """The scalar (or the given) `columns` of a Parquet file, after checking the memory they need."""
    import pyarrow.parquet as pq
    import pyarrow.types as pat

    from quadfdd.core.memory import check_memory

    pf = pq.ParquetFile(path)
    schema_ = pf.schema_arrow
    nested = (pat.is_list, pat.is_large_list, pat.is_struct, pat.is_map, pat.is_fixed_size_list)
    if columns is None:
        columns = [f.name for f in schema_ if not any(test(f.type) for test in nested)]
    else:
        columns = [c for c in columns if c in schema_.names]
    meta = pf.metadata
    wanted = set(columns)
    data_bytes = sum(meta.row_group(g).column(c).total_uncompressed_size
                     for g in range(meta.num_row_groups) for c in range(meta.row_group(g).num_columns)
                     if meta.row_group(g).column(c).path_in_schema.split(".")[0] in wanted)
    check_memory(f"reading {len(columns)} column(s) of {meta.num_rows:,} rows of {path.name}",
                 data_bytes * PARQUET_PEAK_PER_BYTE, max_memory, option="")
    table = pf.read(columns=columns, use_threads=True)
    return table.to_pandas(self_destruct=True, split_blocks=True)


def check_columns(frame: pd.DataFrame, required, where: str = "the dataset") -> None:
    """Raise a QuadfddError naming every required column that `frame` lacks."""
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise QuadfddError(
            f"{where} lacks the column(s) {', '.join(missing)}; "
            f"see the dataset schema in the README (it has: {', '.join(map(str, frame.columns[:20]))}"
            f"{', ...' if len(frame.columns) > 20 else ''})"
        )


def runs_of(frame: pd.DataFrame):
    """Iterate (run id, run frame) in run order; a frame without a run column is one run."""
    if schema.RUN not in frame.columns:
        yield 0, frame
        return
    yield from frame.groupby(schema.RUN, sort=True)


def run_rows(frame: pd.DataFrame) -> list:
    """[(run id, row positions)] in run order, the runs `runs_of` yields, as positions into `frame`."""

    if schema.RUN not in frame.columns:
        return [(0, np.arange(len(frame)))]
    order, starts, names = run_order(frame[schema.RUN].to_numpy())
    return [(name, order[a:b]) for name, a, b in zip(names, starts[:-1], starts[1:])]


def run_order(keys) -> tuple:
    """(order, starts, names) of rows keyed by run id `keys`: `order` lists the row positions run by run,
    runs in sorted key order and rows in their order within a run (what ``groupby(run, sort=True)``
    yields; rows without a key are left out, as it leaves them), run i's rows are
    ``order[starts[i]:starts[i + 1]]`` and its id ``names[i]``. One factorisation instead of a pandas
    group per run."""

    codes, names = pd.factorize(np.asarray(keys), sort=True)
    order = np.argsort(codes, kind="stable")
    order = order[codes[order] >= 0]
    sorted_codes = codes[order]
    starts = np.flatnonzero(np.r_[True, sorted_codes[1:] != sorted_codes[:-1]]) if len(order) else np.zeros(0, int)
    return order, np.r_[starts, len(order)].astype(int), list(names)


def positions_in_runs(keys):
    """Each row's position in its run (0, 1, ...; ``groupby(run).cumcount()``) for run ids `keys`."""

    order, starts, _ = run_order(keys)
    pos = np.zeros(len(keys), dtype=np.int64)
    pos[order] = np.arange(len(order)) - np.repeat(starts[:-1], np.diff(starts))
    return pos


def frame_digest(frame: pd.DataFrame, columns, index: bool = False) -> tuple:
    """A hashable digest of `columns` of `frame` (and its index when `index`): the columns, the row count
    and the sha256 of the numbers' bytes, for caches of results that are pure functions of them."""
    import hashlib


    cols = list(columns)
    h = hashlib.sha256()
    try:  # the numbers' bytes: one pass, several times faster than hashing pandas objects row by row
        h.update(np.ascontiguousarray(frame[cols].to_numpy(dtype=np.float64)).tobytes())
    except (TypeError, ValueError):
        for c in cols:  # column by column: a column of lists or dicts (unhashable) is hashed as text
            try:
                h.update(pd.util.hash_pandas_object(frame[c], index=False).to_numpy().tobytes())
            except TypeError:
                h.update(pd.util.hash_pandas_object(frame[c].map(repr), index=False).to_numpy().tobytes())
    if index:
        h.update(pd.util.hash_pandas_object(frame.index).to_numpy().tobytes())
    return tuple(cols), len(frame), h.hexdigest()


def sample_period(frame) -> float | None:
    """Median time step (s) within the runs of `frame` (or of a 1-D array of one run's times), or None
    when it cannot be told. The one rule every part that turns seconds into samples uses."""

    if not isinstance(frame, pd.DataFrame):
        frame = pd.DataFrame({schema.TIME: np.asarray(frame, dtype=float).ravel()})
    if schema.TIME not in frame.columns or len(frame) < 2:
        return None
    t = pd.to_numeric(frame[schema.TIME], errors="coerce")
    dt = (t.groupby(frame[schema.RUN]).diff() if schema.RUN in frame.columns else t.diff()).to_numpy(dtype=float)
    back = np.flatnonzero(dt < 0)
    if back.size:  # a median of the forward steps of shuffled rows would be a rate that means nothing
        i = int(back[0])
        run = f" of run {frame[schema.RUN].iloc[i]}" if schema.RUN in frame.columns else ""
        raise QuadfddError(
            f"the time column {schema.TIME!r}{run} goes back at row {i} ({t.iloc[i - 1]:g} -> {t.iloc[i]:g} s; "
            f"{back.size} such step(s)): the rows are not in time order; sort the dataset by {schema.RUN!r} and "
            f"{schema.TIME!r}")
    dt = dt[np.isfinite(dt) & (dt > 0)]
    return float(np.median(dt)) if dt.size else None


def labelled_faults_note(frame) -> list[str]:
    """A sentence when training data hold runs labelled as faults (the ``fault`` column names one): a model
    fitted on them takes the faults for healthy behaviour. Empty for unlabelled or healthy data."""
    if schema.FAULT not in frame.columns:
        return []
    labels = frame[[schema.RUN, schema.FAULT]] if schema.RUN in frame.columns else frame[[schema.FAULT]]
    per_run = labels.drop_duplicates()[schema.FAULT].astype(str)
    faulty = per_run[~per_run.isin(["healthy", "", "nan", "None"])]
    if faulty.empty:
        return []
    counts = faulty.value_counts().sort_index()
    return [f"the training data hold {len(faulty)} run(s) labelled as faults "
            f"({', '.join(f'{k}: {v}' for k, v in counts.items())}): the model takes them for healthy behaviour; "
            "fit on healthy runs (quadfdd simulate --healthy-runs N --runs 0)"]


def default_params(frame):
    """The vehicle constants of a dataset without given ones (`DoubleGranularityFDD(params=None)`, ``fit
    --airframe auto``): paper Table 5 in the motor order of `frame`, the Quanser stand's for simulated data
    (`is_simulated`), quad-x (the PX4/ArduPilot order) for anything else (a flight log `quadfdd export` wrote)."""
    from quadfdd.vehicle.airframe import airframe_preset
    from quadfdd.vehicle.params import HoverParams

    return HoverParams() if is_simulated(frame) else HoverParams(airframe=airframe_preset("quad-x"))


def is_simulated(frame) -> bool:
    """Whether a dataset comes from the simulator (it carries the noise-free ``*_true`` columns)."""
    return any(str(c).endswith("_true") for c in frame.columns)


def check_physical(frame, columns) -> None:
    """Refuse values no vehicle produces (`quadfdd.core.schema.PHYSICAL_BOUNDS`): the first column holding one,
    with its row and value, in one line."""
    for column in columns:
        bound = schema.physical_bound(str(column))
        if bound is None:
            continue
        values = frame[column].to_numpy(dtype=float)
        over = np.flatnonzero(~(np.abs(values) <= bound[1]) & np.isfinite(values))
        if over.size:
            i = int(over[0])
            where = f"row {i}" + (f" (run {frame[schema.RUN].iloc[i]})" if schema.RUN in frame.columns else "")
            more = f" and {over.size - 1} other row(s)" if over.size > 1 else ""
            unit = schema.unit_of(str(column)) or "V"
            raise QuadfddError(f"the column {column} holds {values[i]:.6g} at {where}{more}, beyond any physical "
                               f"{bound[0]} (|{column}| <= {bound[1]:g} {unit}); the data are corrupt: clean or drop "
                               "those rows")


def check_dataset(frame, n_motors: int) -> None:
    """Refuse a dataset the pipeline cannot read: not a frame, no rows, missing, repeated, non-numeric or
    non-finite columns, rows without a run id (one message naming the columns)."""
    if not isinstance(frame, pd.DataFrame):
        raise QuadfddError("the data must be a pandas DataFrame with the dataset columns (see the README)")
    if len(frame) == 0:
        raise QuadfddError("the data have no rows; give at least one run of samples")
    check_columns(frame, [schema.TIME] + schema.ANGLES + schema.voltages(n_motors))
    m = n_motors
    used = [schema.TIME, *schema.ANGLES, *schema.EULER_RATES, *schema.BODY_RATES, *schema.voltages(m),
            *schema.commanded(m), *schema.rotor_speeds(m)]
    present = [c for c in used if c in frame.columns]
    twice = sorted({str(c) for c in frame.columns[frame.columns.duplicated()] if c in present})
    if twice:
        raise QuadfddError(f"the column(s) {', '.join(twice)} appear more than once; keep one of each")
    dtypes = frame.dtypes
    nonnumeric = [c for c in present if not pd.api.types.is_numeric_dtype(dtypes[c])]
    if nonnumeric:
        raise QuadfddError(f"the column(s) {', '.join(nonnumeric)} hold non-numeric values; fix or drop those rows")
    # before any fit: NaN or inf reaching a least-squares solver fails deep in LAPACK (one pass over
    # the columns together; the bad ones named when there are any)
    finite = np.isfinite(frame[present].to_numpy(dtype=float)).all(axis=0)
    bad = [c for c, ok in zip(present, finite) if not ok]
    if bad:
        raise QuadfddError(f"the column(s) {', '.join(bad)} hold NaN or infinite values; clean or drop those rows")
    check_physical(frame, present)
    if schema.RUN in frame.columns and frame[schema.RUN].isna().any():
        raise QuadfddError(f"{int(frame[schema.RUN].isna().sum())} row(s) have no run id; fill or drop them")
    t = frame[schema.TIME]
    dt = (t.groupby(frame[schema.RUN]).diff() if schema.RUN in frame.columns else t.diff()).to_numpy(dtype=float)
    repeated = np.flatnonzero(dt == 0)
    if repeated.size:  # a rate, a derivative, a filter step: each divides by the time between two samples
        i = int(repeated[0])
        run = f" of run {frame[schema.RUN].iloc[i]}" if schema.RUN in frame.columns else ""
        raise QuadfddError(f"the time column {schema.TIME!r}{run} repeats {t.iloc[i]:g} s at row {i} "
                           f"({repeated.size} such row(s)): each sample needs a time of its own; drop the repeated rows")
