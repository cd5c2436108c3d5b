"""The loops of `quadfdd.flight.scoring.loops.sample_core` and the single-row call of
`quadfdd.flight.scoring.row.sample_row` compiled by numba (imported only when numba is installed).

Each function is the sample core's own, rebuilt over that module's names with its helpers compiled too
(as `quadfdd.fdd.rules_compiled` compiles the rules), so this module holds no second copy of the
arithmetic; ``cache=True`` keeps the machine code between processes.
"""

from __future__ import annotations

import hashlib
import sys
import types
from pathlib import Path

import numba

from quadfdd.fdd import rules, rules_compiled
from quadfdd.flight.scoring.loops import sample_core, sample_segment
from quadfdd.flight.scoring.row import sample_row

#: the sources the functions here are built from and the way they are compiled (this module), digested: part of
#: each one's cached name, so that numba's cache (which checks a function's own file only, while these call each
#: other across files) is used only while all of them are unchanged
_SOURCES = hashlib.sha1(b"".join(Path(f).read_bytes() for f in (
    *(m.__file__ for m in (sample_core, sample_segment, sample_row, rules, rules_compiled)), __file__))).hexdigest()[:12]


def _compiled(function, inline: bool = False, suffix: str = "", **helpers):
    """`function` of the sample core (or of `sample_row`), compiled over its module's names, its calls to
    `helpers` (names -> compiled) resolved; `inline`: compiled into each caller (a helper called per sample:
    no call, no reference counts of its arrays); `suffix` names a second build of a function (its own cache entry)."""
    scope = {**vars(sys.modules[function.__module__]), **helpers}
    rebuilt = types.FunctionType(function.__code__, scope, function.__name__, function.__defaults__)
    rebuilt.__module__, rebuilt.__qualname__ = __name__, f"{function.__qualname__}{suffix}_{_SOURCES}"
    if inline:
        return numba.njit(inline="always")(rebuilt)
    return numba.njit(cache=True, nogil=True)(rebuilt)


median_rows = _compiled(sample_segment.median_rows)
gate_rows = _compiled(sample_core.gate_rows, median_rows=median_rows)
effectiveness_rows = _compiled(sample_segment.effectiveness_rows, median_rows=median_rows)
stage_rows = _compiled(sample_segment.stage_rows)
segment_rows = _compiled(sample_segment.segment_rows, effectiveness_rows=effectiveness_rows, stage_rows=stage_rows)
plausibility_rows = _compiled(sample_core.plausibility_rows)
plausibility_reset = _compiled(sample_core.plausibility_reset)
scored_rules = _compiled(sample_core.scored_rules, flight_rules=rules_compiled.flight_rules)
slice_rows = _compiled(sample_core.slice_rows, segment_rows=segment_rows, plausibility_rows=plausibility_rows,
                       plausibility_reset=plausibility_reset, scored_rules=scored_rules)
# the single-row call over its own copy of the slice's loops, the rules compiled into them: for one sample the
# calls between the rules' cores (tens of arrays passed, each counted in and out) were most of their cost
_views = {name: _compiled(getattr(sample_row, name), True) for name in ("_f1", "_f2", "_i1", "_i2")}
_scored_rules_row = _compiled(sample_core.scored_rules, flight_rules=rules_compiled.flight_rules_inline,
                              suffix="_row")
_slice_row = _compiled(sample_core.slice_rows, segment_rows=segment_rows, plausibility_rows=plausibility_rows,
                       plausibility_reset=plausibility_reset, scored_rules=_scored_rules_row, suffix="_row")
score_row = _compiled(sample_row.score_row, gate_rows=gate_rows, slice_rows=_slice_row, **_views)
