"""The external logs in ../shared/data (relative to the repository root), read once per test session."""

from __future__ import annotations

from functools import cache
from pathlib import Path

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
LOG_FOLDERS = ("px4", "rflymad", "ardupilot_cutprop")
#: shared logs of vehicles that are not multirotors (refused by name), and what their parameters say
NOT_MULTIROTORS = {"px4/sample_log_small.ulg": "VTOL (MAV_TYPE 22 (VTOL fixed-rotor))"}


def shared_log_names(multirotors: bool = True) -> list[str]:
    """Paths (relative to DATA) of every flight log there (of a multirotor, with `multirotors`); []
    when the folder is absent."""
    if not DATA.is_dir():
        return []
    return sorted(name for name in (str(p.relative_to(DATA)) for sub in LOG_FOLDERS for p in (DATA / sub).glob("*")
                                    if p.suffix.lower() in (".ulg", ".bin"))
                  if not (multirotors and name in NOT_MULTIROTORS))


@cache
def shared_log(name: str):
    """`read_log` of DATA / name with the defaults, cached (tests must not modify the result)."""
    from quadfdd.logs.read import read_log

    return read_log(DATA / name)
