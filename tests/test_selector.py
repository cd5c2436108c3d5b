"""Checks of the Mamdani method selector: hand-computed inference, selection from measured characteristics, refusals."""

import numpy as np
import pytest
import scipy.signal

from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.characteristics import measure_dynamic
from quadfdd.model.hybrid.nonlinearity import nonlinearity_measure
from quadfdd.model.hybrid.selector import DEFAULT_RULES, MamdaniSelector, membership, select_method, trapezoid


def test_trapezoid_and_triangle_values():
    x = np.array([-1.0, 0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7, 2.0])
    np.testing.assert_allclose(trapezoid(x, 0.1, 0.3, 0.5, 0.7), [0, 0, 0, 0.5, 1, 1, 0.5, 0, 0])
    np.testing.assert_allclose(trapezoid(x, 0.0, 0.0, 0.1, 0.3), [0, 1, 1, 0.5, 0, 0, 0, 0, 0])  # left shoulder
    np.testing.assert_allclose(membership(x, (0.0, 0.5, 1.0)), [0, 0, 0.2, 0.4, 0.6, 1, 0.8, 0.6, 0])


def test_inference_matches_a_hand_computation():
    # nonlinearity 0.25, static, unknown form: low = (0.3 − 0.25)/0.2 = 0.25, medium = 0.75
    sel = select_method(0.25)
    np.testing.assert_allclose(sel.rule_strengths, [0.0, 0.25, 0.75, 0.0, 0.0, 0.0])
    assert sel.method_strengths == pytest.approx({"LLSF": 0.25, "TSE": 0.0, "TSFI": 0.75, "SSI": 0.0})
    assert sel.method == "TSFI"
    assert sel.value == pytest.approx(2.5, abs=1e-9)  # mean of maximum: centre of TSFI's triangle
    assert "rule 3" in sel.explain() and "rule 1:" not in sel.explain()


def _product_term():
    """A static product of two inputs oscillating together (the shape of a gyroscopic product)."""
    return lambda u, t: u * np.cos(0.3) * u


def _lag_term():
    """A first-order lag of its input: linear, with memory."""
    a = np.exp(-0.01 / 0.05)
    return lambda u, t: scipy.signal.lfilter([1 - a], [1, -a], u, axis=-1)


def _characteristics(system, rng):
    """Degree, and the measured `dynamic` flag, of a single-input term driven by noise."""
    degree = nonlinearity_measure(system, [0.2, 1.0], [1.0, 5.0], dt=0.01).sup
    u = rng.standard_normal(6000)
    return degree, measure_dynamic(system(u[None, :], None)[0], u[:, None]).dynamic


def test_selection_from_measured_characteristics_of_known_terms():
    rng = np.random.default_rng(3)
    product, lag = _characteristics(_product_term(), rng), _characteristics(_lag_term(), rng)
    # the measure: a product of zero-mean signals is all DC and 2nd harmonic; a lag is linear
    assert product == (pytest.approx(1.0, abs=1e-6), False)
    assert lag[0] <= 1e-6 and lag[1] is True
    # known form, static -> TSE (rule 1); unknown form, static, degree 1 -> TSFI (rule 4)
    assert select_method(product[0], dynamic=product[1], analytic=True).method == "TSE"
    assert select_method(product[0], dynamic=product[1], analytic=False).method == "TSFI"
    # dynamic, linear -> SSI (rule 5), whatever the form
    assert select_method(lag[0], dynamic=lag[1], analytic=False).method == "SSI"
    assert select_method(lag[0], dynamic=lag[1], analytic=True).method == "SSI"
    # a weakly nonlinear static term of unknown form
    assert select_method(0.05).method == "LLSF"


def test_no_rule_firing_raises_instead_of_defaulting():
    with pytest.raises(QuadfddError, match="no rule"):
        select_method(0.9, dynamic=True)
    partial = MamdaniSelector(rules=[{"if": {"nonlinearity": "low"}, "then": "LLSF"}])
    with pytest.raises(QuadfddError, match="no rule"):
        partial.select(nonlinearity=0.8)
    assert partial.select(nonlinearity=0.0).method == "LLSF"


def test_ties_between_methods_raise():
    with pytest.raises(QuadfddError, match="cannot decide"):
        select_method(0.2)  # low and medium both 0.5: LLSF and TSFI tie


def test_centroid_landing_on_an_unrecommended_method_raises():
    # LLSF fires 0.25 and TSFI 0.75: clipped areas 0.21875 and 0.46875, centroid 1.8636 -> TSE's set
    sel = MamdaniSelector(defuzzify="centroid")
    with pytest.raises(QuadfddError, match="no firing rule recommends"):
        sel.select(nonlinearity=0.25, dynamic=0.0, analytic=0.0)
    one = sel.select(nonlinearity=0.9, dynamic=0.0, analytic=0.0)
    assert one.method == "TSFI" and one.value == pytest.approx(2.5, abs=1e-3)


def test_rule_weights_break_a_tie():
    rules = [dict(r) for r in DEFAULT_RULES]
    rules[1]["weight"] = 0.9  # LLSF rule
    assert MamdaniSelector(rules=rules).select(nonlinearity=0.2, dynamic=0, analytic=0).method == "TSFI"


@pytest.mark.parametrize("inputs, message", [
    ({"nonlinearity": float("nan"), "dynamic": 0, "analytic": 0}, "outside its universe"),
    ({"nonlinearity": 1.5, "dynamic": 0, "analytic": 0}, "outside its universe"),
    ({"nonlinearity": "high", "dynamic": 0, "analytic": 0}, "must be a number"),
    ({"nonlinearity": 0.1, "dynamic": 0}, "needs input"),
    ({"nonlinearity": 0.1, "dynamic": 0, "analytic": 0, "colour": 1}, "unknown selector input"),
])
def test_bad_inputs_are_refused(inputs, message):
    with pytest.raises(QuadfddError, match=message):
        MamdaniSelector().select(**inputs)


@pytest.mark.parametrize("kwargs, message", [
    ({"rules": [{"if": {"nonlinearity": "huge"}, "then": "LLSF"}]}, "unknown set"),
    ({"rules": [{"if": {"speed": "low"}, "then": "LLSF"}]}, "unknown variable"),
    ({"rules": [{"if": {"nonlinearity": "low"}, "then": "PCA"}]}, "concludes"),
    ({"rules": []}, "empty"),
    ({"rules": ["LLSF if low"]}, "must be a dict"),
    ({"defuzzify": "bisector"}, "defuzzify"),
])
def test_bad_rule_bases_are_refused(kwargs, message):
    with pytest.raises(QuadfddError, match=message):
        MamdaniSelector(**kwargs).select(nonlinearity=0.1, dynamic=0, analytic=0)


def test_constructor_stores_arguments_without_validating():
    sel = MamdaniSelector(rules="garbage", defuzzify="nonsense")
    assert sel.rules == "garbage" and sel.defuzzify == "nonsense"
