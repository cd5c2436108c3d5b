"""Monte-Carlo evaluation: identical numbers across executors, rates from run records, bad input."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core.errors import QuadfddError
from quadfdd.parallel import dask_client
from quadfdd.runs.montecarlo import Unit, evaluate, run_unit, unit_seed
from result_schema import valid

SMALL = dict(runs=2, seeds=1, severities=(1.0,), faults=("B", "motor:2"), healthy_runs=2,
             methods=("residual", "single-pca", "prior-residual"))


def _numbers(result):
    d = result.to_dict(runs=True)
    d.pop("elapsed_s")
    d.pop("executor")  # where the units ran, not what they found
    return json.dumps(d, sort_keys=True)


@pytest.fixture(scope="module")
def serial():
    return evaluate(executor="serial", **SMALL)


def test_rates_are_shares_of_the_run_records(serial):
    for row in serial.rows:
        recs = serial.records[(row["method"], row["fault"], row["severity"])]
        assert row["n_runs"] == len(recs) == (2 if row["fault"] != "healthy" else 2)
        if row["fault"] == "healthy":
            assert row["false_alarm_rate"] == np.mean([r["detected"] for r in recs])
            assert row["sample_alarm_rate"] == pytest.approx(np.mean([r["sample_alarm_rate"] for r in recs]))
        else:
            assert row["detection_rate"] == np.mean([r["detected"] for r in recs])
            if row["method"] != "prior-residual":
                assert row["components_accuracy"] == np.mean([r["components_ok"] for r in recs])


def test_residual_fine_level_names_the_faulty_motors(serial):
    rows = {(r["method"], r["fault"]): r for r in serial.rows}
    assert rows[("residual", "B")]["components_accuracy"] == 1.0
    assert rows[("residual", "motor:2")]["components_accuracy"] == 1.0
    recs = serial.records[("residual", "B", 1.0)]
    assert all(r["components"] == [1, 4] and r["component_type"] == "motor" for r in recs)


def test_prior_residual_cannot_name_components(serial):
    for row in serial.rows:
        if row["method"] == "prior-residual" and row["fault"] != "healthy":
            assert row["type_accuracy"] is None and row["components_accuracy"] is None
            assert row["channel_accuracy"] is not None


def test_process_pool_gives_identical_numbers(serial):
    assert _numbers(evaluate(executor="processes", workers=2, **SMALL)) == _numbers(serial)


def test_small_work_runs_serially_and_says_so():
    from quadfdd.runs.montecarlo import MIN_POOL_UNITS_PER_SEED, choose_executor

    kind, why = choose_executor(3, 1, workers=2, cpus=2)
    assert kind == "serial" and "3 work unit(s) per seed" in why
    assert choose_executor(MIN_POOL_UNITS_PER_SEED * 2, 2, workers=2, cpus=2)[0] == "processes"
    assert choose_executor(100, 1, workers=2, cpus=1)[0] == "serial"
    assert choose_executor(100, 1, workers=1, cpus=8)[0] == "serial"


def test_dask_gives_identical_numbers(serial):
    pytest.importorskip("distributed")
    client = dask_client("local", workers=1, processes=False)
    try:
        assert _numbers(evaluate(executor=client, **SMALL)) == _numbers(serial)
    finally:
        client.close()


def test_a_unit_does_not_depend_on_the_other_units(serial):
    alone = evaluate(executor="serial", **{**SMALL, "faults": ("motor:2",)})
    key = ("residual", "motor:2", 1.0)
    assert alone.records[key] == serial.records[key]


def test_derived_seeds_differ_by_unit_and_training():
    a = Unit(0, "B", 1.0, 2)
    seeds = {unit_seed(a), unit_seed(Unit(0, "B", 0.5, 2)), unit_seed(Unit(1, "B", 1.0, 2)),
             unit_seed(Unit(0, "motor:1", 1.0, 2)), unit_seed(Unit(0, "healthy", None, 2))}
    assert len(seeds) == 5
    assert unit_seed(a) == unit_seed(Unit(0, "B", 1.0, 5))  # the run count does not move the seed


def test_result_views(serial):
    frame = serial.to_frame()
    assert len(frame) == len(serial.rows) == 3 * 3
    head = {r["method"]: r for r in serial.headline()}
    assert head["residual"]["components_accuracy"] == 1.0
    json.dumps(serial.to_dict(runs=True))
    fig = serial.plot()
    assert len(fig.axes) == 4
    # pooled rows are computed once; a caller changing its copy changes no other caller's
    from quadfdd.runs.montecarlo import _row

    first = serial.pooled()
    first[0]["n_runs"] = -1
    again = serial.pooled()
    assert again[0]["n_runs"] != -1
    method, fault = again[0]["method"], again[0]["fault"]
    recs = [r for (m, f, _), rs in serial.records.items() if (m, f) == (method, fault) for r in rs]
    fresh = {k: v for k, v in _row(method, fault, None, recs, serial._truth(fault)).items() if k != "severity"}
    assert again[0] == fresh


@pytest.mark.parametrize("kwargs, message", [
    ({"faults": ("C",)}, "unknown fault"),
    ({"runs": 0}, "runs must be"),
    ({"methods": ("magic",)}, "unknown method"),
    ({"severities": (0.0,)}, "must be > 0"),
    ({"faults": ("A",), "severities": (4.0,)}, "rotor loss"),
    ({"seeds": 0}, "seeds must be"),
])
def test_bad_input_is_refused_before_any_work(kwargs, message):
    with pytest.raises(QuadfddError, match=message):
        evaluate(executor="serial", **{**SMALL, **kwargs})


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(QuadfddError, match="could not connect to the Dask scheduler"):
        dask_client("tcp://127.0.0.1:1", timeout=1)


def test_cli_errors_and_json(tmp_path):
    runner = CliRunner()
    res = runner.invoke(main, ["evaluate", "--runs", "0", "--serial"])
    assert res.exit_code == 2 and "runs must be" in res.output
    res = runner.invoke(main, ["evaluate", "--faults", "nope", "--serial"])
    assert res.exit_code == 2 and "unknown fault" in res.output
    res = runner.invoke(main, ["evaluate", "--runs", "1", "--seeds", "1", "--severities", "1", "--faults", "motor:3",
                               "--methods", "residual", "--healthy-runs", "1", "--serial", "--json",
                               "--out", str(tmp_path / "ev")])
    assert res.exit_code == 0, res.output
    data = valid(res.stdout.splitlines()[0])
    assert {r["fault"] for r in data["results"]["rows"]} == {"healthy", "motor:3"}
    assert (tmp_path / "ev" / "index.html").exists()
    assert valid(tmp_path / "ev" / "evaluation.json")["results"] == data["results"]


def test_run_unit_healthy_has_no_truth():
    res = run_unit(Unit(0, "healthy", None, 1, methods=("prior-residual",)))
    assert res["truth"] == {"faulty": False}
    assert len(res["records"]["prior-residual"]) == 1


def _synthetic(accel_extra, n=200, runs=1, seed=1):
    """Runs whose rates integrate exactly B·V (+ an extra acceleration per channel)."""
    import pandas as pd

    from quadfdd.core import schema
    from quadfdd.plant.prior import prior_model

    b = prior_model()[1][3:]
    rng = np.random.default_rng(seed)
    frames = []
    for r in range(runs):
        t = np.arange(n) * 0.02
        v = 5.0 + 0.3 * rng.standard_normal((n, 4))
        acc = v @ b.T + accel_extra + 0.05 * rng.standard_normal((n, 3))
        rates = np.vstack([np.zeros(3), np.cumsum(0.5 * (acc[1:] + acc[:-1]) * 0.02, axis=0)])
        f = pd.DataFrame({schema.RUN: r, schema.TIME: t})
        for k, c in enumerate(schema.EULER_RATES):
            f[c] = rates[:, k]
        for k, c in enumerate(schema.voltages(4)):
            f[c] = v[:, k]
        frames.append(f)
    return pd.concat(frames, ignore_index=True)


def test_prior_residual_is_zero_when_the_prior_model_holds_and_finds_the_disturbed_channel():
    from quadfdd.runs.baselines import PriorResidualDetector

    det = PriorResidualDetector(window=1).fit(_synthetic(np.zeros(3), runs=3))
    # the healthy residual is the small acceleration noise only: mean ~0 against the B·V scale
    assert np.all(np.abs(det.center_) < 0.05) and np.all(det.scale_ < 0.2)
    diag = det.diagnose(_synthetic(np.array([0.0, 3.0, 0.0]), seed=2))[0]
    assert diag.detected and diag.channels == ["pitch"]
    assert not det.diagnose(_synthetic(np.zeros(3), seed=3))[0].detected


def test_seed_groups_on_a_pool_give_identical_numbers():
    """With several seeds a pool runs one seed per task (each seed's methods fitted once): same numbers."""
    from quadfdd.runs.montecarlo import evaluate

    two = {**SMALL, "seeds": 2, "methods": ("residual",), "faults": ("B",)}
    ticks = []
    pooled = evaluate(executor="processes", workers=2, progress=ticks.append, **two)
    assert _numbers(pooled) == _numbers(evaluate(executor="serial", **two))
    assert sum(ticks) == 2 * (1 + 1)  # every unit counted once (healthy + B, per seed)
