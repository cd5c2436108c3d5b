"""``quadfdd log``, ``quadfdd fleet``: the pipeline on real flight logs (``quadfdd live``: `quadfdd.cli.live`)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.logs import log_selection, read_options_decorator, segment_options, segment_thresholds
from quadfdd.cli.table import print_table, table_width, wide_option
from quadfdd.cli.values import FiniteFloat, LogFile, scheduler_address
from quadfdd.core import progress as show
from quadfdd.core.jsonutil import dumps, error_entry

#: the estimator and functions whose parameters the options set (their defaults are the options')
FLIGHT_FDD = "quadfdd.flight.model:FlightFDD"
#: flight kept out of training before the fault onset of a labelled --train log (s)
ONSET_MARGIN = Default("quadfdd.logs.flight_log:FlightLog.before_onset", "margin_s")


def _budget_text(rate) -> str:
    return "none" if rate is None else f"{rate:g}"


def _model_options(command):
    for option in reversed([
        click.option("--train", "train", multiple=True,
                     help="Healthy log(s) of the same vehicle to train on: a file or a glob ('good/*.BIN'), "
                          "repeatable; default: each log's own first --train-seconds."),
        click.option("--train-seconds", type=float, default=Default("quadfdd.flight.model:diagnose_log",
                                                                    "train_seconds"), show_default=True,
                     help="Without --train: train on the steady rows of the first N s of each log's segment "
                          "and score the rest."),
        click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
                     help="A model saved by 'quadfdd log --train ... --save' (it keeps the options it was fitted with)."),
        click.option("--angles", type=click.Choice(["auto", "error", "raw"]), default=Default(FLIGHT_FDD, "angles"),
                     show_default=True,
                     help="auto: angle − setpoint where logged; raw: absolute angles (heading high-passed)."),
        click.option("--persistence-s", "persistence_s", type=FiniteFloat(min=0, min_open=True),
                     default=Default(FLIGHT_FDD, "alarm__persistence_s"), show_default=True,
                     help="Seconds (at least 2 samples) over a limit that make an alarm."),
        click.option("--false-alarm-rate", "false_alarm_rate", type=str,
                     default=Default(FLIGHT_FDD, "calibrator__false_alarm_rate", _budget_text), show_default=True,
                     help="False alarms per flight-minute the verdict may make, calibrated on the healthy "
                          "training flight (at least 30 s of steady flight); 'none' keeps the plain limits."),
        click.option("--keep-unusual", "keep_unusual", is_flag=True,
                     help="Keep a --train flight that the other training flights call unusual in the model and "
                          "its limits (default: it is named in the notes and left out)."),
        click.option("--slow-s", "slow_s", type=FiniteFloat(min=0),
                     default=Default(FLIGHT_FDD, "alarm__slow_s", lambda s: 0.0 if s is None else s), show_default=True,
                     help="Window (s) of the slow detection, a trailing mean of the detection statistic with "
                          "its own calibrated limit, for small persistent shifts; 0 turns it off."),
    ]):
        command = option(command)
    return command


def _settings(kw) -> tuple[dict, dict, dict]:
    """(read options, FlightFDD parameters (``part__name`` for a part's, as `set_params` takes them), segment
    thresholds) from the shared command-line options."""
    from quadfdd.flight.model import read_options

    seg = segment_thresholds(kw.pop("min_throttle"), kw.pop("max_tilt_deg"), kw.pop("max_rate"),
                             kw.pop("min_duration"), kw.pop("skip_start"))
    read = {**read_options(kw.pop("rate_hz"), kw.pop("airframe"), kw.pop("battery_voltage")), **log_selection(kw)}
    from quadfdd.cli.pipeline import parse_budget

    options = {"angles": kw.pop("angles"), "segment": seg, "alarm__persistence_s": kw.pop("persistence_s"),
               "calibrator__false_alarm_rate": parse_budget(kw.pop("false_alarm_rate")),
               "alarm__slow_s": kw.pop("slow_s") or None, "keep_unusual": bool(kw.pop("keep_unusual"))}
    return read, options, seg


def _fitted_model(train, model_path, read, options, onset_margin=None):
    """The model of --model or fitted on --train logs (a labelled one on its flight before the onset, see
    `fit_healthy`); None when each log trains on itself."""
    from quadfdd.core.errors import UsageError
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    if model_path and train:
        raise UsageError("give either --model or --train, not both")
    if model_path:
        _refuse_fit_options(model_path)
        return FlightFDD.load(model_path)
    if train:
        return fit_healthy([read_log(p, **read) for p in expand_train(train)], options, onset_margin)
    return None


#: the options that say how a model is fitted (and the log read and segmented for it): a saved model has its own
FIT_OPTIONS = ("train_seconds", "angles", "persistence_s", "false_alarm_rate", "keep_unusual", "slow_s",
               "onset_margin", "rate_hz", "min_throttle", "max_tilt_deg", "max_rate", "min_duration", "skip_start")


def _refuse_fit_options(model_path) -> None:
    """A fitting option given beside --model would be silently ignored (the saved model keeps what it was fitted
    with, its rate and segment thresholds included): refuse it, naming each."""
    from click.core import ParameterSource

    from quadfdd.core.errors import UsageError

    ctx = click.get_current_context(silent=True)
    if ctx is None:
        return
    given = [p.opts[0] for p in ctx.command.params if p.name in FIT_OPTIONS
             and ctx.get_parameter_source(p.name) not in (None, ParameterSource.DEFAULT)]
    if given:
        raise UsageError(f"{', '.join(given)} {'sets' if len(given) == 1 else 'set'} how a model is fitted, and "
                         f"--model {model_path} is fitted "
                         "already (it keeps its own: its notes say which); give --train HEALTHY to fit a model "
                         "with them, or leave them out")


def fit_healthy(logs, options, onset_margin=None):
    """``FlightFDD().set_params(**options)`` fitted on `logs`, a labelled log (a fault onset in it) on its flight up to
    `onset_margin` s (default `FlightLog.before_onset`'s) before the onset; the model's notes say which."""
    from quadfdd.flight.model import FlightFDD

    onset_margin = ONSET_MARGIN() if onset_margin is None else onset_margin
    healthy, notes = [], []
    for log in logs:
        onset = log.meta.get("fault_onset")
        if onset is None:
            healthy.append(log)
            continue
        healthy.append(log.before_onset(onset_margin))
        notes.append(f"training log {log.meta['source']}: labelled fault onset at {onset:.3f} s; trained on its "
                     f"flight before {onset - onset_margin:.3f} s (onset margin {onset_margin:g} s)")
    model = FlightFDD().set_params(**options).fit(healthy)
    model.notes_ = notes + list(model.notes_)
    return model


def expand_train(patterns) -> list[str]:
    """The training logs: each --train is a file or a glob (an existing file is taken as named, `[1]` and
    all); every pattern must match."""
    import glob

    from quadfdd.core.errors import UsageError
    from quadfdd.flight.fleet import glob_paths

    out = []
    for pat in patterns:
        hits = sorted(glob_paths(pat)) if glob.has_magic(pat) and not Path(pat).is_file() else [pat]
        if not hits:
            raise UsageError(f"--train {pat!r} matches no file")
        out += hits
    return list(_distinct(out))  # one flight named twice (another spelling, a glob and a file) is one flight


@click.command("log")
@click.argument("files", nargs=-1, required=True, type=LogFile())
@_model_options
@read_options_decorator
@segment_options
@click.option("--report", "report_dir", type=click.Path(file_okay=False), default=None,
              help="Write index.html, one chart per log (statistics, onset, signals on one time axis), scores.json.")
@click.option("--save", "save_path", type=click.Path(dir_okay=False), default=None,
              help="Save the model fitted on --train (for 'quadfdd live' and later runs).")
@click.option("--force", is_flag=True, help="Let --save replace an existing file that is not a quadfdd model.")
@click.option("--onset-margin", "onset_margin", type=FiniteFloat(min=0), default=ONSET_MARGIN,
              show_default=True, help="A labelled --train log (a fault onset in it) trains on its flight up to "
                                      "this many seconds before the onset.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON document: the scored logs under 'logs', each log not scored under 'errors' "
                   "with its reason.")
@show.verbosity_options
def log_command(files, train, train_seconds, model_path, report_dir, save_path, force, onset_margin, as_json, **kw):
    """Score flight logs (.ulg, .bin, .tlog): detection, false alarms before a labelled onset, delay, verdict.

    With several logs, one that cannot be scored is listed with its reason and the others are still
    scored; the command then exits 1, after the results.
    """
    from quadfdd.core.errors import UsageError
    from quadfdd.core.output import check_output, check_report_folder
    from quadfdd.flight.model import diagnose_log

    files = _distinct(files)
    _refuse_datasets(files, "log")
    train_files = expand_train(train)
    if save_path is not None:
        if not train or model_path:
            raise UsageError("--save needs --train HEALTHY (the model fitted on those logs is saved)")
        check_output(save_path, inputs=[*files, *train_files], kind="model", force=force, option="--save")
    if report_dir is not None:
        check_report_folder(report_dir, inputs=[*files, *train_files, model_path, save_path])
    read, options, _ = _settings(kw)
    model = _fitted_model(train_files, model_path, read, options, onset_margin)
    trained = {os.path.realpath(p) for p in train_files}
    for p in files:
        if os.path.realpath(p) in trained:
            click.echo(f"note: {p} is also a --train log: its verdict scores the flight the model was fitted on, "
                       "not a new one", err=True)
    scores, errors = [], {}
    for k, p in enumerate(files, 1):
        show.step(f"scoring {p} ({k} of {len(files)})")
        try:
            scores.append(diagnose_log(p, model, train_seconds, read=read, **options))
        except Exception as exc:  # noqa: BLE001 - one log's failure must not cost the others' results
            if len(files) == 1:
                raise _naming(p, exc) from None
            errors[p] = _reason(p, exc)
    if save_path:
        model.save(save_path)
        click.echo(f"model saved: {save_path}", err=True)
    if as_json:
        click.echo(dumps("log", [s.to_dict() for s in scores], key="logs",
                         errors=[error_entry(path, why) for path, why in errors.items()]))
    else:
        # what every scored log shares (the model's training, calibration and stages) is said once, after them
        shared = [n for n in dict.fromkeys(scores[0].notes) if all(n in s.notes for s in scores[1:])] \
            if len(scores) > 1 else []
        for s in scores:
            if model is None and _uncalibrated(s):  # first contact: say what a calibrated verdict needs
                click.echo(f"{s.source}: inconclusive: the false-alarm budget cannot be calibrated on {s.train}"
                           + _training_advice())
            else:
                click.echo(f"{s.source}: {s.verdict}")
            click.echo(f"  trained on {s.train}; scored {s.scored_from_s:.2f}..{s.scored_to_s:.2f} s "
                       f"({s.n_scored} samples); stages {', '.join(s.stages)}")
            if s.onset_s is not None:
                delay = "not detected after it" if s.delay_s is None else f"detected {s.delay_s:.3f} s after it"
                share = "n/a" if s.pre_onset_alarm_share is None else f"{s.pre_onset_alarm_share:.3f}"
                click.echo(f"  fault onset {s.onset_s:.3f} s: {delay}; share of samples alarmed before it {share}")
            click.echo(f"  first alarm: {'none' if s.first_alarm_s is None else f'{s.first_alarm_s:.2f} s'}"
                       + (f" ({s.first_rule} rule)" if s.first_rule else "") + f"; {_episodes(s)}; "
                       f"{100 * s.outside_share:.0f} % of the airborne samples outside the model's envelope")
            _echo_notes([n for n in s.notes if n not in shared])
            for line in s.evidence:
                show.detail(f"  {line}")
        if shared:
            click.echo(f"  (every log above, {len(scores)}: the notes they share)")
            _echo_notes(shared)
        for path, err in errors.items():
            click.echo(f"not scored: {err}")
    if report_dir:
        from quadfdd.report.flight_charts import write_log_report

        path = write_log_report(Path(report_dir), scores, errors)
        click.echo(f"report: {path}", err=True)
    if errors:  # as `fleet`: a run in which a log failed is a failed run, its results printed first
        click.echo(f"Error: {len(errors)} of {len(files)} log(s) not scored", err=True)
        sys.exit(1)


def _echo_notes(notes) -> None:
    """Notes under their headings: data, training, calibration, stages, always in this order."""
    from quadfdd.flight.scoring.notes import grouped

    for group, members in grouped(notes):
        click.echo(f"  about the {group}:")
        for n in members:
            click.echo(f"    note: {n}")


def _episodes(score) -> str:
    """'2 alarm episodes (1.5 per flight-minute)', every rule's, the loss of control too: a count that
    cannot read as "no alarm" beside a fault (the detection stage's share of samples can be 0 then)."""
    from quadfdd.cli.values import count

    lost = " and the loss of control" if score.loss_of_control and not any(
        e.get("rule") == "loss of control" for e in score.episodes) else ""
    return f"{count(len(score.episodes), 'alarm episode')}{lost} ({score.alarms_per_minute:.2f} per flight-minute)"


def _uncalibrated(score) -> bool:
    """Whether the verdict is inconclusive because the budget could not be calibrated."""
    return score.status == "inconclusive" and (score.calibration or {}).get("status") == "inconclusive"


def _training_advice() -> str:
    """What a log scored on its own first seconds needs for a calibrated verdict: healthy flights to train on."""
    from quadfdd.fdd.budget.peak_limits import MIN_GROUPS

    need = MIN_GROUPS * Default(FLIGHT_FDD, "calibrator__block_s")()
    amount = f"{need:g} s" if need < 60 else f"{need / 60:g} min ({need:g} s)"  # not "0.5 min"
    return f"; give --train with healthy flights of this vehicle, at least {amount} of steady flight in all"


def _refuse_datasets(paths, command: str) -> None:
    """A dataset (.csv, .parquet) given where flight logs go is told where it belongs, before any work
    (`fleet` keeps only flight logs of what its patterns match, and says so)."""
    from quadfdd.core.errors import UsageError
    from quadfdd.data.dataset import SUFFIXES

    datasets = [str(p) for p in paths if Path(p).suffix.lower() in SUFFIXES]
    if datasets:
        raise UsageError(f"{datasets[0]} is a dataset, not a flight log: 'quadfdd {command}' reads .ulg, .bin and "
                         f".tlog files; a dataset is diagnosed with 'quadfdd diagnose MODEL {Path(datasets[0]).name}'")


def _distinct(files) -> tuple:
    """`files` without repeats (the same file under any spelling), in their order: each log is scored once."""
    seen = {}
    for f in files:
        seen.setdefault(os.path.realpath(f), f)
    return tuple(seen.values())


def _reason(path, exc) -> str:
    """One line on why `path` was not scored, naming the file."""
    from quadfdd.flight.fleet import failure_reason

    return _named(path, failure_reason(str(path), exc))


def _named(path, text: str) -> str:
    """`text`, starting with the file's name unless it names the file already."""
    name = Path(path).name
    return text if name in text else f"{name}: {text}"


def _naming(path, exc):
    """`exc` as a project error whose message names the file (a usage error stays one)."""
    from quadfdd.core.errors import QuadfddError, UsageError

    if not isinstance(exc, QuadfddError):
        return exc
    cls = UsageError if isinstance(exc, UsageError) else QuadfddError
    return cls(_reason(path, exc))


@click.command("fleet")
@click.argument("patterns", nargs=-1, required=True)
@_model_options
@read_options_decorator
@segment_options
@click.option("--scheduler", default=None, callback=scheduler_address,
              help="Dask scheduler address (tcp://HOST:PORT), or 'local' for a LocalCluster (the default when "
                   "dask.distributed is installed and the work pays for it: the first log is timed, see the README).")
@click.option("--serial", is_flag=True, help="Score in this process, one log after the other.")
@click.option("--workers", default=Default("quadfdd.flight.fleet:diagnose_fleet", "workers"), show_default=True,
              type=int, help="Workers of a local cluster.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document instead of the table.")
@wide_option
@show.verbosity_options
def fleet_command(patterns, train, train_seconds, model_path, scheduler, serial, workers, as_json, wide, **kw):
    """Score every log the PATTERNS match (files, or globs with ** and {a,b}), on Dask or serially; print a table.

    Exits 1 when any log could not be scored (each is listed with its reason), after the results.
    """
    from quadfdd.core.errors import QuadfddError, UsageError
    from quadfdd.flight.fleet import diagnose_fleet, diagnose_fleet_measured, expand_logs

    if scheduler and serial:
        raise UsageError("give either --scheduler or --serial, not both")
    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    paths = expand_logs(patterns)
    read, options, _ = _settings(kw)
    model = _fitted_model(train, model_path, read, options)
    from quadfdd.parallel import dask_client

    def local_cluster():  # None when none can start (dask.distributed missing): the rest is scored serially
        try:
            return dask_client("local", workers=workers)
        except QuadfddError as exc:
            click.echo(f"note: {exc}; scoring serially", err=True)
            return None

    with show.bar(len(paths), f"scoring {len(paths)} log(s)") as update:
        if serial or scheduler:
            client = dask_client(scheduler, workers=workers) if scheduler else None
            try:
                result = diagnose_fleet(paths, model, train_seconds, read=read, executor=client or "serial",
                                        workers=workers, progress=update, **options)
            finally:
                if client is not None:
                    client.close()
        else:  # the executor the work calls for, measured on the first log
            result, why = diagnose_fleet_measured(paths, model, train_seconds, read=read, workers=workers,
                                                  progress=update, start_cluster=local_cluster, **options)
            click.echo(f"note: scored on {why}", err=True)
    if as_json:
        click.echo(dumps("fleet", result.to_dict()))
    else:
        from quadfdd.report.flight_charts import SUMMARY_HEADERS, SUMMARY_NARROW

        print_table(result.rows(), None if wide else SUMMARY_NARROW, headers=SUMMARY_HEADERS, width=table_width(wide))
        for path, err in result.errors.items():
            click.echo(f"not scored: {_named(path, err)}")
        click.echo()
        click.echo(f"{len(result.scores)} scored, {len(result.errors)} not scored ({result.executor})")
    if not result.ok:  # a run in which a log failed is a failed run (exit 1), its results printed first
        click.echo(f"Error: {len(result.errors)} of {len(paths)} log(s) not scored", err=True)
        sys.exit(1)

