"""Secondary variables from the fitted hybrid model: what the monitors of the paper's method watch.

`SecondaryVariables` computes every torque from the plant's own formulas with the vehicle constants;
`HybridSecondaryVariables` computes them from a `HybridModel` fitted on the healthy training runs: the
aerodynamic torques from its prior model, the body and rotor gyroscopic torques from the term models
that the nonlinearity measure and the selector chose (paper Table 3), the per-rotor momenta and the
learned residuals as `SecondaryVariables` (the hybrid model holds one). A term model that is constant
on the healthy data (a Taylor expansion of a product of rates at zero rates is identically zero) gives
no monitorable variable: it is left out, and `missing_reasons` says why.

The same fit / transform / missing_reasons / to_bundle / from_bundle as `SecondaryVariables`, so that
`DoubleGranularityFDD(secondary="hybrid")` uses it in its place.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import Instance, Interval, ParamsMixin
from quadfdd.core.persist import nest, unnest
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.sweep import Sweep
from quadfdd.model.hybrid.table3 import quick_sweep
from quadfdd.model.hybrid.term_fit import secondary_column
from quadfdd.vehicle.params import HoverParams


class HybridSecondaryVariables(ParamsMixin):
    """The secondary variables of the paper's hybrid model (see the module docstring).

    Parameters
    ----------
    params : HoverParams, optional
        Vehicle constants of the prior model; default Table 5.
    sweep : int or Sweep or None
        The nonlinearity measure's grid (`HybridModel`'s `sweep`); None: `quick_sweep`.

    Attributes
    ----------
    model_ : HybridModel
        The hybrid model fitted on the healthy training runs.
    constant_ : dict of str to str
        The secondary-variable columns whose term model is constant on the healthy data, with why.
    """

    _parameter_constraints = {"params": [None, Instance(HoverParams)],
                              "sweep": [None, Interval(1, None, whole=True), Instance(Sweep)]}
    _fitted_attribute = "model_"
    _fit_hint = "call fit(healthy) first (or load one with from_bundle)"

    def __init__(self, params: HoverParams | None = None, sweep=None):
        self.params = params
        self.sweep = sweep

    def fit(self, healthy: pd.DataFrame, y=None) -> HybridSecondaryVariables:
        """Fit the hybrid model (measure, select, fit every term) on healthy runs. Returns self."""
        self._validate_params()
        sweep = quick_sweep(self.params) if self.sweep is None else self.sweep
        # the lag terms give no secondary variable (no column of the paper's) and the free runs' residual
        # term none either: fitting them would be wasted
        self.model_ = HybridModel(params=self.params, sweep=sweep, lag_terms=False,
                                  residual_term=False).fit(healthy)
        values = self.model_.term_values(healthy)
        self.constant_ = {}
        for term in self.model_.terms_:
            col, v = secondary_column(term), values[term.name].to_numpy()
            if col is not None and np.ptp(v) <= 1e-12 * np.abs(v).max():
                method = self.model_.selection_[term.name]["method"]
                self.constant_[col] = (f"the {method} model of {term.formula} is constant on the healthy runs "
                                       "(nothing to monitor)")
        return self

    @property
    def params_(self) -> HoverParams:
        self._check_fitted()
        return self.model_.params_

    def methods(self) -> dict:
        """The method fitted to each term (``{"body_roll": "TSE", ...}``)."""
        self._check_fitted()
        return {name: sel["method"] for name, sel in self.model_.selection_.items()}

    def transform(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Secondary variables of every row of `frame`, same index: the torques of the hybrid model."""
        self._check_fitted()
        out = self.model_.secondary_variables(frame, source="model")
        return out.drop(columns=[c for c in self.constant_ if c in out.columns])

    def missing_reasons(self, frame: pd.DataFrame) -> dict:
        """Why each variable `transform` leaves out of `frame` is absent, by variable (or group) name."""
        self._check_fitted()
        reasons = self.model_.secondary_.missing_reasons(frame)
        reasons.pop("tau_r", None)  # the rotor term models need rates and voltages, not rotor speeds
        return {**reasons, **self.constant_}

    def to_bundle(self) -> tuple[dict, dict]:
        """(meta, arrays) of what `fit` learned (see `quadfdd.core.persist`): the hybrid model and its constant terms."""
        self._check_fitted()
        return nest({"constant": dict(self.constant_)}, {}, {"hybrid": self.model_.to_bundle()})

    @classmethod
    def from_bundle(cls, meta: dict, arrays: dict) -> HybridSecondaryVariables:
        """Rebuild from `to_bundle` output, checked as `fit` leaves it."""
        model = HybridModel.from_bundle(*unnest("hybrid", meta, arrays))
        constant = meta.get("constant")
        known = {secondary_column(t) for t in model.terms_} - {None}
        if not (isinstance(constant, dict) and set(constant) <= known and all(isinstance(v, str) for v in constant.values())):
            raise QuadfddError("its list of constant hybrid-model terms is damaged")
        self = cls(params=model.params_)
        self.model_, self.constant_ = model, dict(constant)
        return self
