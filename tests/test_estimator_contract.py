"""The one estimator contract: every estimator of the package is a `ParamsMixin` that declares its
parameters' constraints, and refuses use before `fit` through the one fitted check."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import quadfdd
from quadfdd.core.errors import NotFittedError
from quadfdd.core.estimator import ParamsMixin, check_is_fitted


def _estimators() -> list[type]:
    for info in pkgutil.walk_packages(quadfdd.__path__, "quadfdd."):
        if ".cli" not in info.name and not info.name.endswith("__main__"):
            importlib.import_module(info.name)
    out, todo = [], list(ParamsMixin.__subclasses__())
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        if not inspect.isabstract(cls) and cls.__module__.startswith("quadfdd") and cls.__init__ is not object.__init__:
            out.append(cls)
    return sorted(set(out), key=lambda c: c.__qualname__)


ESTIMATORS = _estimators()


def test_the_estimators_are_found():
    names = {c.__name__ for c in ESTIMATORS}
    assert {"PCAMonitor", "DoubleGranularityFDD", "FlightFDD", "EffectivenessModel", "FittedMotorModel",
            "HybridModel", "HybridSecondaryVariables", "SecondaryVariables", "TrajectoryCentering",
            "LLSF", "TSE", "TSFI", "SSI"} <= names


@pytest.mark.parametrize("cls", ESTIMATORS, ids=lambda c: c.__name__)
def test_every_estimator_declares_constraints_for_its_parameters(cls):
    declared = set(cls._parameter_constraints)
    assert declared, f"{cls.__name__} declares no _parameter_constraints"
    # a parameter left out is one the class cannot describe in the forms (a callable, an array)
    unchecked = set(cls._param_names()) - declared
    assert unchecked <= {"function", "jacobian", "operating_point", "step", "ranges", "random_state"}, unchecked
    assert declared <= set(cls._param_names()), declared - set(cls._param_names())


@pytest.mark.parametrize("cls", [c for c in ESTIMATORS if c._fitted_attribute and c.__name__ != "EffectivenessModel"],
                         ids=lambda c: c.__name__)
def test_an_unfitted_estimator_says_what_to_do_first(cls):
    obj = cls()
    with pytest.raises(NotFittedError, match=rf"^{cls.__name__} is not fitted: (call|load) "):
        check_is_fitted(obj)


def test_the_parts_without_a_fit_are_the_pipelines_configuration():
    # a part (stage variables, alarm rule ...) holds parameters and rules, no learned state
    assert {c.__name__ for c in ESTIMATORS if not c._fitted_attribute} == {
        "AlarmRule", "Calibrator", "Namer", "RunWindow", "StageVariables"}


def test_the_linearizers_keep_the_one_contract():
    from quadfdd.model.hybrid.linearizers import LINEARIZERS

    for cls in LINEARIZERS.values():
        assert issubclass(cls, ParamsMixin)
        obj = cls()
        assert obj.get_params(deep=False) == {n: getattr(obj, n) for n in cls._param_names()}
        assert set(cls._saved_params) <= set(cls._param_names())
