"""Scoring many flight logs: one job per log, run serially, in local processes or on Dask.

A job's result depends on the job alone (the log, the model or the training window, the options),
so every executor gives the same results; `quadfdd.parallel.map_units` runs the jobs.
A log that cannot be scored (corrupt, no analysable segment, or any failure of its reader) becomes
an error entry with a one-line reason; the others are still scored.
"""

from __future__ import annotations

import glob as _glob
from dataclasses import dataclass, field
from pathlib import Path

from quadfdd.errors import QuadfddError, UsageError

LOG_SUFFIXES = (".ulg", ".bin", ".tlog")


@dataclass(frozen=True)
class LogJob:
    """Score `path` with `model`, or (model None) train on its first `train_seconds` s."""

    path: str
    model: object = None
    train_seconds: float = 10.0
    read: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)


def run_log_job(job: LogJob) -> dict:
    """`LogScore.to_dict()` of one job, or ``{"source", "path", "error"}`` when the log cannot be scored.

    Every failure of one log is caught (a damaged file can make a reader fail in ways nobody listed),
    so that one bad log never costs the results of the others; only an interrupt stops the run.
    """
    from quadfdd.diagnosis.flight import score_log

    try:
        return score_log(job.path, job.model, job.train_seconds, read=job.read, **job.options).to_dict()
    except Exception as exc:  # noqa: BLE001 - reported per log, see above
        return {"source": Path(job.path).name, "path": job.path, "error": failure_reason(job.path, exc)}


def failure_reason(path: str, exc: Exception) -> str:
    """One line: the project's own message as it is, anything else with the file name and exception type."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, QuadfddError):
        return text
    return f"{Path(path).name}: {type(exc).__name__}" + (f": {text}" if text else "")


def expand_logs(pattern: str) -> list[str]:
    """The flight logs (.ulg, .bin, .tlog) a glob pattern matches (``**`` recurses), sorted; an existing
    file is taken as named (``log[1].ulg`` is that file, not a pattern)."""
    literal = Path(pattern).is_file()
    matches = [str(pattern)] if literal else sorted(p for p in _glob.glob(str(pattern), recursive=True)
                                                    if Path(p).is_file())
    logs = [p for p in matches if Path(p).suffix.lower() in LOG_SUFFIXES]
    if not logs:
        extra = f" ({len(matches)} file(s), none .ulg, .bin or .tlog)" if matches else ""
        raise UsageError(f"no flight log matches {pattern!r}{extra}; quote the pattern so the shell does not "
                           "expand it, e.g. 'logs/**/*.ulg'")
    return logs


@dataclass
class FleetResult:
    """Per-log results of a fleet run.

    Attributes
    ----------
    scores : list of dict
        `LogScore.to_dict()` of each scored log, in input order.
    errors : dict str -> str
        Log path -> why it was not scored.
    executor : str
    """

    scores: list
    errors: dict
    executor: str = "serial"

    def rows(self) -> list[dict]:
        """The per-log summary table (the columns of `LogScore.row`)."""
        from quadfdd.diagnosis.flight import summary_row

        return [summary_row(s) for s in self.scores]

    @property
    def ok(self) -> bool:
        """True when every log was scored (and there was at least one)."""
        return bool(self.scores) and not self.errors

    def to_dict(self) -> dict:
        return {"executor": self.executor, "scores": self.scores, "errors": self.errors}


def score_fleet(paths, model=None, train_seconds: float = 10.0, *, read=None, executor="serial", workers: int = 2,
                progress=None, **options) -> FleetResult:
    """Score every log of `paths` (see `quadfdd.diagnosis.flight.score_log`).

    Parameters
    ----------
    paths : list of str
    model : FlightFDD, optional
        Fitted on healthy logs; without it each log trains on its own first `train_seconds` s.
    executor : "serial", None (local processes), a concurrent.futures executor or a dask.distributed Client
    """
    from quadfdd.parallel import map_units

    jobs = [LogJob(str(p), model, float(train_seconds), dict(read or {}), dict(options)) for p in paths]
    results = map_units(run_log_job, jobs, executor, workers, progress)
    scores = [r for r in results if "error" not in r]
    errors = {r["path"]: r["error"] for r in results if "error" in r}
    name = executor if isinstance(executor, str) else type(executor).__name__ if executor is not None else "processes"
    return FleetResult(scores, errors, name)
