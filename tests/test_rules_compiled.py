"""The rules' cores compiled by numba (`quadfdd.fdd.rules_compiled`) equal the plain loops of
`quadfdd.fdd.rules`, bit for bit, fed a whole flight, chunks of it or one sample at a time."""

from __future__ import annotations

import numpy as np
import pytest

from quadfdd.fdd import rules
from quadfdd.flight.scoring import episodes

compiled = pytest.importorskip("quadfdd.fdd.rules_compiled")  # numba is in the test extra


def _flight(seed=0, n=3000, dt=0.0045):
    rng = np.random.default_rng(seed)
    t = np.cumsum(dt * (1 + 0.2 * rng.uniform(-1, 1, n)))  # a jittered stream
    value = np.exp(rng.normal(-0.2, 0.7, n) + np.where(np.arange(n) > n // 2, 0.6, 0.0))
    return t, value


def _chunks(n, how, rng):
    if how == "whole":
        return [slice(0, n)]
    if how == "one":
        return [slice(i, i + 1) for i in range(n)]
    cuts = np.sort(rng.choice(np.arange(1, n), size=40, replace=False))
    return [slice(a, b) for a, b in zip(np.r_[0, cuts], np.r_[cuts, n])]


def _run(core, t, value, pieces):
    """Every core over the pieces, each carrying its state: (persistence outputs, mean, mean rule outputs)."""
    state, window, mstate = rules.persistence_state(), rules.TrailingWindow(8), rules.mean_state()
    out = {"code": [], "start": [], "peak": [], "mean": [], "mcode": [], "mpeak": []}
    for p in pieces:
        code, start, peak = core.persistence(t[p], value[p], 22, rules.sample_span(22, 0.0045), state)
        window.reserve(len(t[p]))
        mean = core.trailing_mean_in_time(t[p], value[p], 2.0, 350.0, window.times, window.values, window.state)
        mcode, mpeak = core.mean_episodes(mean, 1.4, mstate)
        for key, v in zip(out, (code, start, peak, mean, mcode, mpeak)):
            out[key].append(v)
    return {k: np.concatenate(v) for k, v in out.items()}, state, window.state, mstate


@pytest.mark.parametrize("how", ["whole", "chunks", "one"])
def test_the_compiled_cores_are_the_plain_loops(how):
    t, value = _flight()
    pieces = _chunks(len(t), how, np.random.default_rng(1))
    plain, *plain_states = _run(rules, t, value, pieces)
    fast, *fast_states = _run(compiled, t, value, pieces)
    assert (plain["code"] == rules.ALARM).any() and (plain["mcode"] == rules.ALARM).any()  # the rules spoke
    for key in plain:
        np.testing.assert_array_equal(fast[key], plain[key], err_msg=key)
    for a, b in zip(plain_states, fast_states):
        np.testing.assert_array_equal(a, b)
    whole, *_ = _run(rules, t, value, [slice(0, len(t))])
    for key in plain:  # and any chunking gives the whole flight's results
        np.testing.assert_array_equal(plain[key], whole[key], err_msg=key)


def test_the_cores_are_chosen_by_chunk_length_until_numba_is_loaded(monkeypatch):
    import sys

    monkeypatch.delitem(sys.modules, "numba", raising=False)
    assert episodes.cores(10) is rules
    assert episodes.cores(episodes.COMPILED_MIN_SAMPLES) is compiled
    monkeypatch.setitem(sys.modules, "numba", object())
    assert episodes.cores(1) is compiled


def _flight_rules(core, t, value, pieces):
    """`flight_rules` (persistence and two mean rules) over the pieces, carrying the states."""
    fast, window = rules.persistence_state(), episodes.TrailingWindows(2, 8)
    mstates = np.zeros((2, 2))
    spans, needs, limits = np.array([2.0, 0.5]), np.array([350.0, 80.0]), np.array([1.4, 1.1])
    out = []
    for p in pieces:
        n = len(t[p])
        window.reserve(n)
        means_in = np.column_stack([value[p], np.minimum(value[p], 2.0)])
        mean, code, peak = np.empty((n, 2)), np.empty((n, 2), dtype=np.int8), np.empty((n, 2))
        f = core.flight_rules(t[p], value[p], 22, rules.sample_span(22, 0.0045), fast, means_in, limits, spans, needs,
                              window.times, window.values, window.state, mstates, mean, code, peak)
        out.append(np.column_stack([*f, mean, code, peak]))
    return np.concatenate(out)


@pytest.mark.parametrize("how", ["whole", "chunks", "one"])
def test_the_compiled_flight_rules_are_the_plain_composition(how):
    t, value = _flight()
    pieces = _chunks(len(t), how, np.random.default_rng(2))
    plain = _flight_rules(rules, t, value, pieces)
    assert (plain[:, 0] == rules.ALARM).any() and (plain[:, 5:7] == rules.ALARM).any()
    np.testing.assert_array_equal(_flight_rules(compiled, t, value, pieces), plain)
    np.testing.assert_array_equal(_flight_rules(rules, t, value, [slice(0, len(t))]), plain)
