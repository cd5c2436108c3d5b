"""Several vehicles of one link in `quadfdd live` (`--all-systems`, `--system` repeated, `--model SYS=FILE`):
each system id scored by its own scorer (and model) exactly as it is when it is alone on the link."""

from __future__ import annotations

import json

import pytest

import flight_sim as fs

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink.mavutil")
from cli_invoke import run  # noqa: E402
from mavlink_replay import write_vehicles_tlog  # noqa: E402
from quadfdd.logs.read import read_log  # noqa: E402
from quadfdd.mavlink import replay as mr  # noqa: E402

FAULT_AT = 9.0


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Two vehicles' flights (system 3 loses effectiveness at 9 s, system 7 stays healthy), each alone in
    a .tlog and both in one, and two models (the second without a false-alarm budget)."""
    d = tmp_path_factory.mktemp("vehicles")
    healthy = fs.write_hover_ulog(d / "healthy.ulg", 31, duration=40.0)
    logs = {3: read_log(fs.write_hover_ulog(d / "faulty.ulg", 32, duration=14.0, fault_at=FAULT_AT)),
            7: read_log(fs.write_hover_ulog(d / "other.ulg", 33, duration=12.0))}
    out = {"models": {}, "alone": {}, "alone_runs": {}}
    for name, extra in (("m", ()), ("plain", ("--false-alarm-rate", "none"))):
        out["models"][name] = d / f"{name}.zip"
        res = run("log", healthy, "--train", healthy, "--save", out["models"][name], *extra)
        assert res.exit_code == 0, res.output
    for system, log in logs.items():
        out["alone"][system] = d / f"alone{system}.tlog"
        mr.write_tlog(mr.flight_rounds(log), out["alone"][system], system=system)
    out["both"] = d / "both.tlog"
    write_vehicles_tlog({s: mr.flight_rounds(log) for s, log in logs.items()}, out["both"])
    return out


def live(*args) -> list[dict]:
    res = run("live", *args, "--json")
    assert res.exit_code == 0, res.output
    return [json.loads(line) for line in res.stdout.splitlines()]


def per_vehicle(objects) -> dict:
    """system -> (its events, its summary) of a session of several vehicles."""
    out = {}
    for o in objects:
        if o["kind"] == "link":
            continue
        events, summary = out.setdefault(o.pop("system"), ([], {}))
        (summary.update(o) if o["kind"] == "summary" else events.append(o))
    return out


def alone(fleet, system, model="m") -> tuple[list, dict]:
    """The events and summary of the vehicle alone on its link (computed once per model)."""
    if (system, model) not in fleet["alone_runs"]:
        objects = live(fleet["alone"][system], "--model", fleet["models"][model])
        fleet["alone_runs"][system, model] = objects[:-1], objects[-1]
    return fleet["alone_runs"][system, model]


def same(a, b) -> None:
    """The same events and verdict (the stream's own counts aside: the link carried the other vehicle). An
    explanation is computed in a worker thread and printed by the first update after it is ready: the
    events are compared whatever the update that printed them."""
    (events_a, sum_a), (events_b, sum_b) = a, b
    assert sorted(map(json.dumps, events_a)) == sorted(map(json.dumps, events_b))
    assert [e for e in events_a if e["kind"] != "verdict"] == [e for e in events_b if e["kind"] != "verdict"]
    for key in ("samples", "scored", "status", "components", "episodes", "first_alarm_s", "counts"):
        assert sum_a[key] == sum_b[key], key


def test_every_vehicle_of_the_link_is_scored_as_it_is_alone(fleet):
    objects = live(fleet["both"], "--model", fleet["models"]["m"], "--all-systems")
    link = objects[-1]
    assert link["kind"] == "link" and sorted(link["vehicles"]) == [3, 7] and link["other_systems"] == {}
    got = per_vehicle(objects)
    assert sorted(got) == [3, 7]
    for system in (3, 7):
        same(got[system], alone(fleet, system))
        st = got[system][1]["stream"]
        assert st["system"] == system and (st["lost"], st["duplicates"], st["out_of_order"]) == (0, 0, 0)
    assert got[3][1]["status"] == "fault" and got[3][1]["first_alarm_s"] >= FAULT_AT


def test_the_session_freezes_its_set_up_and_hands_it_back(fleet, monkeypatch):
    """The monitors of the vehicles heard are kept out of the garbage collector's full collections while the
    session runs (`freeze_setup`), and handed back to it when the session ends."""
    import gc

    import quadfdd.cli.live as cli_live

    frozen = []
    monkeypatch.setattr(cli_live, "freeze_setup", lambda: (gc.freeze(), frozen.append(gc.get_freeze_count())))
    live(fleet["both"], "--model", fleet["models"]["m"], "--all-systems", "--max-samples", "300")
    assert len(frozen) == 3 and min(frozen) > 0  # at the start and at each vehicle's first sample
    assert gc.get_freeze_count() == 0


def test_each_vehicle_has_its_own_model_and_the_others_the_default(fleet):
    objects = live(fleet["both"], "--model", f"7={fleet['models']['plain']}", "--model", fleet["models"]["m"],
                   "--system", "3")
    got = per_vehicle(objects)
    same(got[7], alone(fleet, 7, "plain"))
    same(got[3], alone(fleet, 3, "m"))


def test_one_system_of_several_is_scored_alone_and_the_other_ignored(fleet):
    objects = live(fleet["both"], "--model", fleet["models"]["m"], "--system", "7")
    events, summary = objects[:-1], objects[-1]
    same((events, summary), alone(fleet, 7))
    assert summary["stream"]["ignored"]["other_systems"]["3"] > 0


def test_a_vehicle_without_a_model_is_a_usage_error(fleet):
    res = run("live", fleet["both"], "--model", f"3={fleet['models']['m']}", "--all-systems")
    assert res.exit_code == 2 and "no model for system" in res.output
    res = run("live", fleet["both"], "--model", fleet["models"]["m"], "--model", fleet["models"]["plain"])
    assert res.exit_code == 2 and "one model without SYS=" in res.output


def test_a_system_the_link_does_not_carry_is_named_with_the_ones_it_does(fleet):
    res = run("live", fleet["both"], "--model", fleet["models"]["m"], "--system", "9")
    assert res.exit_code == 1
    assert "system 9 sent no packets; the link carried system(s) 3, 7 (--system one of them" in res.output
