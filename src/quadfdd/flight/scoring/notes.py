"""The notes of a flight's score in a fixed order: what the data are, how the model was trained, how the
false-alarm budget was calibrated, which stages score.

The notes are sentences from several places (the log reader, the training flights' preparation, the
calibrator, the stages); `note_group` puts each under one heading by how it starts, reader notes and
anything not recognised under ``data``.
"""

from __future__ import annotations

import re

#: the headings, in the order a person reads them
NOTE_GROUPS = ("data", "training", "calibration", "stages")
_STARTS = {
    "training": (r"training log ", r"take-off: ", r"landing: ", r"trained on "),
    "calibration": (r"false-alarm budget", r"the budget", r"each held-out block"),
    "stages": (r"\w+ stage (absent|uses)\b", r"the \w+ stage "),
}


def note_group(note: str) -> str:
    """The heading of one note: ``data``, ``training``, ``calibration`` or ``stages``."""
    for group, starts in _STARTS.items():
        if any(re.match(s, note) for s in starts):
            return group
    return "data"


def grouped(notes) -> list[tuple[str, list[str]]]:
    """(heading, notes) in `NOTE_GROUPS` order, each note once and in its given order, empty headings left out."""
    out: dict[str, list[str]] = {g: [] for g in NOTE_GROUPS}
    for note in dict.fromkeys(notes):
        out[note_group(note)].append(note)
    return [(g, ns) for g, ns in out.items() if ns]
