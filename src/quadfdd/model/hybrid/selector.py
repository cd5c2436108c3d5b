"""Mamdani fuzzy selection of a linearization method for a minor-effect term (paper Remark 3).

The paper maps a term's nonlinearity degree "and the characteristics of the methods" to one of
LLSF, TSE, TSFI, SSI with a Mamdani fuzzy system, but prints neither its rules nor its membership
functions. This module's rule base is this project's design; the numbers behind it are in
``docs/model-methods.md`` and ``benchmarks/selector_study.py``.

Inputs (each on the universe [0, 1]):

``nonlinearity``
    the degree from `quadfdd.model.hybrid.nonlinearity.nonlinearity_measure` (its ``.sup``).
``dynamic``
    1 when the term has memory with respect to its regressors (e.g. Jr·ΣΩ̇ with rotor speeds
    driven through the motor lag), 0 for a static function of them. A static fit of a dynamic
    term misses its phase: that is what SSI is for.
``analytic``
    1 when the term's closed form in measured variables is known and evaluable (the body
    gyroscopic torques are products of measured rates with known inertias), 0 when part of it
    must be learned from data. Only a known form can be Taylor-expanded.

Both are measured on data by `quadfdd.model.hybrid.characteristics` (`HybridModel.fit` does it on its
training data); this module only maps numbers to a method.

The degree alone cannot reproduce the paper's Table 3: a product of two zero-mean rates has
degree 1 (a pure DC and 2nd harmonic) whether it is the body term (TSE in the paper) or the rotor
term (TSFI in the paper), and the yaw rotor term Jr·ΣΩ̇ of a linear motor has degree 0 like any
linear term, yet a static fit explains little of it (numbers in the study).

Default membership functions (trapezoids ``(a, b, c, d)``: 0 below a, 1 on [b, c], 0 above d):

============  ========  ====================
variable      set       trapezoid
============  ========  ====================
nonlinearity  low       (0, 0, 0.1, 0.3)
nonlinearity  medium    (0.1, 0.3, 0.5, 0.7)
nonlinearity  high      (0.5, 0.7, 1, 1)
dynamic       no / yes  (0, 0, 0.25, 0.75) / (0.25, 0.75, 1, 1)
analytic      unknown / known  same as no / yes
============  ========  ====================

Default rules (AND = min; a variable left out of a rule is "any"):

1. dynamic is no AND analytic is known → TSE
2. dynamic is no AND analytic is unknown AND nonlinearity is low → LLSF
3. dynamic is no AND analytic is unknown AND nonlinearity is medium → TSFI
4. dynamic is no AND analytic is unknown AND nonlinearity is high → TSFI
5. dynamic is yes AND nonlinearity is low → SSI
6. dynamic is yes AND nonlinearity is medium → SSI

No rule covers a strongly nonlinear dynamic term on purpose: none of the four linear methods
suits it, and the selector raises rather than pretend (extend the rules or move the term into
the prior model).

Inference: each rule fires with the min of its antecedent memberships (times its weight);
implication clips the rule's output set (min); aggregation is the max over rules; the output
variable ``method`` lives on [0, 4] with one triangle per method (LLSF, TSE, TSFI, SSI centred at
0.5, 1.5, 2.5, 3.5, half-width 0.5). Defuzzification is the mean of maximum by default (for a
categorical output it picks the method of the strongest rule); ``"centroid"`` is offered for
comparison. The selected method is the one whose output set is largest at the defuzzified value.
No rule fires, two methods tie for the maximum (their mean of maximum would fall between them),
or the centroid lands on a method no firing rule recommends (the centroid of LLSF and TSFI is
TSE): `QuadfddError`, never a silent default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadfdd.core.errors import QuadfddError

METHODS = ("LLSF", "TSE", "TSFI", "SSI")

_NO = (0.0, 0.0, 0.25, 0.75)
_YES = (0.25, 0.75, 1.0, 1.0)

#: input variables: universe and trapezoidal membership functions (a, b, c, d)
DEFAULT_VARIABLES = {
    "nonlinearity": {"universe": (0.0, 1.0), "sets": {
        "low": (0.0, 0.0, 0.1, 0.3), "medium": (0.1, 0.3, 0.5, 0.7), "high": (0.5, 0.7, 1.0, 1.0)}},
    "dynamic": {"universe": (0.0, 1.0), "sets": {"no": _NO, "yes": _YES}},
    "analytic": {"universe": (0.0, 1.0), "sets": {"unknown": _NO, "known": _YES}},
}

#: output variable: one triangle (a, b, c) per method on [0, 4]
DEFAULT_OUTPUT = {"universe": (0.0, 4.0), "sets": {
    m: (float(i), i + 0.5, float(i + 1)) for i, m in enumerate(METHODS)}}

#: the rule base: antecedents (variable -> set), consequent method, optional weight
DEFAULT_RULES = (
    {"if": {"dynamic": "no", "analytic": "known"}, "then": "TSE"},
    {"if": {"dynamic": "no", "analytic": "unknown", "nonlinearity": "low"}, "then": "LLSF"},
    {"if": {"dynamic": "no", "analytic": "unknown", "nonlinearity": "medium"}, "then": "TSFI"},
    {"if": {"dynamic": "no", "analytic": "unknown", "nonlinearity": "high"}, "then": "TSFI"},
    {"if": {"dynamic": "yes", "nonlinearity": "low"}, "then": "SSI"},
    {"if": {"dynamic": "yes", "nonlinearity": "medium"}, "then": "SSI"},
)


@dataclass(frozen=True)
class Selection:
    """The outcome of one fuzzy selection.

    Attributes
    ----------
    method : str
        The chosen method, one of ``METHODS`` (or of the output sets given).
    value : float
        The defuzzified output on the output universe.
    inputs : dict of str to float
        The crisp inputs used.
    rule_strengths : ndarray of shape (n_rules,)
        Firing strength of every rule, in rule order.
    method_strengths : dict of str to float
        Aggregated (max) strength per output set.
    rules : tuple of dict
        The rule base used.
    """

    method: str
    value: float
    inputs: dict
    rule_strengths: np.ndarray
    method_strengths: dict
    rules: tuple

    def explain(self) -> str:
        """A few lines saying which rules fired and how strongly."""
        lines = [f"inputs: {self.inputs}", f"chosen: {self.method} (output {self.value:.3f})"]
        for k, (rule, w) in enumerate(zip(self.rules, self.rule_strengths), start=1):
            if w > 0:
                cond = " AND ".join(f"{v} is {s}" for v, s in rule["if"].items())
                lines.append(f"  rule {k}: {cond} -> {rule['then']}  fires {w:.3f}")
        return "\n".join(lines)


def trapezoid(x, a: float, b: float, c: float, d: float):
    """Trapezoidal membership: 0 below a, rising to 1 on [b, c], falling to 0 at d (shoulders allowed)."""
    x = np.asarray(x, dtype=float)
    up = np.ones_like(x) if b == a else np.clip((x - a) / (b - a), 0.0, 1.0)
    down = np.ones_like(x) if d == c else np.clip((d - x) / (d - c), 0.0, 1.0)
    inside = (x >= a) & (x <= d)
    return np.where(inside, np.minimum(up, down), 0.0)


def membership(x, params):
    """Membership of `x` in a set given as a triangle ``(a, b, c)`` or a trapezoid ``(a, b, c, d)``."""
    if len(params) == 3:
        a, b, c = params
        return trapezoid(x, a, b, b, c)
    if len(params) == 4:
        return trapezoid(x, *params)
    raise QuadfddError(f"a membership function needs 3 (triangle) or 4 (trapezoid) points, got {params!r}")


class MamdaniSelector:
    """Mamdani fuzzy inference from term characteristics to a linearization method.

    Parameters
    ----------
    variables : dict, optional
        Input variables: ``{name: {"universe": (lo, hi), "sets": {set: (a, b, c[, d])}}}``.
        Defaults to `DEFAULT_VARIABLES`.
    rules : sequence of dict, optional
        ``{"if": {variable: set, ...}, "then": method, "weight": w}`` (weight defaults to 1).
        Defaults to `DEFAULT_RULES`.
    output : dict, optional
        Output variable ``{"universe": (lo, hi), "sets": {method: (a, b, c[, d])}}``.
        Defaults to `DEFAULT_OUTPUT`.
    defuzzify : {"mom", "centroid"}
        Mean of maximum (default) or centroid of the aggregated output set.
    resolution : int
        Points on the output universe for defuzzification.
    """

    def __init__(self, variables=None, rules=None, output=None, defuzzify="mom", resolution=801):
        self.variables = variables
        self.rules = rules
        self.output = output
        self.defuzzify = defuzzify
        self.resolution = resolution

    def select(self, **inputs) -> Selection:
        """Choose a method for one term from its characteristics, e.g. ``select(nonlinearity=0.4, dynamic=0, analytic=1)``.

        Booleans are accepted for crisp characteristics (True = 1). Every variable used by a rule
        must be given.
        """
        variables, rules, output = self._parts()
        crisp = self._crisp(inputs, variables, rules)
        strengths = np.array([self._fire(rule, crisp, variables) for rule in rules])
        if not np.any(strengths > 0):
            raise QuadfddError(
                f"no rule of the fuzzy selector fires for {crisp}: none of the methods is "
                "recommended for such a term (a strongly nonlinear dynamic term has no linear "
                "model); extend the rule base or model the term in the prior model"
            )
        grid = np.linspace(*output["universe"], self.resolution)
        per_method = {m: 0.0 for m in output["sets"]}
        aggregated = np.zeros_like(grid)
        for rule, w in zip(rules, strengths):
            per_method[rule["then"]] = max(per_method[rule["then"]], float(w))
            aggregated = np.maximum(aggregated, np.minimum(w, membership(grid, output["sets"][rule["then"]])))
        best = max(per_method.values())
        tied = sorted(m for m, s in per_method.items() if math.isclose(s, best))
        if self.defuzzify == "mom" and len(tied) > 1:
            # the maximum of the aggregated set is disconnected: its mean would fall between them
            raise QuadfddError(
                f"the fuzzy selector cannot decide for {crisp}: rules for {tied} fire equally "
                f"({best:.3f}); move the input off the boundary of its sets or weight the rules"
            )
        value = self._defuzzify(grid, aggregated)
        degrees = {m: float(membership(value, p)) for m, p in output["sets"].items()}
        method = max(degrees, key=degrees.get)
        if degrees[method] <= 0 or per_method[method] <= 0:
            raise QuadfddError(
                f"the fuzzy selector cannot decide for {crisp}: the defuzzified output {value:.3f} "
                f"points at {'no method' if degrees[method] <= 0 else method}, which no firing rule "
                f"recommends (strengths {per_method}); use defuzzify='mom' or revise the rules"
            )
        return Selection(method, float(value), crisp, strengths, per_method, tuple(rules))

    # -- helpers --------------------------------------------------------------------------------

    def _parts(self):
        variables = DEFAULT_VARIABLES if self.variables is None else self.variables
        rules = DEFAULT_RULES if self.rules is None else self.rules
        output = DEFAULT_OUTPUT if self.output is None else self.output
        if self.defuzzify not in ("mom", "centroid"):
            raise QuadfddError(f"defuzzify must be 'mom' or 'centroid', got {self.defuzzify!r}")
        if not rules:
            raise QuadfddError("the rule base is empty; give at least one rule")
        for k, rule in enumerate(rules, start=1):
            if not isinstance(rule, dict):
                raise QuadfddError(f"rule {k} must be a dict {{'if': {{variable: set}}, 'then': method}}, got {rule!r}")
            if rule.get("then") not in output["sets"]:
                raise QuadfddError(f"rule {k} concludes {rule.get('then')!r}, not one of {list(output['sets'])}")
            for var, fset in rule.get("if", {}).items():
                if var not in variables:
                    raise QuadfddError(f"rule {k} uses unknown variable {var!r}; known: {list(variables)}")
                if fset not in variables[var]["sets"]:
                    raise QuadfddError(
                        f"rule {k} uses unknown set {fset!r} of {var!r}; known: {list(variables[var]['sets'])}")
            if rule.get("weight", 1.0) < 0:
                raise QuadfddError(f"rule {k} has a negative weight")
        return variables, rules, output

    @staticmethod
    def _crisp(inputs, variables, rules) -> dict:
        unknown = set(inputs) - set(variables)
        if unknown:
            raise QuadfddError(f"unknown selector input(s) {sorted(unknown)}; known: {list(variables)}")
        used = {v for rule in rules for v in rule.get("if", {})}
        missing = used - set(inputs)
        if missing:
            raise QuadfddError(f"the fuzzy selector needs input(s) {sorted(missing)}")
        crisp = {}
        for name, value in inputs.items():
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise QuadfddError(f"selector input {name} must be a number, got {value!r}") from None
            lo, hi = variables[name]["universe"]
            if not lo <= x <= hi:  # also refuses NaN
                raise QuadfddError(f"selector input {name} = {x!r} lies outside its universe [{lo}, {hi}]")
            crisp[name] = x
        return crisp

    @staticmethod
    def _fire(rule, crisp, variables) -> float:
        degrees = [float(membership(crisp[v], variables[v]["sets"][s])) for v, s in rule.get("if", {}).items()]
        return min(degrees, default=1.0) * float(rule.get("weight", 1.0))

    def _defuzzify(self, grid, aggregated) -> float:
        if self.defuzzify == "centroid":
            return float(np.sum(grid * aggregated) / np.sum(aggregated))
        return float(np.mean(grid[np.isclose(aggregated, aggregated.max())]))


def select_method(nonlinearity: float, *, dynamic: bool | float = False, analytic: bool | float = False) -> Selection:
    """Select a linearization method with the default rule base (see the module docstring)."""
    return MamdaniSelector().select(nonlinearity=nonlinearity, dynamic=dynamic, analytic=analytic)
