"""A flight log as a dataset (`quadfdd export`): the log's frame in the dataset schema, as CSV or Parquet.

The written file reads back with `quadfdd.data.dataset.read_frame` and goes to the commands that take
datasets (`quadfdd fit`, `quadfdd diagnose`) or to any other tool. Columns are the log reader's
canonical ones (`quadfdd.logs.read`; units in `quadfdd.core.schema.UNITS`), with a ``run`` column in
front; ``t`` stays seconds since the log start, so a labelled ``fault_onset`` keeps its meaning.
Rotor speeds the reader estimated from the commands (no ESC rpm in the log) are not written: a
rotor-level variable built on them would repeat the voltages (the flight pipeline drops them too).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError


def log_to_dataset(log, run: int = 0, segment: dict | None = None) -> tuple[pd.DataFrame, str]:
    """(dataset frame, one sentence on what it holds) of a `FlightLog`.

    Parameters
    ----------
    log : FlightLog
    run : int
        The run number the rows get.
    segment : dict, optional
        `select_segment` thresholds: keep only the log's best armed, airborne segment (with its
        ``steady`` column); None keeps every row.
    """
    frame = log.to_frame()
    estimated = [c for c in log.meta.get("estimated", []) if c.startswith("Omega") and c in frame.columns]
    frame = frame.drop(columns=estimated)
    what = f"all {len(frame)} rows ({frame[schema.TIME].iloc[0]:.2f}..{frame[schema.TIME].iloc[-1]:.2f} s)"
    if segment is not None:
        from quadfdd.logs.timeline.segments import select_segment

        try:
            segs = select_segment(frame, **segment)
        except QuadfddError as exc:  # the reader's reason, with the file it is about
            raise QuadfddError(f"{log.meta['source']}: {exc}; export the whole log (without --airborne) or loosen "
                               "the segment options") from None
        if not len(segs):
            raise QuadfddError(f"{log.meta['source']}: no armed, airborne segment with enough steady flight; "
                               "export the whole log (without --airborne) or loosen the segment options")
        best = segs.best
        frame = segs.select(frame, best)
        what = (f"{len(frame)} rows of its best airborne segment ({best.start:.2f}..{best.stop:.2f} s, "
                f"{best.steady_seconds:.1f} s steady)")
    frame.insert(0, schema.RUN, int(run))
    if estimated:
        what += f" (rotor speeds {estimated[0]}..{estimated[-1]} not written: estimated from the commands, no ESC rpm)"
    return frame.reset_index(drop=True), what


def export_log(path, out, *, run: int = 0, segment: dict | None = None, read=None) -> tuple[Path, str]:
    """Read the flight log at `path` and write it as a dataset to `out` (.csv or .parquet).

    Returns the written path and one sentence on what it holds.
    """
    from quadfdd.data.dataset import write_frame
    from quadfdd.logs.read import read_log

    log = read_log(path, **dict(read or {}))
    frame, what = log_to_dataset(log, run=run, segment=segment)
    written = write_frame(frame, out)
    cols = [c for c in frame.columns if c != schema.RUN]
    return written, (f"{Path(out).name}: {log.meta['source']} as run {run}, {what} at {log.meta['rate_hz']:g} Hz; "
                     f"columns {', '.join(cols)}")
