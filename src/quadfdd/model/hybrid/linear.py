"""The hybrid model in linear form, ``ẋ = A_hybrid x + B_hybrid u + c_hybrid`` at an operating point.

The prior model's (A, B) plus each term model's local linear form divided by its axis' inertia. The
SSI model of a dynamic term has no static gain (the yaw rotor term Jr·ΣΩ̇ is a derivative of the
voltages), so its state is appended to the hybrid state: ``A_hybrid`` is (6 + n_z) × (6 + n_z) with
the identified continuous-time (Ac, Bc) in the extra rows and its C / J in the term's row; its D / J
(the instantaneous voltage-to-torque gain) is added to that row of B. The first six rows and columns
are the paper's entries. `check_loaded` refuses a loaded model whose parts (these shapes among them)
do not fit together.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.linearizers import SSI
from quadfdd.model.hybrid.term_fit import channel_inertia
from quadfdd.model.hybrid.terms import ACCEL_ROW
from quadfdd.plant.prior import prior_model, prior_offset


def assemble(params, terms, linearizers: dict, operating_point: dict):
    """(A_hybrid, B_hybrid, c_hybrid, state names) of fitted term `linearizers` at `operating_point`
    (``{"rates": [...], "volts": [...]}``)."""
    m = params.n_motors
    a6, b6, _ = prior_model(params)
    inertia = channel_inertia(params)
    x0 = {**dict(zip(schema.EULER_RATES, operating_point["rates"])), **dict(zip(schema.voltages(m), operating_point["volts"]))}
    blocks, names = [], list(schema.ANGLES + schema.EULER_RATES)
    c6 = prior_offset(params).copy()
    for term in terms:
        lin = linearizers[term.name]
        row, j = ACCEL_ROW[term.channel], inertia[term.channel]
        if isinstance(lin, SSI):
            ac, bc = lin.to_continuous()
            blocks.append((row, j, lin, ac, bc))
            names += [f"{term.name}_z{k + 1}" for k in range(lin.order_)]
            continue
        coef, intercept = lin.local_linear(np.array([x0[r] for r in term.regressors]))
        for (mat, r, c), value in zip(term.entries(m), coef[0]):
            (a6 if mat == "A" else b6)[r, c] += value / j
        c6[row] += intercept[0] / j
    n = len(names)
    a, b, c = np.zeros((n, n)), np.zeros((n, m)), np.zeros(n)
    a[:6, :6], b[:6], c[:6] = a6, b6, c6
    pos = 6
    for row, j, lin, ac, bc in blocks:
        k = lin.order_
        a[pos:pos + k, pos:pos + k], b[pos:pos + k] = ac, bc
        c[pos:pos + k] = -bc @ lin.input_mean_
        a[row, pos:pos + k] += lin.C_[0] / j
        b[row] += lin.D_[0] / j
        c[row] += (lin.target_mean_[0] - lin.D_[0] @ lin.input_mean_) / j
        pos += k
    return a, b, c, names


def check_loaded(model) -> None:
    """Refuse the loaded parts of a `HybridModel` that its `fit` could not have produced together."""
    names = [t.name for t in model.terms_]
    n, m = len(model.state_names_), model.params_.n_motors
    problems = []
    if sorted(model.selection_) != sorted(names) or sorted(model.fit_error_) != sorted(names):
        problems.append(f"its selection and fit errors do not name the terms {names}")
    if not (np.isfinite(model.dt_) and model.dt_ > 0):
        problems.append(f"its sampling period is {model.dt_!r}")
    shapes = {"A_hybrid": (model.A_hybrid_, (n, n)), "B_hybrid": (model.B_hybrid_, (n, m)),
              "c_hybrid": (model.c_hybrid_, (n,))}
    for key, (a, shape) in shapes.items():
        a = np.asarray(a)
        if a.shape != shape or not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
            problems.append(f"{key} has shape {a.shape} or non-finite values, expected {shape} finite numbers")
    op = model.operating_point_
    volts = op.get("volts") if isinstance(op, dict) else None
    if volts is None or np.shape(volts) != (m,) or not np.all(np.isfinite(np.asarray(volts, dtype=float))):
        problems.append("its operating point has no finite voltage per motor")
    if model.target_source_ not in ("true state", "measurements"):
        problems.append(f"its target source is {model.target_source_!r}")
    if problems:
        raise QuadfddError(f"the hybrid model is damaged ({'; '.join(problems)}); fit it again")
