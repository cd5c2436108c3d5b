"""The per-vehicle effectiveness model: healthy estimate 1, the simulator's fault sizes recovered,
the effectiveness fine set naming the faulty component from rates and commands alone."""

import numpy as np
import pytest

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.fdd.namer import Namer
from quadfdd.fdd.run_window import RunWindow
from quadfdd.fdd.stages import StageVariables
from quadfdd.model.effectiveness import EffectivenessModel
from quadfdd.plant.experiment import make_dataset
from quadfdd.runs.pipeline import DoubleGranularityFDD
from quadfdd.vehicle.params import HoverParams

N = 1541


@pytest.fixture(scope="module")
def train():
    return make_dataset(15, [], 0, samples=N, seed=0, log_rate=500)


@pytest.fixture(scope="module")
def model(train):
    return EffectivenessModel(HoverParams().airframe).fit(train)


def _settled(est, frame, after=1000):
    return est[frame.groupby("run").cumcount().to_numpy() > after]


def test_healthy_effectiveness_is_one_within_its_uncertainty(model):
    data = make_dataset(4, [], 0, samples=N, seed=21, log_rate=500)
    est = _settled(model.estimate(data), data)
    for i in range(1, 5):
        # the per-sample std is the estimate's; its run-to-run scatter around 1 must be of that size
        err = est[f"e{i}"].to_numpy() - 1.0
        std = est[f"e_std{i}"].to_numpy()
        assert np.mean(np.abs(err) < 3 * std) > 0.9, (i, np.mean(np.abs(err)), np.mean(std))
        assert abs(err.mean()) < 0.03


def test_effectiveness_loss_of_30_percent_on_motor_2_is_found(model):
    """The simulator's own fault size: the drive delivers 0.7 of the commanded voltage to motor 2."""
    data = make_dataset(0, ["motor:2"], 3, samples=N, seed=22, severity=0.3, log_rate=500)
    est = _settled(model.estimate(data), data)
    assert abs(est["e2"].mean() - 0.7) < 0.05
    assert est["e2"].mean() < min(est[f"e{i}"].mean() for i in (1, 3, 4))


def test_rotor_damage_effectiveness_is_the_physical_torque_per_volt(model):
    """30 % blade loss: thrust per speed x0.7, but the unloaded motor spins faster; per volt
    e = 0.7 (emf + c_Q) / (emf + 0.7 c_Q) (steady state of the plant's motor equation)."""
    p = HoverParams()
    expected = 0.7 * (p.emf_damping + p.drag_coeff) / (p.emf_damping + 0.7 * p.drag_coeff)
    data = make_dataset(0, ["rotor:3"], 3, samples=N, seed=23, severity=0.3, log_rate=500)
    est = _settled(model.estimate(data), data)
    assert abs(est["e3"].mean() - expected) < 0.05


def test_model_signs_and_gains_follow_the_airframe(model):
    # geometry fixes the signs: every per-axis gain is positive; the stand is symmetric in roll and pitch
    assert all(model.gain_ > 0) and all(model.r2_ > 0.3)
    assert model.gain_[1] == pytest.approx(model.gain_[2], rel=0.1)
    # closed-loop data bias the gains (the loop's commands answer the disturbance) by a factor per axis;
    # a per-axis factor cancels from the effectiveness ratios (the motor tests above check those)
    p = HoverParams()
    plant = p.kf / p.airframe.inertia[0]
    assert 0.5 < model.gain_[2] / plant < 3.0


@pytest.mark.parametrize("fault", ["motor:1", "motor:3", "rotor:2", "rotor:4"])
def test_effectiveness_fine_set_names_the_faulty_component(train, fault):
    fdd = DoubleGranularityFDD(variables=StageVariables(fine="effectiveness"), window=RunWindow(decimate=10),
                               namer=Namer(contribution="paper", statistic_rule="isolating")).fit(train)
    comp = int(fault.split(":")[1])
    data = make_dataset(0, [fault], 3, samples=N, seed=24, log_rate=500)
    for d in fdd.diagnose(data.drop(columns=[c for c in data if c.startswith("Omega")])):
        assert d.detected and d.components == [comp], d.evidence


def test_effectiveness_model_round_trips_through_a_bundle(train, tmp_path):
    fdd = DoubleGranularityFDD(variables=StageVariables(fine="effectiveness"), window=RunWindow(decimate=10)).fit(train)
    fdd.save(tmp_path / "m.zip")
    back = DoubleGranularityFDD.load(tmp_path / "m.zip")
    data = make_dataset(0, ["motor:2"], 1, samples=N, seed=25, log_rate=500)
    a, b = fdd.features(data), back.features(data)
    np.testing.assert_allclose(a.filter(like="r_eff").to_numpy(), b.filter(like="r_eff").to_numpy(), atol=1e-12)


def test_the_effectiveness_model_reads_body_rates_and_says_so(train):
    """Euler-angle rates do not stand in for the body rates r, q, p: the error names them."""
    with pytest.raises(QuadfddError, match=r"needs the columns r, q, p \(r, q, p: the body rates"):
        EffectivenessModel(HoverParams().airframe).fit(train.drop(columns=schema.BODY_RATES))
