"""Plausible but bad datasets and API arguments: one clear QuadfddError each, never a traceback."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.fdd.alarm import AlarmRule
from quadfdd.fdd.run_window import RunWindow
from quadfdd.monitoring import PCAMonitor
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD


def _no_rotor_speeds(frame):
    """Data at 50 Hz without measured rotor speeds (the rotor-speed residual would alias: refused)."""
    return frame.drop(columns=[c for c in frame.columns if c.startswith("Omega") and not c.endswith("_true")])


@pytest.fixture(scope="module")
def train():
    return _no_rotor_speeds(make_dataset(4, [], 0, samples=60, seed=1, log_rate=50))


@pytest.fixture(scope="module")
def test_set():
    return _no_rotor_speeds(make_dataset(1, ["A"], 1, samples=60, seed=2, log_rate=50))


@pytest.fixture(scope="module")
def fdd(train):
    return DoubleGranularityFDD().fit(train)


def one_line_cli(args, code, *fragments):
    out = CliRunner().invoke(main, [str(a) for a in args])
    assert out.exit_code == code, out.output
    assert out.output.startswith("Error: ") and out.output.count("\n") == 1, out.output
    for f in fragments:
        assert f in out.output, out.output


@pytest.mark.parametrize("make, fragment", [
    (lambda tr: tr.iloc[:0], "no rows"),
    (lambda tr: tr.iloc[:1], "too short"),
    (lambda tr: tr.assign(V1=tr.V1.astype(object).where(tr.index != 5, "x")), "non-numeric"),
    (lambda tr: tr.assign(V1=tr.V1.where(tr.index != 5, np.nan)), "NaN or infinite"),
    (lambda tr: tr.assign(Vc2=tr.Vc2.where(tr.index != 7, np.inf)), "NaN or infinite"),
    (lambda tr: tr.assign(V1=tr.V1.where(tr.index != 5, 1e308)), "beyond any physical voltage"),  # the physical bounds come first
    (lambda tr: tr.assign(run=tr.run.where(tr.index != 5, np.nan)), "no run id"),
    (lambda tr: pd.concat([tr, tr[["V1"]]], axis=1), "V1 appear more than once"),
    # stamps repeated at a run's start: fit said "NaN or inf in tau_r_yaw" (a derivative over zero seconds)
    (lambda tr: tr.assign(t=tr.t.where(~((tr.run == 0) & (tr.index < 10)), 0.0)), "repeats 0 s at row 1 .9 such"),
])
def test_bad_training_data(train, make, fragment):
    with np.errstate(all="ignore"), pytest.raises(QuadfddError, match=fragment):
        DoubleGranularityFDD().fit(make(train))


def test_bad_training_files_through_the_cli(tmp_path, train):
    header = tmp_path / "header.csv"
    header.write_text(",".join(train.columns) + "\n")
    one_line_cli(["fit", header, "--out", tmp_path / "m.zip"], 1, "no rows")
    single = tmp_path / "one.csv"
    train.iloc[:1].to_csv(single, index=False)
    one_line_cli(["fit", single, "--out", tmp_path / "m.zip"], 1, "too short")
    pytest.importorskip("pyarrow")
    empty = tmp_path / "empty.parquet"
    train.iloc[:0].to_parquet(empty)
    one_line_cli(["fit", empty, "--out", tmp_path / "m.zip"], 1, "no rows")
    assert not (tmp_path / "m.zip").exists()


def test_pca_monitor_refuses_an_overflowing_scale():
    X = np.random.default_rng(0).standard_normal((50, 3))
    X[3, 1] = 1e308
    with np.errstate(all="ignore"), pytest.raises(QuadfddError, match=r"\['1'\].*too large to scale"):
        PCAMonitor().fit(X)


def test_data_without_the_model_s_variables(fdd, test_set):
    lacking = test_set.drop(columns=[c for c in test_set.columns if c.startswith(("Vc", "Omega"))])
    with pytest.raises(QuadfddError, match="lack the variable.*r_drive1.*commanded voltages"):
        fdd.diagnose(lacking)


def test_string_onset_string_and_fractional_run_ids(fdd, test_set):
    reference = fdd.diagnose(test_set)
    text_onset = fdd.diagnose(test_set.assign(fault_onset="soon"))
    assert [d.detected for d in text_onset] == [d.detected for d in reference]
    assert all(d.delay == d.first_alarm for d in text_onset if d.detected)  # no onset: delay from sample 0
    fractional = fdd.diagnose(test_set.assign(run=test_set.run + 0.5))
    assert [d.run for d in fractional] == [0.5, 1.5]
    named = fdd.diagnose(test_set.assign(run="r" + test_set.run.astype(str)))
    assert [d.run for d in named] == ["r0", "r1"]
    assert [d.detected for d in named] == [d.detected for d in reference]
    assert [d.run for d in fdd.diagnose(test_set.assign(run=test_set.run.astype(float)))] == [0, 1]


@pytest.mark.parametrize("options, fragment", [
    ({"alarm": AlarmRule(persistence=float("nan"))}, "AlarmRule: persistence must be a whole number >= 1"),
    ({"alarm": AlarmRule(persistence=0)}, "persistence"),
    ({"window": RunWindow(min_samples=0)}, "min_samples"),
    ({"window": RunWindow(decimate=1.5)}, "decimate must be a whole number >= 1 or one of 'auto'; got 1.5"),
    ({"window": RunWindow(settle=float("nan"))}, "settle"),
    ({"namer": "paper"}, "namer must be a Namer; got 'paper'"),
    ({"centering": "local"}, "centering must be one of 'trajectory', 'global'"),
])
def test_bad_options_are_refused_at_fit(train, options, fragment):
    with pytest.raises(QuadfddError, match=fragment):
        DoubleGranularityFDD(**options).fit(train)


def test_unfitted_use_raises_not_fitted(train):
    for call in (lambda f: f.features(train), lambda f: f.diagnose(train), lambda f: f.notes()):
        with pytest.raises(NotFittedError):
            call(DoubleGranularityFDD())
    with pytest.raises(QuadfddError, match="DataFrame"):
        DoubleGranularityFDD().fit(np.zeros((10, 3)))
