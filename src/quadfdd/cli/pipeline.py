"""`quadfdd fit`, `quadfdd diagnose`, `quadfdd reproduce`, `quadfdd evaluate`: the pipeline on datasets and its experiments."""

from __future__ import annotations

import contextlib
import textwrap
from pathlib import Path

import click

from quadfdd.cli.defaults import Default
from quadfdd.cli.table import WIDTH, print_table, table_width, wide_option
from quadfdd.cli.values import PARAMS_CHOICES, PARAMS_HELP, FiniteFloat, count, scheduler_address
from quadfdd.core import progress as show
from quadfdd.core.jsonutil import dumps


@click.command("reproduce")
@click.option("--out", "out", default="report", show_default=True, type=click.Path(file_okay=False),
              help="Folder for index.html, the charts and summary.json.")
@click.option("--seed", default=0, show_default=True, type=click.IntRange(min=0), help="Random seed of the simulation.")
@click.option("--settle", default=0.0, show_default=True, type=FiniteFloat(min=0),
              help="Seconds skipped at the start of each run (0: the paper's procedure).")
@click.option("--no-evaluation", is_flag=True, help="Skip the small Monte-Carlo evaluation at the end.")
@click.option("--params", "preset", default="table5", show_default=True, type=click.Choice(PARAMS_CHOICES),
              help=PARAMS_HELP)
@click.option("--seeds", "n_seeds", default=0, show_default=True, type=click.IntRange(min=0),
              help="Also the rates over seeds 0..K-1 (pooled, 95 % interval, per-seed range): printed, in the "
                   "report and in summary.json.")
@wide_option
@show.verbosity_options
def reproduce_command(out, seed, settle, no_evaluation, preset, n_seeds, wide):
    """Run the paper's whole experiment on built-in defaults and write a report."""
    from quadfdd.app.reproduce import reproduce
    from quadfdd.core.output import check_report_folder
    from quadfdd.report.build import VERDICT_HEADERS, VERDICT_NARROW, seed_table, verdict_rows
    from quadfdd.vehicle.params import PARAM_PRESETS

    check_report_folder(out, "--out")
    steps = iter(range(1, 10))

    def progress(msg):
        show.step(f"[{next(steps)}] {msg}")

    with show.bar(n_seeds, f"seeds 0..{n_seeds - 1}") if n_seeds else contextlib.nullcontext() as update:
        summary = reproduce(out, seed=seed, progress=progress, settle=settle, evaluate_too=not no_evaluation,
                            params=PARAM_PRESETS[preset](), seeds=n_seeds, seeds_progress=update)
    print_table(verdict_rows(summary), None if wide else VERDICT_NARROW, headers=None if wide else VERDICT_HEADERS,
                width=table_width(wide))
    if not wide:  # the columns say what they count: a first reader meets this table before the report
        rate = summary.get("settings", {}).get("log_rate_hz")
        for line in textwrap.wrap(  # a line each: the output escapes control characters, newlines included
                "(detected: the share of the group's runs with a persistent alarm, on healthy runs the false alarms; "
                f"delay: samples{f' at {rate:g} Hz' if rate else ''} from the fault's start to it; channel acc: the "
                "first channel named is the physical truth, beside the chance of a guess; --wide: every column)",
                WIDTH):
            click.echo(line)
    click.echo()
    if summary.get("evaluation"):
        from quadfdd.report.evaluation import evaluation_line

        # wrapped to the terminal's width, a number never parted from its unit ("100 %")
        for line in textwrap.wrap(evaluation_line(summary["evaluation"]).replace(" %", "\0%"), WIDTH):
            click.echo(line.replace("\0%", " %"))
    click.echo(f"report: {Path(out) / 'index.html'}   summary: {Path(out) / 'summary.json'}   "
               f"({show.elapsed():.1f} s)")
    if n_seeds:
        click.echo()
        click.echo(f"over seeds 0..{n_seeds - 1} (every run of every seed pooled, 95 % interval, per-seed range):")
        print_table(seed_table(summary["over_seeds"], narrow=not wide), width=table_width(wide))
        if not wide:
            click.echo("(delay in samples at 50 Hz; the per-seed range of every rate with --wide)")


#: the form of each --limits choice (T², SPE)
LIMIT_FORMS = {"empirical": {"t2_limit": "empirical", "spe_limit": "empirical"},
               "paper": {"t2_limit": "f-paper", "spe_limit": "jackson-mudholkar"},
               "f": {"t2_limit": "f", "spe_limit": "jackson-mudholkar"}}


#: the --limits choice of each T² form (the form names the choice: the library's default is one)
LIMIT_CHOICE = {form["t2_limit"]: name for name, form in LIMIT_FORMS.items()}
#: the estimator `quadfdd fit` fits (its defaults are the options')
DGFDD = "quadfdd.runs.pipeline:DoubleGranularityFDD"


def parse_decimate(text):
    """--decimate: 'auto' or a whole number >= 1 (the pipeline's `RunWindow.decimate`)."""
    from quadfdd.core.errors import UsageError

    if text == "auto":
        return text
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise UsageError(f"--decimate must be 'auto' or a whole number >= 1, got {text!r}")
    return n


def decimation_note(n: int, rate: float, auto: bool) -> str:
    """'every sample kept (10 Hz)', 'data at 500 Hz, every 10th sample kept after the residuals (50 Hz)'."""
    return f"data at {rate:.0f} Hz, " + _kept(n, rate, "after the residuals") if auto else _kept(n, rate)


def _kept(n: int, rate: float, when: str = "") -> str:
    """'every sample kept (10 Hz)', 'every 10th sample kept after the residuals (50 Hz)'."""
    which = "every sample" if n == 1 else f"every {_ordinal(n)} sample"
    return f"{which} kept{' ' + when if when and n > 1 else ''} ({rate / n:.0f} Hz)"


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def budget_option(target: str, name: str = "false_alarm_rate"):
    """--false-alarm-rate, its default `target`'s parameter `name`."""
    return click.option("--false-alarm-rate", "false_alarm_rate", show_default=True,
                        default=Default(target, name, lambda v: "none" if v is None else f"{v:g}"),
                        help="Run-level false-alarm budget (share of healthy runs that may alarm), calibrated on the "
                             "training runs; 'none' keeps the plain 99 % limits.")


def parse_budget(text):
    from quadfdd.core.errors import UsageError
    from quadfdd.fdd.budget.calibrator import MIN_FALSE_ALARM_RATE

    if str(text).lower() in ("none", "off"):
        return None
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not MIN_FALSE_ALARM_RATE <= v < 1:
        raise UsageError(f"--false-alarm-rate must be a number from {MIN_FALSE_ALARM_RATE:g} to below 1, or 'none'; "
                         f"got {text!r}")
    return v


def _note_one_run(frame, path) -> None:
    """Say so when a dataset has no run column (all its rows are then taken as one run)."""
    if "run" not in frame.columns:
        click.echo(f"note: {path} has no 'run' column: all its {len(frame)} rows are taken as one run", err=True)


@click.command("fit")
@click.argument("healthy_data", type=click.Path(dir_okay=False))
@click.option("--out", "out", default="model.zip", show_default=True, type=click.Path(dir_okay=False),
              help="The model file; the default model.zip is never replaced unless named or --force.")
@click.option("--fine", default=Default(DGFDD, "variables__fine"), show_default=True,
              type=click.Choice(["auto", "residual", "effectiveness", "paper"]),
              help="Fine-level variable set: 'auto' takes the residuals where the data give them (commanded "
                   "voltages Vc, measured rotor speeds at >= 200 Hz), else the effectiveness residuals, and marks "
                   "a stage the data cannot support absent with the reason; 'residual', 'effectiveness' or "
                   "'paper' use that set alone (a stage it cannot build is absent with the reason; data on which "
                   "it builds no fine stage are refused).")
@click.option("--contribution", default=Default(DGFDD, "namer__contribution"),
              show_default=True, type=click.Choice(["paper", "rbc", "complete"]),
              help="Contribution method: reconstruction-based, the paper's Eq. 12/13, or complete decomposition.")
@click.option("--settle", default=Default(DGFDD, "window__settle"),
              show_default=True, type=FiniteFloat(min=0), help="Seconds skipped at each run's start.")
@click.option("--decimate", default=Default(DGFDD, "window__decimate", str), show_default=True,
              help="Keep every N-th sample after computing residuals; 'auto': down to 50 Hz.")
@click.option("--limits", default=Default(DGFDD, "monitor__t2_limit", lambda t2: LIMIT_CHOICE[t2]), show_default=True,
              type=click.Choice(list(LIMIT_FORMS)),
              help="Control limits: 'empirical' 99 % quantiles of the training statistics; 'paper' the paper's "
                   "T² form A(n-1)/(n-A)·F with Jackson-Mudholkar SPE; 'f' the new-observation form A(n²-1)/(n(n-A))·F.")
@click.option("--centering", default=Default(DGFDD, "centering"),
              show_default=True, type=click.Choice(["trajectory", "global"]),
              help="Monitor deviations from the healthy runs' time-indexed mean (runs that start alike), or from one mean.")
@click.option("--airframe", default="auto", show_default=True,
              type=click.Choice(["auto", "quanser-hover", "quad-x", "quad-plus", "hexa-x", "hexa-plus", "octo-x",
                                 "octo-plus"]),
              help="Motor layout of the vehicle: 'auto' takes the Quanser stand for simulated data (with *_true "
                   "columns) and quad-x for anything else (an exported log); hexa-x ... octo-plus are ArduPilot's "
                   "motor orders.")
@click.option("--force", is_flag=True, help="Replace an existing --out file even if it is not a quadfdd model.")
@budget_option(DGFDD, "calibrator__false_alarm_rate")
@show.verbosity_options
def fit_command(healthy_data, out, fine, contribution, settle, decimate, limits, centering, airframe, force,
                false_alarm_rate):
    """Fit the double-granularity monitors on healthy data and save them (zip of JSON + npz)."""
    from quadfdd.core.output import check_output
    from quadfdd.data.dataset import read_frame

    _refuse_implicit_overwrite(out, force)
    check_output(out, inputs=[healthy_data], kind="model", force=force)
    budget = parse_budget(false_alarm_rate)
    decimate = parse_decimate(decimate)
    show.step(f"reading {healthy_data}")
    frame = read_frame(healthy_data)
    _note_one_run(frame, healthy_data)
    show.step(f"fitting the monitors on {frame['run'].nunique() if 'run' in frame else 1} run(s)")
    fdd = fit_estimator(fine=fine, contribution=contribution, settle=settle, decimate=decimate, limits=limits,
                        centering=centering, airframe=airframe, false_alarm_rate=budget).fit(frame)
    notes = []
    if airframe == "auto" and fdd.params_.airframe.name == "quad-x":
        notes.append("airframe taken as quad-x (not simulated data: a flight log's motor order); "
                     "give --airframe for another")
    rate = 1.0 / fdd.sample_period_ if fdd.sample_period_ else float("nan")
    why = decimation_note(fdd.decimate_, rate, decimate == "auto")
    fdd.save(out)
    cal = fdd.calibration_
    used = getattr(fdd, "fine_used_", {})
    click.echo(f"fitted on {count(fdd.n_train_runs_, 'run')} ({why}); stages: " + ", ".join(
        f"{k} ({used[k] + ', ' if k in used else ''}{count(len(v), 'variable')}, "
        f"{count(fdd.monitors_[k].n_components_, 'PC')})" for k, v in fdd.variables_.items()))
    for note in notes + fdd.notes():
        click.echo(f"note: {note}")
    if cal.get("scale") is not None:
        click.echo(f"false-alarm budget {cal['budget']:g} per run: detection limits x {cal['scale']:.2f} "
                   f"(calibrated on {cal['n_groups']} held-out runs)")
    elif cal.get("status") == "inconclusive":
        click.echo(f"note: the false-alarm budget is not calibrated: {cal['reason']}; verdicts will read 'inconclusive'")
    click.echo(f"saved {out}")


def fit_estimator(fine, contribution, settle, decimate, limits, centering, airframe, false_alarm_rate):
    """The unfitted `DoubleGranularityFDD` of `fit`'s options: the library's default estimator with the
    options set on it (`set_params`), so that whatever `fit` does not set is the library's default and
    the options' defaults, read from the library (`Default`), change nothing (tests/test_cli_defaults.py)."""
    from quadfdd.runs.pipeline import DoubleGranularityFDD
    from quadfdd.vehicle.airframe import airframe_preset
    from quadfdd.vehicle.params import HoverParams

    # airframe 'auto' is the library's params=None: the Quanser stand for simulated data, quad-x otherwise
    params = None if airframe == "auto" else HoverParams(airframe=airframe_preset(airframe))
    options = {"variables__fine": fine, "namer__contribution": contribution, "window__settle": settle,
               "window__decimate": decimate, "centering": centering, "calibrator__false_alarm_rate": false_alarm_rate,
               **{f"monitor__{k}": v for k, v in LIMIT_FORMS[limits].items()}}
    if fine == "paper":  # the paper's fine set is named from its run means where it is degenerate, as the
        options["namer__fine_rule"] = "auto"  # paper methods of `evaluate` (benchmarks/naming_rules.py chose it)
    return DoubleGranularityFDD(params=params).set_params(**options)


def _refuse_swapped(model, data) -> None:
    """`diagnose DATA MODEL` (the dataset first) is told the order, not that a CSV is not a zip."""
    from quadfdd.core.errors import UsageError

    if Path(data).suffix.lower() == ".zip" and Path(model).suffix.lower() in (".csv", ".parquet"):
        raise UsageError(f"the model comes first: quadfdd diagnose {data} {model} (MODEL DATA)")


def _refuse_implicit_overwrite(out, force: bool) -> None:
    """An earlier model at the default --out is kept: a second `fit` without --out must not replace it."""
    from click.core import ParameterSource

    from quadfdd.core.errors import UsageError

    named = click.get_current_context().get_parameter_source("out") is not ParameterSource.DEFAULT
    if not named and not force and Path(out).exists():
        raise UsageError(f"{out} exists (an earlier model); give --out NEW.zip for this one, or --out {out} or "
                         "--force to replace it")


@click.command("diagnose")
@click.argument("model", type=click.Path(dir_okay=False))
@click.argument("data", type=click.Path(dir_okay=False))
@click.option("--report", "report_dir", default=None, type=click.Path(file_okay=False), help="Write charts and index.html here.")
@click.option("--json", "as_json", is_flag=True, help="Print the diagnoses as JSON.")
@click.option("--series", is_flag=True,
              help="Include the per-sample statistics (T², SPE, time) in the JSON and diagnoses.json.")
@show.verbosity_options
def diagnose_command(model, data, report_dir, as_json, series):
    """Diagnose every run of DATA with a fitted MODEL."""
    from quadfdd.data.dataset import data_suffix, read_frame
    from quadfdd.runs.pipeline import DoubleGranularityFDD

    _refuse_swapped(model, data)
    data_suffix(Path(data))  # a flight log or an unknown format is refused before the model is loaded
    if report_dir is not None:
        from quadfdd.core.output import check_report_folder

        check_report_folder(report_dir, inputs=[model, data])

    fdd = DoubleGranularityFDD.load(model)
    for note in fdd.notes():
        click.echo(f"note: {note}", err=True)
    frame = read_frame(data)
    _note_one_run(frame, data)
    with show.bar(int(frame["run"].nunique()) if "run" in frame else 1, "diagnosing") as update:
        diags = fdd.diagnose(frame, progress=update)
    if as_json:
        click.echo(dumps("diagnose", [d.to_dict(series=series) for d in diags], key="runs"))
    else:
        for d in diags:
            click.echo(f"run {d.run}{' (' + d.label + ')' if d.label else ''}: {d.verdict()}")
            for line in d.evidence:
                show.detail(f"  {line}")
    if report_dir:
        from quadfdd.report.build import write_diagnose_report

        path = write_diagnose_report(Path(report_dir), diags, fdd.notes(), series=series)
        click.echo(f"report: {path}", err=True)


#: the function whose parameters `quadfdd evaluate`'s options set
EVALUATE = "quadfdd.runs.montecarlo:evaluate"


@click.command("evaluate")
@click.option("--runs", default=Default(EVALUATE, "runs"), show_default=True, type=int,
              help="Test runs per seed, fault class and severity.")
@click.option("--seeds", default=Default(EVALUATE, "seeds"), show_default=True, type=int, help="Number of seeds.")
@click.option("--first-seed", default=0, show_default=True, type=click.IntRange(min=0),
              help="First seed: seeds N..N+K-1.")
@click.option("--severities", default=Default(EVALUATE, "severities", lambda v: ",".join(f"{s:g}" for s in v)),
              show_default=True,
              help="Comma-separated multiples of each fault's default size.")
@click.option("--faults", default=None, help="Comma-separated fault classes (default: A, B, rotor:1-4, motor:1-4, sensor:phi).")
@click.option("--methods", default=None,
              help="Comma-separated methods (default: all but the modes residual-complete, residual-paper-limits, "
                   "residual-global, which benchmarks/modes.py measures).")
@click.option("--healthy-runs", default=None, type=int, help="Held-out healthy runs per seed (default: 3 x runs).")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON instead of a table.")
@click.option("--out", "out", default=None, type=click.Path(file_okay=False),
              help="Write evaluation.json, charts and index.html here.")
@click.option("--scheduler", default=None, callback=scheduler_address, help="Dask scheduler address (tcp://HOST:PORT), or 'local' for a LocalCluster.")
@click.option("--serial", is_flag=True,
              help="Run in this process (default: serial or local processes, whichever pays for this much work).")
@click.option("--workers", default=Default(EVALUATE, "workers"), show_default=True, type=int,
              help="Local worker processes.")
@budget_option(EVALUATE)
@wide_option
@show.verbosity_options
def evaluate_command(runs, seeds, first_seed, severities, faults, methods, healthy_runs, as_json, out, scheduler, serial,
                     workers, false_alarm_rate, wide):
    """Monte-Carlo evaluation: the pipeline's variants and two baselines over seeds, faults and severities."""
    from quadfdd.core.errors import UsageError
    from quadfdd.runs.montecarlo import DEFAULT_METHODS, FAULT_CLASSES, evaluate

    if out is not None:
        from quadfdd.core.output import check_report_folder

        check_report_folder(out, "--out")

    def split(text, default):
        return default if text is None else [p.strip() for p in text.split(",") if p.strip()]

    try:
        sev = [float(s) for s in split(severities, [])]
    except ValueError:
        raise UsageError(f"--severities must be comma-separated numbers, got {severities!r}") from None
    if scheduler and serial:
        raise UsageError("give either --scheduler or --serial, not both")
    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    client = None
    if scheduler:
        from quadfdd.parallel import dask_client

        client = dask_client(scheduler, workers=workers)
    executor = "serial" if serial else client
    faults_l, methods_l = split(faults, list(FAULT_CLASSES)), split(methods, list(DEFAULT_METHODS))
    n_units = max(seeds, 0) * (1 + len(faults_l) * len(sev))
    try:
        # no time left shown: a seed's first unit carries its fit, so a mean per unit overstates what is left
        with show.bar(n_units, f"evaluating {n_units} work units", eta=False) as update:
            result = evaluate(runs=runs, seeds=list(range(first_seed, first_seed + seeds)) if seeds > 0 else seeds,
                              severities=sev, faults=faults_l, methods=methods_l, healthy_runs=healthy_runs,
                              executor=executor, workers=workers, progress=update,
                              false_alarm_rate=parse_budget(false_alarm_rate))
    finally:
        if client is not None:
            client.close()
    if as_json:
        click.echo(dumps("evaluate", result.to_dict()))
    else:
        _evaluation_tables(result, wide)
        click.echo()
        click.echo(f"({show.elapsed():.1f} s, {result.executor})")
    if out:
        from quadfdd.report.evaluation import write_evaluation_report

        path = write_evaluation_report(Path(out), result)
        click.echo(f"report: {path}", err=True)


def _evaluation_tables(result, wide: bool) -> None:
    """The headline per method, then per fault class: of the default method (every method and severity with
    --wide, every column); the report's readable rows (percentages, intervals, chance beside the channel)."""
    from quadfdd.report.evaluation import HEADERS, rate_rows

    width = table_width(wide)
    headers = {**HEADERS, "delay": "delay", "fault": "fault", "false_alarms": "false alarms [95 %]"}
    narrow = [] if wide else ["sample_alarms"]
    head = rate_rows(result.headline())
    print_table(head, [k for k in head[0] if k not in narrow], headers=headers, width=width)
    methods = result.settings["methods"]
    first = "residual" if "residual" in methods else methods[0]  # the library's default method
    pooled = rate_rows(result.pooled() if wide else [r for r in result.pooled() if r["method"] == first])
    click.echo()
    click.echo("per fault class, severities pooled" + ("" if wide else f" ({first}; --wide: every method)") + ":")
    print_table(pooled, [k for k in pooled[0] if k not in narrow + ([] if wide else ["method"])], headers=headers,
                width=width)
    if wide:
        click.echo()
        click.echo("per fault class and severity:")
        print_table(rate_rows(result.rows), headers=headers, width=width)
    click.echo()
    click.echo("(delay in samples at 50 Hz; channel: the physical channel named first, its chance in brackets)")
