"""`FittedMotorModel.fit` reuses its fit for the same training data, and only then."""

from __future__ import annotations

import numpy as np

from quadfdd.model import motor_fit
from quadfdd.model.motor_fit import FittedMotorModel
from quadfdd.plant.experiment import make_dataset


def test_the_same_training_data_reuse_the_fit_and_other_data_refit(monkeypatch):
    train = make_dataset(3, [], 0, samples=60, seed=21)
    calls = []
    real = FittedMotorModel._fit
    monkeypatch.setattr(FittedMotorModel, "_fit", lambda self, *a: calls.append(1) or real(self, *a))
    monkeypatch.setattr(motor_fit, "_FITS", {})
    first = FittedMotorModel(4).fit(train)
    again = FittedMotorModel(4).fit(train.copy().reset_index(drop=True))
    assert len(calls) == 1 and np.array_equal(first.coef_, again.coef_) and again.dt_ == first.dt_
    again.coef_[0, 0] = 0.5  # a fitted model's arrays are its own: the kept fit is not changed
    assert FittedMotorModel(4).fit(train).coef_[0, 0] == first.coef_[0, 0]
    other = FittedMotorModel(4).fit(train.assign(V1=train["V1"] * 1.01))
    assert len(calls) == 2 and not np.array_equal(other.coef_, first.coef_)
    reference = FittedMotorModel(4)
    reference._fit(train)  # the fit itself, without the cache
    np.testing.assert_array_equal(reference.coef_, first.coef_)
