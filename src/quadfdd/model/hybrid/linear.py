"""The hybrid model in linear form, ``ẋ = A_hybrid x + B_hybrid u + c_hybrid`` at an operating point.

The prior model's (A, B) plus each term model's local linear form divided by its axis' inertia. The
SSI model of a dynamic term has no static gain (the yaw rotor term Jr·ΣΩ̇ is a derivative of the
voltages), so its state is appended to the hybrid state: ``A_hybrid`` is (6 + n_z) × (6 + n_z) with
the identified continuous-time (Ac, Bc) in the extra rows and its C / J in the term's row; its D / J
(the instantaneous voltage-to-torque gain) is added to that row of B. The first six rows and columns
are the paper's entries.
"""

from __future__ import annotations

import numpy as np

from quadfdd.core import schema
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
