"""The pipeline with the hybrid model's secondary variables (`secondary="hybrid"`): verdicts, columns, bundles."""

import json
import zipfile

import numpy as np
import pytest

from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import StageVariables
from quadfdd.model.secondary import SecondaryVariables
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD

N = 1541  # 3.08 s at 500 Hz -> 155 samples at 50 Hz after decimation


@pytest.fixture(scope="module")
def train():
    return make_dataset(10, [], 0, samples=N, seed=20, log_rate=500)


@pytest.fixture(scope="module")
def test_set():
    return make_dataset(2, ["A", "B"], 2, samples=N, seed=21, log_rate=500)


@pytest.fixture(scope="module")
def fdd(train):
    return DoubleGranularityFDD(variables=StageVariables(secondary="hybrid"), window=RunWindow(decimate=10)).fit(train)


def test_faults_A_and_B_detected_and_named(fdd, test_set):
    diags = fdd.diagnose(test_set)
    for d in diags:
        if d.label == "A":
            assert d.detected and d.component_type == "rotor" and sorted(d.components) == [1, 3], d.evidence
        elif d.label == "B":
            assert d.detected and d.component_type == "motor" and sorted(d.components) == [1, 4], d.evidence
    assert sorted({d.label for d in diags}) == ["A", "B", "healthy"]


def test_torques_come_from_the_fitted_terms(fdd, train):
    hybrid = fdd.secondary_.transform(train)
    physics = SecondaryVariables().fit(train).transform(train)
    # the prior model's aerodynamic torques are the physics' (Table 5's gains, voltages)
    np.testing.assert_allclose(hybrid[["tau_a_yaw", "tau_a_pitch", "tau_a_roll"]], physics[["tau_a_yaw", "tau_a_pitch",
                                                                                            "tau_a_roll"]])
    # the yaw rotor term: an identified model of voltages alone, against the formula on rotor speeds
    sel = fdd.secondary_.model_.selection_["rotor_yaw"]["method"]
    assert sel == "SSI"
    values = fdd.secondary_.model_.term_values(train)["rotor_yaw"].to_numpy()
    np.testing.assert_array_equal(hybrid["tau_r_yaw"].to_numpy(), values)
    assert np.corrcoef(values, physics["tau_r_yaw"])[0, 1] > 0.9
    assert not np.allclose(values, physics["tau_r_yaw"])
    # the body terms' Taylor expansion at the training data's mean rates: (Jyy - Jzz)(θ'0·ψ' + ψ'0·θ' - ψ'0·θ'0)
    # for roll, by hand; the yaw term has Jxx - Jyy = 0 (Table 5) and is identically zero: left out, said why
    jxx, jyy, jzz = fdd.params_.airframe.inertia
    r0 = {c: train[c].mean() for c in ("psi_dot", "theta_dot", "phi_dot")}
    frame = train
    want_roll = (jyy - jzz) * (r0["theta_dot"] * frame.psi_dot + r0["psi_dot"] * frame.theta_dot
                               - r0["psi_dot"] * r0["theta_dot"])
    np.testing.assert_allclose(hybrid["tau_b_roll"].to_numpy(), want_roll.to_numpy(), rtol=1e-6, atol=1e-15)
    assert {"tau_b_pitch", "tau_b_roll"} <= set(fdd.variables_["coarse"])
    assert jxx == jyy and "tau_b_yaw" not in hybrid.columns and "tau_b_yaw" not in fdd.variables_["coarse"]
    assert "TSE" in fdd.secondary_.missing_reasons(train)["tau_b_yaw"]


def test_bundle_round_trip_and_refusals(fdd, test_set, tmp_path):
    path = fdd.save(tmp_path / "model.zip")
    loaded = DoubleGranularityFDD.load(path)
    assert loaded.variables.secondary == "hybrid" and loaded.secondary_.methods() == fdd.secondary_.methods()
    sub = test_set[test_set.run.isin(test_set.run.unique()[[0, 3]])]
    assert [x.to_dict() for x in fdd.diagnose(sub)] == [y.to_dict() for y in loaded.diagnose(sub)]
    with zipfile.ZipFile(path) as z:
        meta, arrays = json.loads(z.read("meta.json")), z.read("arrays.npz")

    def write(name, m):
        out = tmp_path / name
        with zipfile.ZipFile(out, "w") as z:
            z.writestr("meta.json", json.dumps(m))
            z.writestr("arrays.npz", arrays)
        return out

    secondary = meta["secondary"]
    no_model = {**meta, "secondary": {k: v for k, v in secondary.items() if k != "hybrid"}}
    with pytest.raises(QuadfddError, match="holds no hybrid part"):
        DoubleGranularityFDD.load(write("no_model.zip", no_model))
    bad_names = {**meta, "secondary": {**secondary, "hybrid": {**secondary["hybrid"], "state_names": ["psi"]}}}
    with pytest.raises(QuadfddError, match="A_hybrid has shape"):
        DoubleGranularityFDD.load(write("bad_names.zip", bad_names))


def test_a_bundle_without_the_option_loads_as_physics(train, tmp_path):
    physics = DoubleGranularityFDD(window=RunWindow(decimate=10)).fit(train)
    path = physics.save(tmp_path / "old.zip")
    with zipfile.ZipFile(path) as z:
        meta, arrays = json.loads(z.read("meta.json")), z.read("arrays.npz")
    del meta["options"]["variables"]["secondary"]  # options that leave it out: the part's default, physics
    old = tmp_path / "older.zip"
    with zipfile.ZipFile(old, "w") as z:
        z.writestr("meta.json", json.dumps(meta))
        z.writestr("arrays.npz", arrays)
    loaded = DoubleGranularityFDD.load(old)
    assert loaded.variables.secondary == "physics" and isinstance(loaded.secondary_, SecondaryVariables)


def test_unknown_secondary_refused(train):
    with pytest.raises(QuadfddError, match="secondary"):
        DoubleGranularityFDD(variables=StageVariables(secondary="model")).fit(train)
