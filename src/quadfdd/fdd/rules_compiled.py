"""The cores of `quadfdd.fdd.rules` compiled by numba (imported only when numba is installed).

The functions are the rules module's own (`persistence`, `trailing_mean_in_time`, `mean_episodes`, their composition `flight_rules`: plain
loops over float arrays with their state in a float array), compiled as they are: each is rebuilt over
the rules module's names with its helpers compiled too, so this module holds no second copy of a rule.
`tests/test_rules_compiled.py` holds them equal to the plain loops, bit for bit, in any chunking.
"""

from __future__ import annotations

import types

import numba

from quadfdd.fdd import rules


def _compiled(function, inline: bool = False, **helpers):
    """`function` of the rules module, compiled, its calls to `helpers` (names -> compiled) resolved; `inline`:
    compiled into each caller."""
    scope = {**vars(rules), **helpers}
    rebuilt = types.FunctionType(function.__code__, scope, function.__name__, function.__defaults__)
    rebuilt.__module__, rebuilt.__qualname__ = __name__, function.__qualname__
    if inline:
        return numba.njit(inline="always")(rebuilt)
    return numba.njit(cache=True, nogil=True)(rebuilt)


_lasted = _compiled(rules._lasted)
persistence = _compiled(rules.persistence, _lasted=_lasted)
trailing_mean_into = _compiled(rules.trailing_mean_into)
trailing_mean_in_time = _compiled(rules.trailing_mean_in_time, trailing_mean_into=trailing_mean_into)
mean_episodes_into = _compiled(rules.mean_episodes_into)
mean_episodes = _compiled(rules.mean_episodes, mean_episodes_into=mean_episodes_into)
window_peak = _compiled(rules.window_peak)
window_peak_state = _compiled(rules.window_peak_state)
flight_rules = _compiled(rules.flight_rules, persistence=persistence, trailing_mean_into=trailing_mean_into,
                         mean_episodes_into=mean_episodes_into)
#: `flight_rules` with its cores compiled into it and itself into its caller: the single-row path of the flight
#: scorer calls it for one sample, where a call's cost (some twenty arrays passed, each counted in and out) is
#: most of the work
flight_rules_inline = _compiled(rules.flight_rules, True, persistence=_compiled(rules.persistence, True,
                                                                               _lasted=_compiled(rules._lasted, True)),
                                trailing_mean_into=_compiled(rules.trailing_mean_into, True),
                                mean_episodes_into=_compiled(rules.mean_episodes_into, True))
