"""Models of the quadrotor: nonlinearity measure, fuzzy method selection, linearizers."""

from quadfdd.model.linearizers import LINEARIZERS, LLSF, SSI, TSE, TSFI, linearizer_from_bundle
from quadfdd.model.nonlinearity import NonlinearityResult, nonlinearity_measure
from quadfdd.model.selector import MamdaniSelector, Selection, select_method

__all__ = ["LINEARIZERS", "LLSF", "MamdaniSelector", "NonlinearityResult", "SSI", "Selection", "TSE",
           "TSFI", "linearizer_from_bundle", "nonlinearity_measure", "select_method"]
