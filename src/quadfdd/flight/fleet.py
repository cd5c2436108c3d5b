"""Scoring many flight logs: one job per log, run serially, in local processes or on Dask.

A job's result depends on the job alone (the log, the model or the training window, the options),
so every executor gives the same results; `quadfdd.parallel.map_units` runs the jobs.
A log that cannot be scored (corrupt, no analysable segment, or any failure of its reader) becomes
an error entry with a one-line reason; the others are still scored.
"""

from __future__ import annotations

import glob as _glob
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

from quadfdd.core.display import Display
from quadfdd.core.errors import QuadfddError, UsageError
from quadfdd.flight.model import SELF_TRAIN_S

LOG_SUFFIXES = (".ulg", ".bin", ".tlog")


@dataclass(frozen=True)
class LogJob:
    """Diagnose `path` with `model`, or (model None) train on its first `train_seconds` s."""

    path: str
    model: object = None
    train_seconds: float = SELF_TRAIN_S
    read: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)


def run_log_job(job: LogJob) -> dict:
    """`LogScore.to_dict()` of one job, or ``{"source", "path", "error"}`` when the log cannot be scored.

    Every failure of one log is caught (a damaged file can make a reader fail in ways nobody listed),
    so that one bad log never costs the results of the others; only an interrupt stops the run.
    """
    from quadfdd.flight.model import diagnose_log

    try:
        return diagnose_log(job.path, job.model, job.train_seconds, read=job.read, **job.options).to_dict()
    except Exception as exc:  # noqa: BLE001 - reported per log, see above
        return {"source": Path(job.path).name, "path": job.path, "error": failure_reason(job.path, exc)}


def failure_reason(path: str, exc: Exception) -> str:
    """One line: the project's own message whole (a line break in it, from a file or topic name, made a space: its
    first line alone cut the name short), anything else's first line with the file name and exception type."""
    if isinstance(exc, QuadfddError):
        return " ".join(str(exc).split())
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{Path(path).name}: {type(exc).__name__}" + (f": {text}" if text else "")


def expand_logs(patterns) -> list[str]:
    """The flight logs (.ulg, .bin, .tlog) that one pattern or several match, sorted, each once.

    A pattern is a path or a glob (``**`` recurses) with optional brace alternatives
    (``logs/{a,b}/*.ulg``), so that a pattern the shell expanded (several paths) and one it left
    quoted give the same logs; a folder stands for every log under it (``logs`` as ``logs/**/*``).
    Every pattern must match at least one log.
    """
    patterns = [patterns] if isinstance(patterns, str | Path) else list(patterns)
    if not patterns:
        raise UsageError("no flight log given: name the logs or a glob pattern such as 'logs/**/*.ulg'")
    found: set[str] = set()
    for pattern in patterns:
        # 'log[1].ulg' is that file; a folder every file under it
        search = os.path.join(str(pattern), "**", "*") if Path(pattern).is_dir() else str(pattern)
        matches = [str(pattern)] if Path(pattern).is_file() else sorted(
            {p for alt in expand_braces(search) for p in glob_paths(alt) if Path(p).is_file()})
        logs = [p for p in matches if Path(p).suffix.lower() in LOG_SUFFIXES]
        if not logs:
            extra = f" ({len(matches)} file(s), none .ulg, .bin or .tlog)" if matches else ""
            raise UsageError(f"no flight log matches {str(pattern)!r}{extra}; give log files or a pattern "
                             "such as 'logs/**/*.ulg' or 'logs/{good,cut}*.BIN'")
        found.update(logs)
    return sorted(found)


def glob_paths(pattern: str) -> list[str]:
    """The paths a glob matches, ``**`` recursing into every folder once, however symbolic links loop.

    Python's recursive glob follows a link to a folder above it round and round (a folder with a link to
    itself never ends); here each folder (device and inode) is searched once, under the first path that
    reaches it. Hidden folders are skipped by ``**``, as glob skips them.
    """
    parts = Path(pattern).parts
    if "**" not in parts:
        return _glob.glob(pattern)
    k = parts.index("**")
    head = str(Path(*parts[:k])) if k else "."
    rest = str(Path(*parts[k + 1:])) if k + 1 < len(parts) else ""
    out, seen = [], set()
    for base in (_glob.glob(head) if _glob.has_magic(head) else [head]):
        for folder in _folders_once(base, seen):
            hits = glob_paths(os.path.join(folder, rest or "*")) + ([] if rest or folder != base else [os.path.join(folder, "")])
            out += hits if k else [h.removeprefix("./") for h in hits]
    return [p for p in dict.fromkeys(out) if p]


def _folders_once(base: str, seen: set):
    """`base` and every folder below it (links followed), each real folder once."""
    stack = [base]
    while stack:
        folder = stack.pop()
        try:
            info = os.stat(folder)
        except OSError:  # a dangling link, a loop the system itself refuses, no permission
            continue
        if (info.st_dev, info.st_ino) in seen or not stat.S_ISDIR(info.st_mode):
            continue
        seen.add((info.st_dev, info.st_ino))
        yield folder
        try:
            names = sorted(e.name for e in os.scandir(folder) if not e.name.startswith(".") and e.is_dir())
        except OSError:
            continue
        stack += [os.path.join(folder, n) for n in reversed(names)]


def expand_braces(pattern: str) -> list[str]:
    """The alternatives of a pattern's ``{a,b}`` groups, as a shell expands them (nested groups too).

    A group without a comma (``{x}``) stays as it is, as in bash.
    """
    depth, start = 0, None
    for i, ch in enumerate(pattern):
        if ch == "{":
            if depth == 0:
                start = i
            depth += 1
        elif ch == "}" and depth:
            depth -= 1
            if depth == 0:
                parts, level, begin = [], 0, start + 1
                for j in range(start + 1, i):
                    level += {"{": 1, "}": -1}.get(pattern[j], 0)
                    if pattern[j] == "," and level == 0:
                        parts.append(pattern[begin:j])
                        begin = j + 1
                if not parts:
                    return [pattern[: i + 1] + rest for rest in expand_braces(pattern[i + 1:])]
                parts.append(pattern[begin:i])
                head, tail = pattern[:start], expand_braces(pattern[i + 1:])
                return [head + alt + rest for part in parts for alt in expand_braces(part) for rest in tail]
    return [pattern]


@dataclass(repr=False)
class FleetResult(Display):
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
        from quadfdd.flight.log_score import summary_row

        return [summary_row(s) for s in self.scores]

    def summary(self) -> dict:
        return {"scored": len(self.scores), "not scored": len(self.errors), "executor": self.executor}

    def to_frame(self):
        """One row per scored log (the columns of `rows`)."""
        import pandas as pd

        return pd.DataFrame(self.rows())

    def _html_frame(self):
        return self.to_frame()

    @property
    def ok(self) -> bool:
        """True when every log was scored (and there was at least one)."""
        return bool(self.scores) and not self.errors

    def to_dict(self) -> dict:
        """The scored logs under ``logs``, the others under ``errors`` (`quadfdd.core.jsonutil.error_entry`)."""
        from quadfdd.core.jsonutil import error_entry

        return {"executor": self.executor, "logs": self.scores,
                "errors": [error_entry(path, why) for path, why in self.errors.items()]}


def diagnose_fleet(paths, model=None, train_seconds: float = SELF_TRAIN_S, *, read=None, executor="serial",
                   workers: int = 2, progress=None, **options) -> FleetResult:
    """Diagnose every log of `paths` (see `quadfdd.flight.model.diagnose_log`).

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
    return FleetResult(scores, errors, executor_name(executor))


#: a local Dask cluster pays when the serial work left after the first log exceeds this (s): its start, each
#: worker's imports and the logs and model shipped cost a fixed time that two workers win back only on long
#: serial work (`benchmarks/fleet_executor.py` measures it; the README's fleet table)
DASK_PAYS_S = 120.0


def choose_fleet_executor(n_left: int, seconds_per_log: float, workers: int, cpus: int | None = None) -> tuple[str, str]:
    """``("serial" | "dask", why)`` for the logs left after the first, from the time the first one took."""
    from quadfdd.core.threads import usable_cores

    cpus = usable_cores() if cpus is None else cpus
    work = n_left * seconds_per_log
    if min(workers, cpus) < 2:
        return "serial", f"serial (1 worker or 1 usable core: {cpus} core(s), {workers} worker(s))"
    if work <= DASK_PAYS_S:
        return "serial", (f"serial ({n_left} more log(s) of about {seconds_per_log:.1f} s: {work:.0f} s of work, "
                          f"below the {DASK_PAYS_S:g} s a local Dask cluster needs to pay)")
    return "dask", f"a local Dask cluster ({n_left} more log(s) of about {seconds_per_log:.1f} s: {work:.0f} s of work)"


def diagnose_fleet_measured(paths, model=None, train_seconds: float = SELF_TRAIN_S, *, read=None, workers: int = 2,
                            progress=None, start_cluster=None, **options) -> tuple[FleetResult, str]:
    """`diagnose_fleet` on the executor the work calls for: the first log is scored serially and timed,
    and the others go to ``start_cluster()`` (a dask.distributed Client, closed here) only when
    `choose_fleet_executor` says a cluster pays. Returns the result and why that executor; the
    results are the same either way (a job depends on the job alone)."""
    import time

    t0 = time.perf_counter()
    first = diagnose_fleet(paths[:1], model, train_seconds, read=read, executor="serial", progress=progress, **options)
    kind, why = choose_fleet_executor(len(paths) - 1, time.perf_counter() - t0, workers)
    client = start_cluster() if kind == "dask" and start_cluster is not None and len(paths) > 1 else None
    if kind == "dask" and client is None:
        kind, why = "serial", why.replace("a local Dask cluster", "serial: no cluster could start")
    try:
        rest = diagnose_fleet(paths[1:], model, train_seconds, read=read, executor=client or "serial",
                              workers=workers, progress=progress, **options)
    finally:
        if client is not None:
            client.close()
    return FleetResult(first.scores + rest.scores, {**first.errors, **rest.errors}, rest.executor), why


def executor_name(executor) -> str:
    """Where the jobs ran, in words: "serial", "local processes", "Dask cluster of 2 workers"."""
    if executor is None:
        return "local processes"
    if isinstance(executor, str):
        return executor
    info = getattr(executor, "scheduler_info", None)
    if callable(info):  # a dask.distributed Client
        try:
            n = len(info().get("workers", {}))
        except Exception:  # noqa: BLE001 - a cluster gone by now still ran the jobs
            return "Dask cluster"
        return f"Dask cluster of {n} worker{'s' if n != 1 else ''}"
    return type(executor).__name__
