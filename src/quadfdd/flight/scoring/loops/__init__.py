"""The causal scorer's per-sample arithmetic as plain loops over arrays, and those loops compiled by numba."""
