"""Table 3 of the paper as this project finds it: the hybrid model's term selection, for the reproduce
report, and the quick nonlinearity sweep it and the pipeline's hybrid secondary variables use."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import check_is_fitted
from quadfdd.model.hybrid.hybrid_model import HybridModel
from quadfdd.model.hybrid.sweep import Sweep
from quadfdd.plant.controller import LQRController
from quadfdd.vehicle.params import HoverParams


def quick_sweep(params: HoverParams | None = None, controller: LQRController | None = None) -> Sweep:
    """The 3 x 3 grid from 2 rad/s of `table3` and of the pipeline's hybrid secondary variables (the
    degrees are those of the 10 x 10 grid of ``quadfdd model``: products of rates 1.000, the yaw rotor
    term ~0), with a transient of at least 8 time constants of the loop's slowest pole on `params`
    (a stand with a restoring moment settles more slowly: the measured rig's loop at −2.1 /s)."""
    sweep = Sweep.grid(3, low_frequency=2.0)
    slowest = -float(np.max((controller or LQRController()).poles(params or HoverParams()).real))
    if slowest > 0 and 8.0 / slowest > sweep.transient_time:
        sweep = dataclasses.replace(sweep, transient_time=8.0 / slowest)
    return sweep


def table3(train_frame: pd.DataFrame, params: HoverParams | None = None, sweep=None) -> dict:
    """Table 3 of the paper as this project finds it, for the reproduce report (a few seconds).

    Parameters
    ----------
    train_frame : DataFrame
        Healthy training runs (at the control rate).
    params : HoverParams, optional
    sweep : int or Sweep, optional
        Default `quick_sweep`.

    Returns
    -------
    dict
        ``terms`` (rows of `HybridModel.to_table`), ``note``, ``A_hybrid`` and ``B_hybrid`` (lists),
        ``state_names``, ``sweep``.
    """
    sweep = quick_sweep(params) if sweep is None else sweep
    # the paper's Table 3 has the paper's terms: the lag terms (not in the paper) are `quadfdd model`'s
    return table3_of(HybridModel(params=params, sweep=sweep, lag_terms=False, residual_term=False).fit(train_frame))


def table3_of(model: HybridModel) -> dict:
    """`table3` of a fitted model (the one a pipeline with ``secondary="hybrid"`` fitted, say)."""
    check_is_fitted(model)
    if model.sweep is None:
        raise QuadfddError("Table 3 needs the nonlinearity measure: this model was loaded or fitted without a sweep")
    rows = model.to_table()
    agree = sum(r["agrees"] for r in rows if r["paper_method"])
    sw = Sweep.grid(model.sweep) if not isinstance(model.sweep, Sweep) else model.sweep
    note = (f"Nonlinearity measured on the closed loop around hover ({len(sw.amplitudes)} x {len(sw.frequencies)} "
            f"sinusoids on the attitude reference, {np.rad2deg(min(sw.amplitudes)):.2g}-"
            f"{np.rad2deg(max(sw.amplitudes)):.2g} deg, {min(sw.frequencies):.2g}-{max(sw.frequencies):.2g} rad/s); "
            f"whether each term is dynamic (held-out static vs ARX fit) and of known closed form (in the "
            f"measured columns, verified on the data) measured on the training runs; methods chosen by the "
            f"Mamdani selector from the three; the selector's choice agrees with the paper's for {agree} of "
            f"{sum(1 for r in rows if r['paper_method'])} terms (no rule fires for a strongly nonlinear dynamic "
            f"term: it is fitted with the fallback {model.fallback}). Term targets from the "
            f"{model.target_source_}; 'fit error' is the relative RMS error of the term model on the training runs "
            "(a TSE of a product of rates at zero rates is identically zero: error 1).")
    return {"terms": rows, "note": note, "A_hybrid": model.A_hybrid_.tolist(),
            "B_hybrid": model.B_hybrid_.tolist(), "state_names": model.state_names_,
            "sweep": {"amplitudes_rad": list(sw.amplitudes), "frequencies_rad_s": list(sw.frequencies)}}
