"""The double-granularity pipeline end to end on small simulated sets, persistence, bad input."""

import json
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.isolation import reconstructed_ratio
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.result import Diagnosis
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import StageVariables
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD

N = 1541  # 3.08 s at 500 Hz -> 155 samples at 50 Hz after decimation


@pytest.fixture(scope="module")
def train():
    return make_dataset(10, [], 0, samples=N, seed=10, log_rate=500)


@pytest.fixture(scope="module")
def fdd_residual(train):
    return DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(train)


@pytest.fixture(scope="module")
def fdd_paper(train):
    return DoubleGranularityFDD(variables=StageVariables(fine="paper"), window=RunWindow(decimate=10),
                                namer=Namer(fine_rule="auto")).fit(train)


@pytest.fixture(scope="module")
def test_set():
    faults = ["A", "B"] + [f"rotor:{i}" for i in range(1, 5)] + [f"motor:{i}" for i in range(1, 5)]
    return make_dataset(4, faults, 2, samples=N, seed=11, log_rate=500)


@pytest.fixture(scope="module")
def diagnoses(fdd_residual, test_set):
    return fdd_residual.diagnose(test_set)


def _by_label(diags):
    out = {}
    for d in diags:
        out.setdefault(d.label, []).append(d)
    return out


def test_residual_fine_level_names_the_right_components(diagnoses):
    groups = _by_label(diagnoses)
    for d in groups["A"]:
        assert d.detected and d.component_type == "rotor" and sorted(d.components) == [1, 3], d.evidence
    for d in groups["B"]:
        assert d.detected and d.component_type == "motor" and sorted(d.components) == [1, 4], d.evidence
    for i in range(1, 5):
        for d in groups[f"rotor:{i}"]:
            assert d.component_type == "rotor" and d.components == [i], d.evidence
        for d in groups[f"motor:{i}"]:
            assert d.component_type == "motor" and d.components == [i], d.evidence


def test_healthy_runs_not_alarmed(diagnoses):
    healthy = _by_label(diagnoses)["healthy"]
    assert sum(d.detected for d in healthy) <= 1


def test_fault_A_physics_channel_is_yaw(diagnoses):
    # a symmetric-ish loss on the front and back rotors unbalances drag (yaw) more than thrust (roll)
    for d in _by_label(diagnoses)["A"]:
        assert d.physics_channel == "yaw"
        assert d.angle_offsets["yaw"] > 0


def test_paper_fine_level_names_the_components_from_its_run_means(fdd_paper, test_set):
    # the paper's fine set on the commanded voltages and the per-rotor momenta: both stages' residual spaces
    # are degenerate, so the run means' loss-signed shifts name the components (`Namer(fine_rule="auto")`)
    assert fdd_paper.variables_["motor"] == ["Vc1", "Vc2", "Vc3", "Vc4"]
    assert set(fdd_paper.run_monitors_) == {"motor", "rotor"}
    want = {"A": ("rotor", [1, 3]), "B": ("motor", [1, 4]),
            **{f"{kind}:{i}": (kind, [i]) for kind in ("rotor", "motor") for i in range(1, 5)}}
    for d in fdd_paper.diagnose(test_set[test_set.fault != "healthy"]):
        assert d.detected and (d.component_type, sorted(d.components)) == want[d.label], d.evidence


def test_the_per_sample_rule_cannot_name_fault_b_from_the_commanded_voltages(fdd_paper, test_set):
    # the loop's correction of the weak drives is far below the commanded voltages' sample jitter: no
    # per-sample alarm of the motor stage, so the per-sample rule does not name motors 1 and 4
    fdd = fdd_paper.set_params(namer__fine_rule="sample")
    try:
        for d in fdd.diagnose(test_set[test_set.fault == "B"]):
            assert not d.stages["motor"].alarmed and d.stages["motor"].run_alarmed
            assert sorted(d.components) != [1, 4]
    finally:
        fdd_paper.set_params(namer__fine_rule="auto")


def test_paper_motor_stage_takes_the_voltages_without_commanded_ones(train):
    no_vc = train.drop(columns=["Vc1", "Vc2", "Vc3", "Vc4"])
    fdd = DoubleGranularityFDD(variables=StageVariables(fine="paper", secondary="physics"),
                               window=RunWindow(decimate=10)).fit(no_vc[no_vc.run < 6])
    assert fdd.variables_["motor"] == ["V1", "V2", "V3", "V4"]


def test_healthy_residuals_zero_mean_inside_limits(fdd_residual):
    h = make_dataset(6, [], 0, samples=N, seed=12, log_rate=500)
    f = fdd_residual.features(h)
    for stage in ("motor", "rotor"):
        cols = fdd_residual.variables_[stage]
        x = f[cols].to_numpy()
        # zero mean: within 4 standard errors of the run-mean spread
        run_means = f.groupby("run")[cols].mean().to_numpy()
        se = run_means.std(axis=0, ddof=1) / np.sqrt(len(run_means)) + 1e-12
        assert np.all(np.abs(run_means.mean(axis=0)) < 4 * se + 0.05 * x.std(axis=0))
        rate = fdd_residual.monitors_[stage].alarms(f[cols])["any"].mean()
        assert rate < 0.03  # nominal 1 % at 99 % limits, with sampling slack


def test_reconstruction_removes_a_single_variable_fault(fdd_residual, train):
    mon = fdd_residual.monitors_["motor"]
    f = fdd_residual.features(train)
    z = (f[fdd_residual.variables_["motor"]].to_numpy() - mon.mean_) / mon.scale_
    z[:, 2] += 10.0
    assert np.median(reconstructed_ratio(mon, z, [])) > 1
    assert np.median(reconstructed_ratio(mon, z, [2])) < 1


def test_diagnosis_json_round_trip(diagnoses):
    d = diagnoses[-1]
    text = d.to_json()
    back = Diagnosis.from_json(text)
    assert back.to_dict() == json.loads(text)
    assert back.components == d.components and back.stages["detection"].t2_limit == d.stages["detection"].t2_limit


def test_model_zip_round_trip(fdd_residual, test_set, tmp_path):
    path = fdd_residual.save(tmp_path / "model.zip")
    loaded = DoubleGranularityFDD.load(path)
    sub = test_set[test_set.run.isin(test_set.run.unique()[[0, 5, 9]])]
    a, b = fdd_residual.diagnose(sub), loaded.diagnose(sub)
    assert [x.to_dict() for x in a] == [y.to_dict() for y in b]


def test_paper_model_keeps_its_run_level_limits(fdd_paper, test_set, tmp_path):
    loaded = DoubleGranularityFDD.load(fdd_paper.save(tmp_path / "paper.zip"))
    assert {k: m.t2_limit_ for k, m in loaded.run_monitors_.items()} == {
        k: m.t2_limit_ for k, m in fdd_paper.run_monitors_.items()}
    sub = test_set[test_set.fault.isin(["A", "B"])]
    assert [x.to_dict() for x in fdd_paper.diagnose(sub)] == [y.to_dict() for y in loaded.diagnose(sub)]


def test_refuses_other_version_and_corrupt_zip(fdd_residual, tmp_path):
    path = fdd_residual.save(tmp_path / "model.zip")
    with zipfile.ZipFile(path) as z:
        meta = json.loads(z.read("meta.json"))
        arrays = z.read("arrays.npz")
    meta["format_version"] = 999
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("meta.json", json.dumps(meta))
        z.writestr("arrays.npz", arrays)
    with pytest.raises(QuadfddError, match="version"):
        DoubleGranularityFDD.load(other)
    bad = tmp_path / "bad.zip"
    bad.write_bytes(path.read_bytes()[:200])
    with pytest.raises(QuadfddError):
        DoubleGranularityFDD.load(bad)


def test_missing_column_is_named(fdd_residual, test_set):
    with pytest.raises(QuadfddError, match="V3"):
        fdd_residual.diagnose(test_set.drop(columns=["V3"]))


def test_short_run_refused(fdd_residual, test_set):
    short = test_set[test_set.t < 0.1]
    with pytest.raises(QuadfddError, match="too short"):
        fdd_residual.diagnose(short)


def test_a_one_sample_run_is_listed_and_the_others_diagnosed(fdd_residual, test_set, diagnoses, tmp_path):
    runs = sorted(test_set.run.unique())[:4]
    first = test_set[test_set.run == runs[0]]
    data = pd.concat([test_set[test_set.run.isin(runs[1:])], first.iloc[:1]])  # the short run last in the rows
    diags = fdd_residual.diagnose(data)
    assert [d.run for d in diags] == runs
    refused = diags[0]
    assert refused.status == "inconclusive" and "too short" in refused.reason and "1 samples" in refused.reason
    assert refused.verdict().startswith("inconclusive: the run is too short")
    by_run = {d.run: d for d in diagnoses}
    assert [d.to_dict() for d in diags[1:]] == [by_run[r].to_dict() for r in runs[1:]]  # as diagnosed alone
    data.to_csv(tmp_path / "d.csv", index=False)
    fdd_residual.save(tmp_path / "m.zip")
    out = CliRunner().invoke(main, ["diagnose", str(tmp_path / "m.zip"), str(tmp_path / "d.csv"), "--report",
                                    str(tmp_path / "rep")])
    assert out.exit_code == 0, out.output
    assert f"run {runs[0]}" in out.output and "too short" in out.output
    assert "too short" in (tmp_path / "rep" / "index.html").read_text()


def test_nan_refused(fdd_residual, test_set):
    bad = test_set.copy()
    bad.loc[bad.index[3], "phi"] = np.nan
    with pytest.raises(QuadfddError, match="phi"):
        fdd_residual.diagnose(bad)


def test_unfitted_and_bad_options(train):
    with pytest.raises(QuadfddError, match="not fitted"):
        DoubleGranularityFDD().diagnose(train)
    with pytest.raises(QuadfddError, match="StageVariables: fine must be one of"):
        DoubleGranularityFDD(variables=StageVariables(fine="nope")).fit(train)
    with pytest.raises(QuadfddError, match="contribution"):
        DoubleGranularityFDD(namer=Namer(contribution="nope")).fit(train)


@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_cli_fit_diagnose_reproduce(tmp_path):
    runner = CliRunner()
    h, d = tmp_path / "h.csv", tmp_path / "d.csv"
    assert runner.invoke(main, ["simulate", "--healthy-runs", "6", "--runs", "0", "--samples", "1200", "--seed", "1",
                                "--out", str(h)]).exit_code == 0
    assert runner.invoke(main, ["simulate", "--healthy-runs", "0", "--fault", "B", "--runs", "1", "--samples", "1200",
                                "--seed", "2", "--out", str(d)]).exit_code == 0
    r = runner.invoke(main, ["fit", str(h), "--out", str(tmp_path / "m.zip")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(main, ["diagnose", str(tmp_path / "m.zip"), str(d), "--json", "--report", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])["runs"]
    assert out[0]["detected"] and out[0]["component_type"] == "motor"
    assert (tmp_path / "rep" / "index.html").exists()
    r = runner.invoke(main, ["diagnose", str(tmp_path / "nothere.zip"), str(d)])
    assert r.exit_code == 2 and "Error" in r.output
    r = runner.invoke(main, ["reproduce", "--out", str(tmp_path / "repro")])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "repro" / "summary.json").read_text())
    res = summary["results"]["residual"]
    assert res["A"]["components_accuracy"] == 1.0 and res["B"]["components_accuracy"] == 1.0
    assert res["healthy"]["false_alarm_rate"] <= 0.1
    assert (tmp_path / "repro" / "index.html").read_text().count("<img") >= 10
    from quadfdd.report.check import check_page

    assert check_page(tmp_path / "repro" / "index.html") == []  # parses, images exist and have captions, links resolve


def test_motor_model_recovers_the_plant_motor(train):
    from quadfdd.model.motor_fit import FittedMotorModel
    from quadfdd.vehicle.params import HoverParams

    p = HoverParams()
    mm = FittedMotorModel(4).fit(train)
    a_true = np.exp(-mm.dt_ / p.tau_m)  # exact discretisation of the first-order motor
    np.testing.assert_allclose(mm.coef_[:, 0], a_true, rtol=2e-4)
    np.testing.assert_allclose(mm.coef_[:, 1], (1 - a_true) * p.k_omega, rtol=2e-3)


def test_sensor_bias_is_not_blamed_on_an_actuator(fdd_residual):
    data = make_dataset(0, ["sensor:phi"], 3, samples=N, seed=13, log_rate=500)
    for d in fdd_residual.diagnose(data):
        assert d.detected and d.component_type == "none", d.evidence


def test_stage_absent_without_its_data_and_said(train, diagnoses):
    no_cmd = train.drop(columns=["Vc1", "Vc2", "Vc3", "Vc4"])
    fdd = DoubleGranularityFDD(variables=StageVariables(fine="residual"), window=RunWindow(decimate=10)).fit(no_cmd)
    assert "motor" not in fdd.monitors_ and "rotor" in fdd.monitors_
    assert any("motor" in n and "r_drive" in n for n in fdd.notes())
    auto = DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(no_cmd)  # the default: the next set the data give
    assert auto.fine_used_ == {"motor": "effectiveness", "rotor": "residual"}
    # a flight log's columns (no commanded voltages, no rotor speeds): the residual set gives no fine stage
    bare = no_cmd.drop(columns=[c for c in no_cmd.columns if str(c).startswith("Omega")])
    with pytest.raises(QuadfddError, match=r"the fine set 'residual' gives no fine stage.*motor stage: needs.*--fine auto"):
        DoubleGranularityFDD(variables=StageVariables(fine="residual"), window=RunWindow(decimate=10)).fit(bare)
    fig = diagnoses[0].plot()
    assert len(fig.axes) == 2 * len(diagnoses[0].stages)


def test_rotor_residual_does_not_depend_on_row_order(fdd_residual, test_set):
    sub = test_set[test_set.run.isin([0, 5])]
    shuffled = sub.sample(frac=1.0, random_state=0).sort_values("t", kind="stable")  # runs interleaved
    a = fdd_residual.secondary_.transform(sub)["r_omega1"]
    b = fdd_residual.secondary_.transform(shuffled)["r_omega1"].loc[sub.index]
    np.testing.assert_allclose(b.to_numpy(), a.to_numpy(), rtol=1e-12, atol=1e-9)


README_CLI = """
quadfdd simulate --healthy-runs 15 --runs 0 --seed 0 --out healthy.csv
quadfdd simulate --healthy-runs 0 --fault A --fault rotor:3 --runs 3 --seed 1 --out test.csv
quadfdd fit healthy.csv --out model.zip
quadfdd diagnose model.zip test.csv --json
"""


def test_readme_cli_path_names_the_faulty_rotors(tmp_path, monkeypatch):
    """The README's own commands, verbatim: Fault A names rotors 1 and 3, rotor:3 names rotor 3."""
    import shlex

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    for line in README_CLI.strip().splitlines():
        assert line in readme, f"the README no longer shows: {line}"
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    out = None
    for line in README_CLI.strip().splitlines():
        r = runner.invoke(main, shlex.split(line)[1:])
        assert r.exit_code == 0, (line, r.output)
        out = r.stdout
    diags = json.loads(out.strip().splitlines()[-1])["runs"]
    by_label = {}
    for d in diags:
        by_label.setdefault(d["label"], []).append(sorted(d["components"]))
    assert by_label["A"] == [[1, 3]] * 3
    assert by_label["rotor:3"] == [[3]] * 3


def test_fit_refuses_an_aliased_rotor_speed_residual(tmp_path):
    runner = CliRunner()
    h = tmp_path / "h.csv"
    assert runner.invoke(main, ["simulate", "--healthy-runs", "3", "--runs", "0", "--samples", "100", "--log-rate", "50",
                                "--out", str(h)]).exit_code == 0
    r = runner.invoke(main, ["fit", str(h), "--out", str(tmp_path / "m.zip"), "--fine", "residual"])
    assert r.exit_code != 0 and "aliases" in r.output and "--log-rate 500" in r.output and "'auto'" in r.output
    r = runner.invoke(main, ["fit", str(h), "--out", str(tmp_path / "m.zip")])  # auto: the rotor speeds left out
    assert r.exit_code == 0, r.output
    assert "aliases below 200 Hz, so the rotor stage does not use it" in r.output
    assert "stage 'rotor' is absent" not in r.output and "rotor (paper" in r.output
    r = runner.invoke(main, ["fit", str(h), "--fine", "paper", "--out", str(tmp_path / "m.zip")])
    assert r.exit_code == 0, r.output
    # the paper's fine set is named as the paper methods name it: from its run means where it is degenerate
    assert DoubleGranularityFDD.load(tmp_path / "m.zip").namer.fine_rule == "auto"


def test_the_library_refuses_the_aliased_residual_the_command_line_refuses():
    """The aliasing guard is the estimator's own: a script gets the refusal (and `auto` its note) too."""
    slow = make_dataset(4, [], 0, samples=100, seed=5, log_rate=50)
    with pytest.raises(QuadfddError, match="logged at 50 Hz: the rotor-speed residual .* aliases below 200 Hz"):
        DoubleGranularityFDD(variables=StageVariables(fine="residual")).fit(slow)
    auto = DoubleGranularityFDD().fit(slow)  # the default fine set is 'auto', as fit --fine's
    assert auto.fine_used_["rotor"] == "paper" and "r_omega1" not in auto.variables_["rotor"]
    assert any("the rotor stage does not use it" in n for n in auto.notes())
    fast = DoubleGranularityFDD(variables=StageVariables(fine="auto"), window=RunWindow(decimate=10)).fit(
        make_dataset(4, [], 0, samples=1000, seed=5, log_rate=500))
    assert fast.fine_used_["rotor"] == "residual" and not fast.notes()


def test_auto_decimation_is_the_estimators():
    """``RunWindow(decimate="auto")`` keeps data at 500 Hz down to 50 Hz (every 10th sample), as `fit` does."""
    data = make_dataset(4, [], 0, samples=200, seed=6, log_rate=500)
    fdd = DoubleGranularityFDD(window=RunWindow(decimate="auto")).fit(data)
    per_run = data.groupby("run").size().to_numpy()
    assert fdd.decimate_ == 10 and (per_run >= 200).all()
    assert fdd.features(data).groupby("run").size().tolist() == list(-(-per_run // 10))


def test_data_at_another_rate_than_the_model_is_refused(fdd_residual):
    data = make_dataset(0, ["B"], 1, samples=400, seed=31, log_rate=250)  # the model was fitted at 500 Hz
    with pytest.raises(QuadfddError, match="sampled every 0.004 s .* fitted on data sampled every 0.002 s"):
        fdd_residual.diagnose(data)


def test_run_order_and_positions_equal_pandas_groupby():
    """`io.dataset.run_order` / `positions_in_runs` / `run_rows` group rows as ``groupby(run, sort=True)``
    does: runs in sorted key order with their ids, rows in order, keyless rows left out."""
    import pandas as pd

    from quadfdd.data.dataset import positions_in_runs, run_order, run_rows

    rng = np.random.default_rng(0)
    for keys in (rng.integers(0, 5, 200), rng.choice(np.array(["b", "a", "log_10", "log_2"]), 150),
                 np.where(rng.random(120) < 0.1, np.nan, rng.integers(0, 4, 120).astype(float)), np.zeros(0)):
        series = pd.Series(keys)
        order, starts, names = run_order(keys)
        groups = [(k, g.index.to_numpy()) for k, g in series.groupby(series, sort=True)]
        assert [order[a:b].tolist() for a, b in zip(starts[:-1], starts[1:])] == [g.tolist() for _, g in groups]
        assert names == [k for k, _ in groups]
        frame = pd.DataFrame({"run": keys})
        assert [(k, r.tolist()) for k, r in run_rows(frame)] == [(k, g.tolist()) for k, g in groups]
        known = series.notna().to_numpy()
        np.testing.assert_array_equal(positions_in_runs(keys)[known],
                                      series.groupby(series).cumcount().to_numpy()[known])
