"""Products summed in a fixed order: the numpy path's arithmetic made that of a plain loop, bit for bit.

BLAS (behind ``@``) and ``einsum`` block their sums and may fuse a multiply with an add, so their last digits
depend on the library and the machine. The flight scorer's compiled core (`quadfdd.flight.scoring.loops`) sums
one sample's terms in a loop, one addition at a time; its numpy reference uses these instead, so that the two
give the same numbers exactly and the choice between them is one of speed alone.
"""

from __future__ import annotations

import numpy as np


def in_order_product(a, b) -> np.ndarray:
    """``a @ b`` for `a` (n, m) and `b` (m, p), each output ``Σ_j a[i, j] b[j, k]`` summed over j = 0, 1, ...
    in order from 0.0, one rounding a product and one a sum (a numpy call per j, vectorised over i and k)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    out = np.zeros((a.shape[0], b.shape[1]))
    for j in range(a.shape[1]):
        out += a[:, j:j + 1] * b[j]
    return out
