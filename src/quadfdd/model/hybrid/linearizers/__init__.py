"""The four linearization methods of the hybrid model, with one interface.

``fit(inputs, target) -> self``, ``predict(inputs) -> ndarray``, fitted attributes ending in ``_``,
``to_bundle() -> (meta, arrays)`` and ``cls.from_bundle(meta, arrays)`` for persistence. Static
methods (LLSF, TSE, TSFI) also give ``local_linear(x0) -> (coef, intercept)``, the entries they
contribute to A_hybrid / B_hybrid; SSI gives its state-space matrices.
"""

from quadfdd.core.errors import QuadfddError
from quadfdd.model.hybrid.linearizers.base import Linearizer, StaticLinearizer, numerical_jacobian
from quadfdd.model.hybrid.linearizers.fuzzy import TSFI
from quadfdd.model.hybrid.linearizers.static import LLSF, TSE
from quadfdd.model.hybrid.linearizers.subspace import SSI

#: method name -> class, in the paper's order
LINEARIZERS = {"LLSF": LLSF, "TSE": TSE, "TSFI": TSFI, "SSI": SSI}


def linearizer_from_bundle(meta: dict, arrays: dict) -> Linearizer:
    """Rebuild any fitted linearizer from its `to_bundle` output (dispatches on ``meta["method"]``)."""
    method = meta.get("method")
    if method not in LINEARIZERS:
        raise QuadfddError(f"unknown linearization method {method!r}; known: {list(LINEARIZERS)}")
    return LINEARIZERS[method].from_bundle(meta, arrays)


__all__ = ["LINEARIZERS", "LLSF", "Linearizer", "SSI", "StaticLinearizer", "TSE", "TSFI",
           "linearizer_from_bundle", "numerical_jacobian"]
