"""Models of the quadrotor: nonlinearity measure, fuzzy method selection, linearizers."""
