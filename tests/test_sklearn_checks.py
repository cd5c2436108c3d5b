"""`PCAMonitor` passes scikit-learn's estimator checks (`sklearn.utils.estimator_checks.check_estimator`).

scikit-learn is not a dependency of the package (it is in the ``test`` extra): PCAMonitor does not
inherit from `BaseEstimator` but describes itself with ``__sklearn_tags__`` (imported when
scikit-learn asks), takes get/set_params from `quadfdd.core.estimator.ParamsMixin`, and raises
`quadfdd.core.errors.DataError` (a ValueError) / `DataTypeError` (a TypeError) for bad input.

Every check runs except, as an expected failure:

- ``check_estimators_unfitted``: it wants scikit-learn's own `NotFittedError` class; PCAMonitor
  raises `quadfdd.core.errors.NotFittedError` (a QuadfddError and an AttributeError), because deriving
  from scikit-learn's class would import scikit-learn with the package.

``check_array_api_input`` skips itself unless SCIPY_ARRAY_API is set (scikit-learn's own rule).
"""

from __future__ import annotations

import warnings

import pytest

sklearn = pytest.importorskip("sklearn")
estimator_checks = pytest.importorskip("sklearn.utils.estimator_checks")

from quadfdd.monitoring import PCAMonitor  # noqa: E402

EXPECTED_FAILED = {
    "check_estimators_unfitted": "raises quadfdd's NotFittedError (an AttributeError), not scikit-learn's class",
}


@pytest.mark.parametrize("monitor", [PCAMonitor(), PCAMonitor(n_components=1, t2_limit="empirical",
                                                             spe_limit="empirical")], ids=repr)
def test_check_estimator(monitor):
    import inspect

    if "expected_failed_checks" not in inspect.signature(estimator_checks.check_estimator).parameters:
        pytest.skip(f"scikit-learn {sklearn.__version__} has no expected_failed_checks (needs >= 1.6)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "does not inherit from BaseEstimator": on purpose, see above
        results = estimator_checks.check_estimator(monitor, expected_failed_checks=EXPECTED_FAILED, on_skip=None)
    ran = {r["check_name"]: r["status"] for r in results}
    assert ran["check_estimators_unfitted"] == "xfail"
    assert len([s for s in ran.values() if s == "passed"]) >= 40
