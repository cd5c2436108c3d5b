"""`SecondaryVariables` and `FittedMotorModel` keep the estimator contract (STYLE.md, scikit-learn).

Parameters in ``__init__`` (stored only), learned state ending in ``_`` set by ``fit``, which takes
data and returns self; ``transform`` does not change the object; get/set_params; NotFittedError.
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from quadfdd.core import schema
from quadfdd.core.errors import NotFittedError, QuadfddError
from quadfdd.model.motor_fit import FittedMotorModel
from quadfdd.model.secondary import LEARNED, SecondaryVariables
from quadfdd.plant.experiment import make_dataset
from quadfdd.vehicle.params import HoverParams


@pytest.fixture(scope="module")
def train():
    return make_dataset(3, [], 0, samples=200, seed=5, log_rate=500.0)


def test_init_stores_its_arguments_only():
    sv = SecondaryVariables()
    assert sv.get_params() == {"params": None, "residuals": LEARNED, "causal": False}
    assert not [k for k in vars(sv) if k.endswith("_")]
    mm = FittedMotorModel(n_motors=3)
    assert mm.get_params() == {"n_motors": 3} and not hasattr(mm, "coef_")


def test_unfitted_use_is_a_not_fitted_error(train):
    with pytest.raises(NotFittedError, match="fit"):
        SecondaryVariables().transform(train)
    with pytest.raises(NotFittedError, match="fit"):
        SecondaryVariables().missing_reasons(train)
    with pytest.raises(NotFittedError, match="fit"):
        FittedMotorModel().predict(train)


def test_fit_returns_self_and_learns_state_ending_in_underscore(train):
    sv = SecondaryVariables(HoverParams())
    assert sv.fit(train) is sv
    assert isinstance(sv.motor_model_, FittedMotorModel) and sv.motor_model_.coef_.shape == (4, 3)
    assert sv.effectiveness_ is not None and sv.params_ == HoverParams()
    assert sv.params == HoverParams()  # the parameter is not replaced by what fit resolved


def test_transform_does_not_change_the_object(train):
    sv = SecondaryVariables(HoverParams()).fit(train)
    before = pickle.dumps(vars(sv))
    out = sv.transform(train.drop(columns=schema.commanded(4)))
    assert pickle.dumps(vars(sv)) == before
    assert not any(c.startswith("r_drive") for c in out.columns)
    assert "r_drive" in sv.missing_reasons(train.drop(columns=schema.commanded(4)))
    assert "r_drive" not in sv.missing_reasons(train)


def test_params_round_trip_and_take_effect_at_the_next_fit(train):
    sv = SecondaryVariables(HoverParams()).fit(train)
    assert sv.set_params(residuals=()) is sv and sv.get_params()["residuals"] == ()
    sv.fit(train)
    assert sv.motor_model_ is None and sv.effectiveness_ is None
    with pytest.raises(QuadfddError, match="unknown"):
        SecondaryVariables(residuals=("r_nope",)).fit(train)
    with pytest.raises(QuadfddError, match="unknown"):
        sv.set_params(nope=1)


def test_learning_nothing_leaves_the_physics_columns_as_they_are(train):
    full = SecondaryVariables(HoverParams()).fit(train).transform(train)
    physics = SecondaryVariables(HoverParams(), residuals=()).fit(train).transform(train)
    assert not any(c.startswith(("r_omega", "r_eff", "r_trim")) for c in physics.columns)
    for col in physics.columns:
        np.testing.assert_array_equal(physics[col].to_numpy(), full[col].to_numpy())


def test_restored_state_transforms_like_the_fitted_one(train):
    fitted = SecondaryVariables(HoverParams()).fit(train)
    meta, arrays = fitted.to_bundle()
    restored = SecondaryVariables.from_bundle(json.loads(json.dumps(meta)), arrays)  # meta as a file holds it
    assert restored.params_ == fitted.params_ and restored.residuals == fitted.residuals
    a, b = fitted.transform(train), restored.transform(train)
    assert list(a.columns) == list(b.columns)
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())


def test_kept_transforms_equal_a_fresh_computation(train):
    """transform keeps its last results (the Monte-Carlo methods share them): a kept result equals the
    computation itself, is a copy the caller may change, and changes with the data and the fitted state."""
    import dataclasses

    import quadfdd.model.secondary as sec

    sv = SecondaryVariables(HoverParams()).fit(train)
    first = sv.transform(train)
    fresh = sv._secondary(train, compute=True)[0]
    first.iloc[:, 0] = np.nan                       # the caller's copy, not the kept one
    again = SecondaryVariables(HoverParams()).fit(train).transform(train)   # another object fitted alike
    assert again.equals(fresh)
    shifted = train.copy()
    shifted[schema.voltages(4)[0]] += 0.5
    assert not sv.transform(shifted).equals(fresh)
    assert sv.transform(shifted).equals(sv._secondary(shifted, compute=True)[0])
    heavier = dataclasses.replace(HoverParams(), jr=2 * HoverParams().jr)
    assert not SecondaryVariables(heavier).fit(train).transform(train).equals(fresh)
    assert len(sec._TRANSFORMS) <= sec._TRANSFORMS_KEPT


def test_the_gyroscopic_torques_read_the_rates_the_training_data_have(train):
    """Simulated data carry both rate sets: the paper's torques read its Euler-angle rates. A flight log
    carries the body rates alone: the torques are then Euler's rigid-body equations in r, q, p, checked
    against −ω × Jω and −ω × H written out here. No Euler-angle rate is made up from a gyro."""
    sim = SecondaryVariables(HoverParams(), residuals=()).fit(train)
    assert sim.rates_ == schema.EULER_RATES
    params = HoverParams()
    jxx, jyy, jzz = params.airframe.inertia
    euler = train[schema.EULER_RATES].to_numpy()
    out = sim.transform(train)
    np.testing.assert_allclose(out["tau_b_roll"], (jyy - jzz) * euler[:, 0] * euler[:, 1], rtol=1e-12)

    log = train.drop(columns=schema.EULER_RATES)
    body = SecondaryVariables(params, residuals=()).fit(log)
    assert body.rates_ == schema.BODY_RATES
    got = body.transform(log)
    w = log[["p", "q", "r"]].to_numpy()                          # body x, y, z
    gyro = -np.cross(w, w * np.array([jxx, jyy, jzz]))
    np.testing.assert_allclose(got[["tau_b_roll", "tau_b_pitch"]].to_numpy(), gyro[:, :2], rtol=1e-10, atol=1e-18)
    omega = log[schema.rotor_speeds(4)].to_numpy()
    h = (np.asarray(params.airframe.spin) * params.jr * omega).sum(axis=1)
    rotor = -np.cross(w, np.c_[np.zeros_like(h), np.zeros_like(h), h])
    np.testing.assert_allclose(got[["tau_r_roll", "tau_r_pitch"]].to_numpy(), rotor[:, :2], rtol=1e-10, atol=1e-18)
    assert not np.allclose(got["tau_b_pitch"], out["tau_b_pitch"])   # the two rate sets differ

    # a model of the Euler-angle rates given body rates only: the torques absent, the columns named
    reasons = sim.missing_reasons(log)
    assert "psi_dot, theta_dot, phi_dot" in reasons["tau_b"] and "tau_b_roll" not in sim.transform(log)
    assert "r_eff" in SecondaryVariables(params).fit(train).missing_reasons(train.drop(columns=schema.BODY_RATES))


def test_a_model_saved_before_the_rates_were_told_apart_asks_to_be_refitted(train):
    meta, arrays = SecondaryVariables(HoverParams()).fit(train).to_bundle()
    assert meta["rates"] == schema.EULER_RATES
    old = {k: v for k, v in meta.items() if k != "rates"}
    with pytest.raises(QuadfddError, match="older quadfdd.*refit it on its training data"):
        SecondaryVariables.from_bundle(old, arrays)
    with pytest.raises(QuadfddError, match="neither"):
        SecondaryVariables.from_bundle({**meta, "rates": ["phi_dot", "theta_dot", "psi_dot"]}, arrays)
