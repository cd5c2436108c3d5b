"""`quadfdd replay` and the live link end to end: a flight log sent as MAVLink and assembled back,
the pacing, STATUSTEXT to the ground station (`live --notify`), a recorded .tlog as the stream, a lossy
jittered stream still scored, and replay -> live through real UDP sockets on 127.0.0.1 (assertions
that hold whatever share of the datagrams the loaded machine delivers in time)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import flight_sim as fs
from quadfdd.core.errors import QuadfddError

pytest.importorskip("pyulog")
mavutil = pytest.importorskip("pymavlink.mavutil")
from click.testing import CliRunner  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as ml  # noqa: E402

from live_replay import finish, live_over_udp, replay_into_live, start_live  # noqa: E402
from mavlink_replay import ReplayConnection, replay  # noqa: E402
from quadfdd.cli import main  # noqa: E402
from quadfdd.logs.read import read_log  # noqa: E402
from quadfdd.mavlink import replay as mr  # noqa: E402
from quadfdd.mavlink.notify import MAV_SEVERITY, Notifier, statustext  # noqa: E402
from quadfdd.mavlink.stream import mavlink_samples  # noqa: E402

FAULT_AT = 12.0


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    return {"healthy": fs.write_hover_ulog(d / "healthy.ulg", 31, duration=40.0),
            "faulty": fs.write_hover_ulog(d / "faulty.ulg", 32, duration=20.0, fault_at=FAULT_AT)}


@pytest.fixture(scope="module")
def model_path(logs, tmp_path_factory):
    path = tmp_path_factory.mktemp("replay_model") / "m.zip"
    out = CliRunner().invoke(main, ["log", str(logs["healthy"]), "--train", str(logs["healthy"]), "--save", str(path)])
    assert out.exit_code == 0, out.output
    return path


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


# ----------------------------------------------------------------- the log, sent and assembled back
def test_replayed_log_assembles_back_into_its_rows(logs, monkeypatch):
    log = read_log(logs["faulty"])
    frame = log.frame
    replay(monkeypatch, [m for _, msgs in mr.flight_rounds(log) for m in msgs])
    samples = list(mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2, needs_setpoint=True))
    assert len(samples) == len(frame)
    got = {c: np.array([s[c] for s in samples]) for c in samples[0]}
    # what the wire rounds: time to 1 ms, PWM to 1 us of 1000 (times the battery), the battery to 1 mV,
    # angles and rates to float32
    np.testing.assert_allclose(got["t"], frame["t"], atol=0.5e-3 + 1e-9)
    bat = frame["battery_v"].to_numpy()
    np.testing.assert_allclose(got["battery_v"], bat, atol=0.5e-3 + 1e-9)
    for i in range(1, 5):
        np.testing.assert_allclose(got[f"V{i}"], frame[f"V{i}"], atol=0.5e-3 * bat.max() + 0.5e-3 + 1e-9)
    for c in ["psi", "theta", "phi", "r", "q", "p", "psi_ref", "theta_ref", "phi_ref"]:
        np.testing.assert_allclose(got[c], frame[c], rtol=1e-6, atol=1e-6)
    assert list(got["armed"]) == list(frame["armed"])


def test_a_written_tlog_is_the_same_stream(logs, tmp_path, monkeypatch):
    log = read_log(logs["faulty"])
    path = tmp_path / "s.tlog"
    done = mr.write_tlog(mr.flight_rounds(log), path)
    from_file = list(mavlink_samples(str(path), timeout=0.2))
    assert read_log(path).meta["format"] == "tlog"  # and the offline reader reads it as a tlog
    replay(monkeypatch, [m for _, msgs in mr.flight_rounds(log) for m in msgs])
    from_link = list(mavlink_samples("udpin:127.0.0.1:14550", timeout=0.2))
    assert done["rounds"] == len(log.frame) == len(from_file) and from_file == from_link


def test_pacing_follows_the_log_time():
    """Each round is sent at start + (t - t0) / speed on the sender's clock; speed 0 never waits."""
    class Clock:
        now = 100.0

        def __call__(self):
            return self.now

        def sleep(self, s):
            self.now += s

    class Conn:
        def __init__(self, clock):
            self.clock, self.sent = clock, []
            self.mav = ml.MAVLink(self, srcSystem=1, srcComponent=1)

        def write(self, buf):
            self.sent.append(self.clock())

        def recv_match(self, **kw):
            return None

    times = [0.0, 0.1, 0.25, 0.25, 1.0]
    rounds = [(t, [ml.MAVLink_attitude_message(int(t * 1000), 0, 0, 0, 0, 0, 0)]) for t in times]
    for speed, want in ((2.0, [100 + t / 2 for t in times]), (0.0, [100.0] * 5)):
        clock = Clock()
        conn = Conn(clock)
        done = mr.send_flight(rounds, conn, speed=speed, clock=clock, sleep=clock.sleep, on_message=print)
        np.testing.assert_allclose(conn.sent, want, atol=1e-9)
        assert done["rounds"] == done["messages"] == 5 and done["log_s"] == 1.0
    with pytest.raises(QuadfddError, match="speed must be"):
        mr.send_flight(rounds, Conn(Clock()), speed=-1)


# ------------------------------------------------------------------------------- the commands
@pytest.mark.slow  # long end to end: run by CI (python -m pytest -m slow)
def test_replay_to_a_tlog_then_live_on_it(logs, model_path, tmp_path):
    events = replay_into_live(logs["faulty"], model_path, tmp_path)
    summary = events[-1]
    assert summary["kind"] == "summary" and summary["samples"] == len(read_log(logs["faulty"]).frame)
    st = summary["stream"]
    assert (st["lost"], st["duplicates"], st["out_of_order"], st["undecodable"]) == (0, 0, 0, 0)
    assert st["rate_hz"] == pytest.approx(50.0) and st["system"] == 1
    assert any(e["kind"] == "verdict" and e["t"] >= FAULT_AT for e in events), events
    out = run("replay", logs["faulty"], logs["faulty"])
    assert out.exit_code == 2 and "Error:" in out.output  # never over its input (nor a .ulg as the target)
    out = run("live", logs["faulty"], "--model", model_path)
    assert out.exit_code == 1 and "not a MAVLink telemetry log (.tlog)" in out.output
    out = run("live", tmp_path / "faulty.ulg.replay.tlog", "--model", model_path, "--notify")
    assert out.exit_code == 2 and "--notify needs a link" in out.output


def test_a_stream_far_from_the_models_rate_is_refused_once(logs, model_path, tmp_path):
    log = read_log(logs["faulty"], rate_hz=10.0)  # the same flight at 10 Hz; the model is of 50 Hz
    path = tmp_path / "slow.tlog"
    mr.write_tlog(mr.flight_rounds(log), path)
    out = run("live", path, "--model", model_path, "--json")
    assert out.exit_code == 1
    lines = out.stderr.strip().splitlines()
    assert lines[-1].startswith("Error: the stream sends ATTITUDE at 10 Hz") and "fitted at 50 Hz" in lines[-1]
    assert sum(line.startswith("Error") for line in lines) == 1
    summary = json.loads(out.stdout.splitlines()[-1])  # the summary of what was scored comes first
    assert summary["kind"] == "summary" and summary["stream"]["rate_hz"] == pytest.approx(10.0)


def jittered_lossy_stream(seed=5):
    """The faulty flight with each interval ±20 % of 20 ms, 5 % of the packets dropped and a burst of
    100 packets received three times; (packets, what was done)."""
    rng = np.random.default_rng(seed)
    frame = fs.hover_frame(33, duration=20.0, fault_at=FAULT_AT)
    frame["t"] = 1.0 + np.concatenate([[0.0], np.cumsum(0.02 * rng.uniform(0.8, 1.2, len(frame) - 1))])
    sender = ml.MAVLink(None, srcSystem=1, srcComponent=1)
    sent = [(k, m.get_type(), mr.pack(m, sender)) for k, (_, msgs) in enumerate(mr.frame_rounds(frame, 4)) for m in msgs]
    data = [d for _, _, d in sent]
    keep = rng.random(len(data)) >= 0.05
    keep[0] = keep[-1] = True  # a lost last packet could not be counted (nothing follows it)
    kept = [d for d, k in zip(data, keep) if k]
    out = kept[:3100] + kept[3000:3100] * 2 + kept[3100:]  # the last 100 packets received twice more
    # a round whose attitude, motor outputs, battery or setpoint was lost is a sample not measured
    measured = {"ATTITUDE", "SERVO_OUTPUT_RAW", "SYS_STATUS", "ATTITUDE_TARGET"}
    incomplete = {k for (k, kind, _), kk in zip(sent, keep) if kind in measured and not kk}
    return out, {"sent": len(data), "dropped": int((~keep).sum()), "duplicated": 200, "incomplete": incomplete,
                 "rounds": sent[-1][0] + 1}


def test_a_jittered_lossy_stream_is_still_scored(model_path, monkeypatch):
    packets, done = jittered_lossy_stream()
    replay(monkeypatch, packets)
    out = run("live", "udpin:127.0.0.1:14550", "--model", model_path, "--timeout", "0.2", "--json")
    assert out.exit_code == 0, out.output
    events = [json.loads(line) for line in out.stdout.splitlines()]
    st = events[-1]["stream"]
    assert st["lost"] == done["dropped"] and st["duplicates"] == done["duplicated"]
    assert st["packets"] == done["sent"] - done["dropped"]
    assert st["rate_hz"] == pytest.approx(50.0, rel=0.05)  # the median interval, not the mean
    # every sample after the take-off settling that holds a lost value is repaired (bridged or stale), not scored
    counts = events[-1]["counts"]
    incomplete = sum(k >= counts["settling"] for k in done["incomplete"])
    assert abs(counts["repaired"] - incomplete) <= 0.02 * done["rounds"], (counts, incomplete)
    assert events[-1]["scored"] > 0.95 * (done["rounds"] - counts["settling"] - incomplete)
    assert any(e["kind"] == "verdict" and e["t"] >= 1.0 + FAULT_AT * 0.8 for e in events), events


# ------------------------------------------------------------------------- the ground station
def test_statustext_texts_and_severities():
    assert statustext({"kind": "alarm", "t": 1.0, "stage": "detection", "ratio": 3.21}) == \
        ("WARNING", "FDD: detection alarm (3.2x limit)")
    assert statustext({"kind": "clear", "t": 1.0, "stage": "coarse"}) == ("INFO", "FDD: coarse clear")
    fault = {"kind": "verdict", "t": 2.0, "stage": "fine", "message": "fault in channel(s) roll; motor fault; "
             "components: motor 1", "channels": ["roll"], "component_names": ["motor 1"], "effectiveness": 0.62}
    assert statustext(fault) == ("CRITICAL", "FDD: motor 1 fault (eff 0.62)")
    assert statustext({**fault, "component_names": [], "effectiveness": None}) == ("CRITICAL", "FDD: fault in roll")
    assert statustext({"kind": "verdict", "message": "no fault"}) == ("NOTICE", "FDD: no fault")
    severity, text = statustext({"kind": "verdict", "message": "inconclusive: " + "x − y " * 30})
    assert severity == "NOTICE" and 45 <= len(text) <= 50 and text.isascii() and text.endswith("...")


def test_every_fault_verdict_the_scorer_makes_is_critical(tmp_path):
    """The verdict events a faulty flight makes in the live monitor (the fine level's, the motor rule's own
    loss, a motor pinned at its maximum) are CRITICAL with the motor in their text, as is a loss of
    control; an implausible sensor is not a fault of the vehicle."""
    from quadfdd.flight.live import LiveMonitor
    from quadfdd.flight.scoring.judge import loss_of_control

    model, faulty = fs.model_and_faulty(tmp_path)
    monitor = LiveMonitor(model)
    events = [e for row in faulty.frame.to_dict("records") for e in monitor.update(row)] + monitor.close()
    verdicts = [e.to_dict() for e in events if e.kind == "verdict"]
    rules = {v["rule"] for v in verdicts}
    assert {"motor", "plausibility"} <= rules and rules & {"fast", "slow"}, rules
    for v in verdicts:
        severity, text = statustext(v)
        assert severity == "CRITICAL" and ("motor (1)" in text or "motor 1" in text), (v["message"], severity, text)
    _, ep = loss_of_control(50.0, [0.0, 0.1, 0.9], {2: 0.4}, model.airframe_.motor_names)
    event = {"kind": "verdict", "t": 50.0, "message": ep.explanation["verdict"], "status": "fault",
             "channels": ep.explanation["channels"], "components": ep.explanation["components"]}
    assert statustext(event) == ("CRITICAL", "FDD: loss of control (roll error 52 deg)")
    assert statustext({**event, "components": [], "status": None})[0] == "NOTICE"
    sensor = {"kind": "verdict", "message": "implausible signals: frozen", "component_type": "sensor",
              "components": []}
    assert statustext(sensor) == ("NOTICE", "FDD: implausible signals: frozen")


def test_notifier_rate_limit_and_what_the_ground_station_reads():
    conn = ReplayConnection([])
    notifier = Notifier(conn)
    alarm = {"kind": "alarm", "stage": "detection", "ratio": 2.0}
    fault = {"kind": "verdict", "message": "fault", "component_names": ["motor 3"]}
    for t, event in [(10.0, alarm), (10.5, {"kind": "clear", "stage": "detection"}), (10.6, fault)]:
        notifier.notify({**event, "t": t}, system=7)
    notifier.tick(10.9, 7)  # the fault verdict waits for the slot at 11.0
    assert [t for t, _, _ in notifier.sent] == [10.0]
    notifier.tick(11.0, 7)
    notifier.notify({**alarm, "t": 11.5}, system=7)  # dropped: the slot was taken at 11.0
    notifier.notify({**alarm, "t": 12.1}, system=7)
    notifier.notify({**fault, "t": 12.2}, system=7)
    notifier.close(7)  # the stream ended: the waiting verdict goes now
    assert notifier.summary() == {"sent": 4, "dropped": 2, "min_interval_s": 1.0, "unsent": 0}
    parser = ml.MAVLink(None)
    got = [m for buf in conn.written for m in parser.parse_buffer(buf) or []]
    assert [(m.get_type(), m.severity, m.text, m.get_srcSystem(), m.get_srcComponent()) for m in got] == [
        ("STATUSTEXT", MAV_SEVERITY["WARNING"], "FDD: detection alarm (2.0x limit)", 7, 191),
        ("STATUSTEXT", MAV_SEVERITY["CRITICAL"], "FDD: motor 3 fault", 7, 191),
        ("STATUSTEXT", MAV_SEVERITY["WARNING"], "FDD: detection alarm (2.0x limit)", 7, 191),
        ("STATUSTEXT", MAV_SEVERITY["CRITICAL"], "FDD: motor 3 fault", 7, 191)]


# ------------------------------------------------------------------ real UDP sockets on 127.0.0.1
def test_replay_into_live_over_udp_with_notify(logs, model_path):
    """live (a process, its port bound first) scores what the product's sender sends from this process;
    the STATUSTEXT it sends back are read here with pymavlink until it has exited (then every datagram
    it sent is in this socket's buffer). What arrived in time is the machine's business: the checks
    hold for any share of it."""
    proc, port, lines = start_live(model_path, "--notify", "--timeout", "3")
    conn = mr.open_sender(f"udpout:127.0.0.1:{port}", system=1)
    received = []
    keep = lambda m: received.append(m) if m.get_type() == "STATUSTEXT" else None  # noqa: E731
    log = read_log(logs["faulty"])
    try:
        done = mr.send_flight(mr.flight_rounds(log), conn, speed=4.0, on_message=keep)
        while proc.poll() is None:
            mr.wait_until(conn, time.monotonic() + 0.2, keep)
        events, stderr = finish(proc, lines)
        mr.receive(conn, keep)
    finally:
        conn.close()
        if proc.poll() is None:
            proc.kill()
    summary = events[-1]
    st = summary["stream"]
    assert summary["kind"] == "summary" and st["system"] == 1
    assert st["packets"] + st["lost"] <= done["messages"]  # a lost tail cannot be counted
    assert st["duplicates"] == st["out_of_order"] == st["undecodable"] == 0
    assert summary["samples"] <= done["rounds"]
    texts = [(m.severity, m.text) for m in received]
    assert len(texts) == summary["notified"]["sent"]  # every STATUSTEXT live sent, read here
    told = {statustext(e) for e in events[:-1]}
    assert {(MAV_SEVERITY[s], t) for s, t in told} >= set(texts)
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 191 for m in received)
    if st["lost"] == 0 and summary["samples"] == done["rounds"]:  # the whole flight arrived: its verdict
        assert any(e["kind"] == "verdict" for e in events)


def test_the_replay_command_over_udp(logs, model_path):
    events, out = live_over_udp(logs["faulty"], model_path, speed=5.0)
    assert "sent " in out and f"({len(read_log(logs['faulty']).frame)} samples" in out
    st = events[-1]["stream"]
    assert st["system"] == 1 and st["packets"] > 0 and st["duplicates"] == 0


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_stop_signal_ends_live_with_its_summary(logs, model_path, signame):
    """SIGINT (Ctrl-C) or SIGTERM (a supervisor stopping the session) while live listens (from its
    "listening on" line on): the summary, then one line and exit 130."""
    import signal

    proc, port, lines = start_live(model_path)
    try:
        proc.send_signal(getattr(signal, signame))
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "Error: interrupted", err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["kind"] == "summary" and summary["samples"] == 0 and "never received" in summary["reason"]

