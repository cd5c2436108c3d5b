"""`quadfdd reproduce`: the paper's experiment (Section 5) end to end on built-in defaults.

15 healthy training runs, then held-out runs: 15 healthy, 12 of Fault A, 12 of Fault B, 155 samples
each at 50 Hz (simulated and logged at the 500 Hz control rate, secondary variables computed there,
then every 10th sample kept). Two fine-level variable sets are fitted and compared: the paper's (with
the secondary variables of the hybrid model fitted on the training runs, as in the paper) and the
per-actuator residuals; the paper's set with the physics formulas' secondary variables
(``paper-physics``) is scored beside them as a comparison (in ``summary.json``, without charts).
Writes ``index.html``, charts (PNG) and ``summary.json``.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path

from quadfdd import __version__
from quadfdd.core.jsonutil import jsonable
from quadfdd.core.threads import one_blas_thread, usable_cores
from quadfdd.data.dataset import runs_of
from quadfdd.model.hybrid.table3 import table3, table3_of
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.metrics import healthy_torque_spread, labels_of, physical_channels, summarize
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.vehicle.params import HoverParams

PAPER = {"healthy_train": 15, "healthy_test": 15, "faulty_runs": 12, "samples": 155, "faults": ["A", "B"],
         "log_rate_hz": 50.0, "control_rate_hz": 500.0}
#: what the paper reports (Section 5), for the side-by-side table
PAPER_VERDICTS = {"A": {"channel": "roll", "component_type": "rotor", "components": [1, 3]},
                  "B": {"channel": "yaw", "component_type": "motor", "components": [1, 4]}}
VARIANTS = {"paper": {"fine": "paper", "contribution": "paper", "secondary": "hybrid", "fine_rule": "auto"},
            "residual": {"fine": "residual", "contribution": "paper", "secondary": "physics", "fine_rule": "sample"},
            "paper-physics": {"fine": "paper", "contribution": "paper", "secondary": "physics", "fine_rule": "auto"}}
#: the variants the report draws run charts for (the others are in its tables and summary.json)
CHARTED = ("paper", "residual")


def simulate_experiment(seed: int, settings=PAPER, params: HoverParams | None = None):
    """(training frame, held-out frame) of the paper's experiment, at the control rate."""
    factor = int(settings["control_rate_hz"] / settings["log_rate_hz"])
    n = (settings["samples"] - 1) * factor + 1
    train = make_dataset(settings["healthy_train"], [], 0, samples=n, seed=seed, log_rate=settings["control_rate_hz"],
                         params=params)
    test = make_dataset(settings["healthy_test"], settings["faults"], settings["faulty_runs"], samples=n,
                        seed=seed + 1, log_rate=settings["control_rate_hz"], params=params)
    return train, test, factor


def reproduce(out_dir, seed: int = 0, progress=None, settle: float = 0.0, evaluate_too: bool = True,
              params: HoverParams | None = None, seeds: int = 0, seeds_progress=None) -> dict:
    """Run the experiment, write the report into `out_dir`, return the summary dict.

    `params` are the vehicle's (Table 5 by default; `quanser_hover_measured()` for the real rig's).
    With `seeds` K > 0 the rates over seeds 0..K-1 (`seed_spread`, `seeds_progress` called once per seed)
    are in the report and under the summary's ``over_seeds``.
    """
    # beside the evaluation's worker processes, this one keeps to one BLAS thread as they do
    with one_blas_thread() if evaluate_too else contextlib.nullcontext():
        return _reproduce(out_dir, seed, progress, settle, evaluate_too, params, (seeds, seeds_progress))


def _reproduce(out_dir, seed, progress, settle, evaluate_too, params, seeds=(0, None)) -> dict:
    from quadfdd.core.output import staged_report

    step = progress or (lambda msg: None)
    t0 = time.perf_counter()
    _shared_imports()
    # the report is written whole into a fresh folder that replaces `out_dir` at the end
    with staged_report(Path(out_dir), "--out") as out:
        return _steps(out, seed, step, t0, settle, evaluate_too, params, seeds)


def _steps(out, seed, step, t0, settle, evaluate_too, params, seeds=(0, None)) -> dict:
    from quadfdd.core.output import write_text
    from quadfdd.report.build import write_reproduce_report

    evaluation_job = None
    if evaluate_too:  # its own process pool, running beside the fits below (their results do not meet)
        step("a small Monte-Carlo evaluation (every fault class, all methods), in the background")
        evaluation_job = _in_background(seed)
    step("simulating 15 + 39 runs at 500 Hz")
    params = params or HoverParams()
    train, test, factor = simulate_experiment(seed, params=params)
    labels, physical = labels_of(test), physical_truth(train, test, params)
    results, models = {}, {}
    for name, opts in VARIANTS.items():
        step(f"fitting and diagnosing ({name} fine level, {opts['secondary']} secondary variables)")
        fdd = variant(params, factor, settle, **opts).fit(train)
        diags = fdd.diagnose(test)
        results[name] = (fdd, diags)
        models[name] = summarize(diags, labels, params.airframe, physical)
    # Table 3 is the selection of the hybrid model the paper variant monitors with (fitted once)
    hybrid_fits = [fdd.secondary_.model_ for fdd, _ in results.values() if hasattr(fdd.secondary_, "model_")]
    hybrid = table3_of(hybrid_fits[0]) if hybrid_fits else table3(train, params=params)
    over_seeds = None
    if seeds[0]:
        step(f"the experiment over seeds 0..{seeds[0] - 1}")
        over_seeds = seed_spread(range(seeds[0]), settle=settle, params=params, progress=seeds[1])
    summary = {
        "quadfdd_version": __version__, "command": "reproduce", "seed": seed, "settings": {**PAPER, "settle_s": settle},
        "paper_verdicts": PAPER_VERDICTS, "variants": {k: v for k, v in VARIANTS.items()},
        "secondary_used": {name: secondary_used(fdd) for name, (fdd, _) in results.items()},
        "default_variant": "residual", "results": models, "hybrid_model": hybrid,
        "figures": figure_scoreboard(*results["paper"]),
        "evaluation": None, "over_seeds": over_seeds, "errors": [], "elapsed_s": None,
    }
    step("writing charts and the report")
    # the evaluation's sections come last, so the charts above them are drawn while it still runs
    charted = {name: results[name] for name in CHARTED}
    write_reproduce_report(out, summary, charted, evaluation_job)
    if evaluation_job is not None:
        summary["evaluation"] = evaluation_job.result().to_dict(runs=False)
    summary["elapsed_s"] = round(time.perf_counter() - t0, 2)
    write_text(out / "summary.json", json.dumps(jsonable(summary), indent=1))
    return summary


def figure_scoreboard(fdd: DoubleGranularityFDD, diags) -> list[dict]:
    """The paper's Figs. 4–23, one row each, from this run's `paper` variant (`quadfdd.app.figures`; the
    README's table is the same over ten seeds, `benchmarks/paper_figures.py`)."""
    from quadfdd.app.figures import context_of, figure_rows, measure_run

    dt = (fdd.sample_period_ or 0.002) * fdd.decimate_
    records = [measure_run(d, fdd.alarm.persistence, dt) for d in diags if d.label in ("A", "B")]
    return figure_rows(records, context_of(fdd))


def variant(params: HoverParams, factor: int, settle: float, fine: str, contribution: str,
            secondary: str, fine_rule: str = "sample") -> DoubleGranularityFDD:
    """The pipeline of one of the `VARIANTS`, decimating by `factor` after `settle` s."""
    from quadfdd.fdd.namer import Namer
    from quadfdd.fdd.run_window import RunWindow
    from quadfdd.fdd.stages import StageVariables

    return DoubleGranularityFDD(params=params, variables=StageVariables(fine=fine, secondary=secondary),
                                window=RunWindow(settle=settle, decimate=factor),
                                namer=Namer(contribution=contribution, fine_rule=fine_rule))


def secondary_used(fdd: DoubleGranularityFDD) -> dict:
    """Which secondary variables a fitted pipeline monitors: their source, the hybrid model's method per
    term (with ``"hybrid"``), the variables each stage uses."""
    out = {"source": fdd.variables.secondary, "variables": dict(fdd.variables_)}
    if fdd.variables.secondary == "hybrid":
        out["term_methods"] = fdd.secondary_.methods()
        out["left_out"] = dict(fdd.secondary_.constant_)
    return out


def _shared_imports() -> None:
    """Load, before the evaluation's worker forks, the modules this process loads for its own fits anyway (scipy's signal and optimize, numba for the compiled simulator): the
    children inherit them instead of loading them again (about 1 CPU-second in the worker)."""
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    from quadfdd.plant.simulate import compiled_loop

    compiled_loop()


def _in_background(seed: int):
    """The future of `quick_evaluation`, run in one worker process beside this one's steps (done here,
    at once, with one usable core). The overlap is the one speed trick of `reproduce`: see the README's
    benchmarks for what it buys. One worker, not two: it fits the seed's methods once, and two workers
    beside this process shared two cores three ways (slower, the same results)."""
    from concurrent.futures import Future

    from quadfdd.parallel import in_worker
    from quadfdd.runs.montecarlo import quick_evaluation

    if usable_cores() > 1:
        return in_worker(quick_evaluation, seed=seed, executor="serial")
    done = Future()
    done.set_result(quick_evaluation(seed=seed, executor="serial"))
    return done


def physical_truth(train, test, params) -> dict:
    """run -> the channel(s) each test run's fault disturbs most (`evaluation.physical_channels`)."""
    spread = healthy_torque_spread(train, params)
    return {int(r): physical_channels(run, spread) for r, run in runs_of(test)}


def seed_spread(seeds, settle: float = 0.0, params: HoverParams | None = None, progress=None,
                selections: dict | None = None) -> list[dict]:
    """The experiment's rates over several seeds: one row per (variant, group) with the rate pooled over
    every run of every seed, its Clopper–Pearson 95 % interval and the range of the per-seed rates
    (``{"rate", "low", "high", "seed_min", "seed_max"}`` per rate; `seed_table` prints them).

    The single-seed report shows one draw; this says how far another seed would move it. A dict given
    as `selections` receives, per seed, the method the hybrid model fitted to each term (Table 3's
    selection) of the variants with hybrid secondary variables.
    """
    import numpy as np

    from quadfdd.fdd.budget.peak_limits import binomial_interval

    params = params or HoverParams()
    per: dict = {}
    for seed in seeds:
        train, test, factor = simulate_experiment(seed, params=params)
        labels, physical = labels_of(test), physical_truth(train, test, params)
        for name, opts in VARIANTS.items():
            fdd = variant(params, factor, settle, **opts).fit(train)
            if selections is not None and opts["secondary"] == "hybrid":
                selections[seed] = fdd.secondary_.methods()
            for group, s in summarize(fdd.diagnose(test), labels, params.airframe, physical).items():
                per.setdefault((name, group), []).append(s)
        if progress is not None:
            progress(1)
    rows = []
    for (name, group), stats in per.items():
        n = sum(s["n_runs"] for s in stats)
        row = {"variant": name, "group": group, "seeds": len(stats), "runs": n}
        for key in SEED_RATES["healthy" if group == "healthy" else "faulty"]:
            vals = [s[SEED_SOURCES[key]] for s in stats]
            k = int(round(sum(v * s["n_runs"] for v, s in zip(vals, stats))))
            lo, hi = binomial_interval(k, n)
            row[key] = {"rate": k / n, "low": lo, "high": hi, "seed_min": min(vals), "seed_max": max(vals)}
        if group != "healthy":
            delays = [s["mean_delay_samples"] for s in stats if s["mean_delay_samples"] is not None]
            row["mean_delay_samples"] = float(np.mean(delays)) if delays else None
        rows.append(row)
    return rows


#: the rates `seed_spread` pools per group, and the summary's name of each
SEED_RATES = {"healthy": ("false_alarm",), "faulty": ("detection", "channel_accuracy", "components_accuracy")}
SEED_SOURCES = {"false_alarm": "false_alarm_rate", "detection": "detection_rate",
                "channel_accuracy": "channel_accuracy", "components_accuracy": "components_accuracy"}
