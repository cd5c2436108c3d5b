"""No silent repair: rows whose values were not measured near their time are marked in the frame's
``repaired`` column and described in ``meta["repairs"]`` (and the notes).

The damaged logs are written the way the suite's writers write real ones (`synthetic_logs`), then
damaged as the campaign damaged them: NaN attitude, CRC failures, gaps. The expected rows are computed
from the damage written, not from the reader."""

from __future__ import annotations

import json
import struct

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import synthetic_logs as syn
from logfile_writers import TlogWriter
from quadfdd.cli import main
from quadfdd.core import schema
from quadfdd.logs.read import read_log
from shared_data import DATA

pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")


def _only(repairs, kind):
    found = [r for r in repairs if r["kind"] == kind]
    assert found, repairs
    return found


def test_repair_entries_have_the_contract_keys_and_their_notes_are_notes(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "nan.ulg", nan_attitude=[(3.0, 5.0)]))
    assert log.frame[schema.REPAIRED].dtype == bool
    for r in log.meta["repairs"]:
        assert set(r) == {"kind", "stream", "start_s", "stop_s", "n", "note"}
        assert r["note"] in log.meta["notes"]
    json.dumps(log.meta)


@pytest.mark.parametrize("fmt", ["ulog", "dataflash"])
def test_nan_attitude_in_the_middle_is_marked_not_held(tmp_path, fmt):
    if fmt == "ulog":
        path, rate, source = syn.write_ulog(tmp_path / "nan.ulg", nan_attitude=[(3.0, 5.0)]), 50.0, "vehicle_attitude"
    else:
        path, rate, source = syn.write_dataflash(tmp_path / "nan.BIN", nan_attitude=[(3.0, 5.0)]), 10.0, "ATT"
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(syn.DURATION)  # the frame goes on after it
    # the last finite samples are one period either side of the stretch: every row inside is repaired
    expected = (t > 3.0 - 1 / rate + 1e-9) & (t < 5.0 + 1 / rate - 1e-9)
    np.testing.assert_array_equal(log.frame[schema.REPAIRED].to_numpy(), expected)
    ok = ~expected
    np.testing.assert_allclose(log.frame["theta"].to_numpy()[ok], syn.theta_of(t[ok]), atol=1e-6)
    (nan,) = _only(log.meta["repairs"], "nan")
    assert nan["stream"] == source and nan["n"] == int(round(2.0 * rate)) + 1
    assert nan["start_s"] == pytest.approx(3.0) and nan["stop_s"] == pytest.approx(5.0)
    assert log.meta["n_repaired"] == expected.sum()


def test_nan_attitude_to_the_end_ends_the_frame_with_a_note(tmp_path):
    log = read_log(syn.write_ulog(tmp_path / "tail.ulg", nan_attitude=[(7.0, syn.DURATION)]))
    t = log.frame[schema.TIME].to_numpy()
    assert t[-1] == pytest.approx(6.98)
    assert not log.frame[schema.REPAIRED].any()
    assert "the frame ends at 6.98 s: vehicle_attitude has no finite value after it (stamped 0.00..10.00 s)" \
        in log.meta["notes"]


def test_all_nan_attitude_names_it(tmp_path):
    from quadfdd.core.errors import QuadfddError

    with pytest.raises(QuadfddError, match=r"no valid samples for the attitude \(vehicle_attitude\)"):
        read_log(syn.write_ulog(tmp_path / "all.ulg", nan_attitude=[(0.0, syn.DURATION)]))


def _crc_damaged_tlog(path, share, seed=0):
    """`synthetic_logs.write_tlog` with the CRC of a `share` of its packets damaged; returns (path, n damaged,
    n packets)."""
    w = TlogWriter()
    syn_path = syn.write_tlog(path.with_suffix(".clean.tlog"))
    raw = syn_path.read_bytes()
    packets, p = [], 0
    while p < len(raw):  # stamp (8) + MAVLink 2 packet: header 10, payload, CRC 2
        n = 8 + 10 + raw[p + 9] + 2
        packets.append(bytearray(raw[p:p + n]))
        p += n
    rng = np.random.default_rng(seed)
    bad = rng.random(len(packets)) < share
    bad[:2] = False  # the first time stamp stays the log's origin
    for k in np.flatnonzero(bad):
        packets[k][-1] ^= 0xFF
    path.write_bytes(b"".join(packets))
    del w
    return path, int(bad.sum()), len(packets)


def test_most_packets_failing_their_crc_is_noted_with_the_share_and_marks_the_rows(tmp_path):
    path, n_bad, n = _crc_damaged_tlog(tmp_path / "crc.tlog", 0.9)
    log = read_log(path, rate_hz=20)
    (crc,) = _only(log.meta["repairs"], "crc")
    assert crc["n"] == n_bad
    assert f"{n_bad} of {n} MAVLink packets of the messages read ({n_bad / n:.1%}) failed their CRC" in crc["note"]
    # 90 % of the packets lost: the values between the survivors are not measurements
    assert log.meta["repaired_share"] > 0.8


def test_one_bad_packet_repairs_little(tmp_path):
    path, n_bad, n = _crc_damaged_tlog(tmp_path / "one.tlog", 0.004, seed=3)
    assert n_bad >= 1
    log = read_log(path)
    assert _only(log.meta["repairs"], "crc")[0]["n"] == n_bad
    assert log.meta["repaired_share"] < 0.1


def test_a_gap_in_the_motor_outputs_is_marked(tmp_path):
    raw = syn.write_tlog(tmp_path / "full.tlog").read_bytes()
    # drop SERVO_OUTPUT_RAW (msgid 36) between 4 and 6 s
    out, p = [], 0
    while p < len(raw):
        n = 8 + 10 + raw[p + 9] + 2
        (stamp,) = struct.unpack(">Q", raw[p:p + 8])
        t = stamp * 1e-6 - 1.7e9
        msgid = raw[p + 8 + 7]
        if not (msgid == 36 and 4.0 <= t <= 6.0):
            out.append(raw[p:p + n])
        p += n
    path = tmp_path / "gap.tlog"
    path.write_bytes(b"".join(out))
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    expected = (t > 3.95 + 1e-6) & (t < 6.05 - 1e-6)
    np.testing.assert_array_equal(log.frame[schema.REPAIRED].to_numpy(), expected)
    (gap,) = _only(log.meta["repairs"], "gap")
    assert gap["stream"] == "SERVO_OUTPUT_RAW" and gap["start_s"] == pytest.approx(3.95)
    assert gap["stop_s"] == pytest.approx(6.05)


def test_logs_info_shows_the_repairs(tmp_path):
    path = syn.write_ulog(tmp_path / "nan.ulg", nan_attitude=[(3.0, 5.0)])
    out = CliRunner().invoke(main, ["logs-info", str(path)])
    assert out.exit_code == 0, out.output
    assert "repaired: 101 of 501 rows (20.2%); repairs: nan ×1" in out.output  # 3.00..5.00 s at 50 Hz
    assert "segment: 4.00..10.00 s (6.0 s, 6.0 s steady, 1.0 s repaired)" in out.output  # 4.00..5.00 s
    assert "note: vehicle_attitude: 101 sample(s) with NaN or infinite values from 3.00 to 5.00 s" in out.output


def _restamped_dataflash(path, monkeypatch, restamp):
    """`synthetic_logs.write_dataflash` with each message's TimeUS (µs) replaced by `restamp(TimeUS)`,
    the messages staying in the order of their true time (as a logger writes them)."""
    import logfile_writers

    original = logfile_writers.DataFlashWriter.to_bytes

    def to_bytes(self):
        self.messages = [(us, m[:3] + struct.pack("<Q", restamp(us)) + m[11:]) if m[2] != self.FMT_ID else (us, m)
                         for us, m in self.messages]
        return original(self)

    monkeypatch.setattr(logfile_writers.DataFlashWriter, "to_bytes", to_bytes)
    return syn.write_dataflash(path)


def test_a_clock_reset_mid_log_keeps_both_parts_in_order_with_a_note(tmp_path, monkeypatch):
    # TimeUS restarts at 1 s when the log reaches 5 s (a reboot): 40 s + t before, 1 s + (t - 5) after
    def reboot(us):
        return us if us < 45_000_000 else us - 44_000_000

    log = read_log(_restamped_dataflash(tmp_path / "reset.BIN", monkeypatch, reboot))
    t = log.frame[schema.TIME].to_numpy()
    # the later part goes 3 periods of the slowest stream (BAT, 0.2 s) after the last sample (4.9 s): 5.5 s
    assert t[-1] == pytest.approx(syn.DURATION + 0.5)
    before, after = t < 5.0 - 1e-9, t > 5.5 - 1e-9
    np.testing.assert_allclose(log.frame["theta"].to_numpy()[before], syn.theta_of(t[before]), atol=1e-6)
    np.testing.assert_allclose(log.frame["theta"].to_numpy()[after], syn.theta_of(t[after] - 0.5), atol=1e-6)
    # repaired across the join: BAT (5 Hz) has no sample from 4.8 s to 5.5 s
    np.testing.assert_array_equal(log.frame[schema.REPAIRED].to_numpy(), (t > 4.8 + 1e-9) & (t < 5.5 - 1e-9))
    reset = _only(log.meta["repairs"], "time_reset")
    assert {r["stream"] for r in reset} >= {"ATT", "RATE", "RCOU", "BAT"}
    assert any(r["note"].startswith("ATT: the time stamps go back from 4.90 s to -39.00 s (the clock was reset")
               and r["note"] in log.meta["notes"] for r in reset)
    assert not any("first time stamp" in n for n in log.meta["notes"])


def test_a_wrapping_32_bit_clock_is_unwrapped_exactly(tmp_path, monkeypatch):
    start = 2**32 - 45_000_000  # the synthetic log starts at TimeUS 40 s: this wraps at t = 5 s

    log = read_log(_restamped_dataflash(tmp_path / "wrap.BIN", monkeypatch, lambda us: (us + start) % 2**32))
    t = log.frame[schema.TIME].to_numpy()
    assert t[-1] == pytest.approx(syn.DURATION) and len(t) == 101
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=1e-6)
    assert not log.frame[schema.REPAIRED].any()
    wrap = _only(log.meta["repairs"], "time_wrap")
    assert any(r["stream"] == "ATT" and "the time stamps wrap around at 4.90 s (a counter of 4294.97 s overflows)"
               in r["note"] for r in wrap)


def _rewritten_tlog(raw: bytes, change) -> bytes:
    """A tlog's packets with each (arrival stamp µs, packet bytes) replaced by ``change(stamp, packet)``."""
    out, p = [], 0
    while p < len(raw):
        n = 8 + 10 + raw[p + 9] + 2
        (stamp,) = struct.unpack(">Q", raw[p:p + 8])
        stamp, packet = change(stamp, raw[p + 8:p + n])
        out.append(struct.pack(">Q", stamp) + packet)
        p += n
    return b"".join(out)


def test_the_ground_stations_clock_is_not_the_tlogs_clock(tmp_path):
    # arrival times from 5 s on set back by 100 s, then bunched as a buffered link delivers them: the
    # autopilot's time_boot_ms is the clock, so nothing changes
    original = read_log(syn.write_tlog(tmp_path / "full.tlog"), rate_hz=20)
    raw = (tmp_path / "full.tlog").read_bytes()
    for name, change in (("setback", lambda us: us - 100_000_000 if us * 1e-6 - 1.7e9 >= 5.0 - 1e-6 else us),
                         ("buffered", lambda us: us - us % 1_000_000)):  # whole seconds: bursts of 20 ATTITUDE
        path = tmp_path / f"{name}.tlog"
        path.write_bytes(_rewritten_tlog(raw, lambda stamp, packet: (change(stamp), packet)))
        log = read_log(path, rate_hz=20)
        cols = [c for c in log.frame if c != schema.ARMED]
        # an unstamped SYS_STATUS whose arrival went back (or came in a burst) takes the ATTITUDE before it:
        # at most 50 ms early, the battery (falling 0.05 V/s) 2.5 mV high
        pd.testing.assert_frame_equal(log.frame[cols], original.frame[cols], check_exact=False, rtol=5e-4, atol=1e-9)
        assert not [r for r in log.meta["repairs"] if r["kind"] == "time_reset"], name


def test_an_autopilot_reboot_in_a_tlog_is_a_clock_reset(tmp_path):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def reboot(stamp, packet):  # time_boot_ms restarts from 0 at 5 s: re-encode ATTITUDE with it
        msg = mav.parse_char(packet)
        if msg.get_type() == "ATTITUDE" and msg.time_boot_ms >= 5000:
            msg.time_boot_ms -= 5000
            packet = msg.pack(mav)
        return stamp, packet

    raw = syn.write_tlog(tmp_path / "full.tlog").read_bytes()
    path = tmp_path / "reboot.tlog"
    path.write_bytes(_rewritten_tlog(raw, reboot))
    log = read_log(path, rate_hz=20)
    reset = _only(log.meta["repairs"], "time_reset")
    assert any(r["stream"] == "ATTITUDE" and "go back from 4.95 s to 0.00 s" in r["note"] for r in reset)
    assert log.frame[schema.TIME].iloc[-1] >= syn.DURATION  # nothing of the later part lost


def test_a_format_redefined_mid_file_stops_the_reading_there_with_a_note(tmp_path, monkeypatch):
    import logfile_writers

    original = logfile_writers.DataFlashWriter.to_bytes

    def to_bytes(self):  # an FMT giving ATT one more field, written among the messages at t = 5 s
        type_id = self.types["ATT"][0]
        fmt = b"\xa3\x95" + bytes([self.FMT_ID]) + struct.pack("<BB4s16s64s", type_id, 3 + 8 + 7 * 4, b"ATT",
                                                                b"Qfffffff", b"TimeUS,DesRoll,Roll,DesPitch,Pitch,"
                                                                b"DesYaw,Yaw,Extra")
        self.messages.append((45_000_000 - 1, fmt))
        return original(self)

    monkeypatch.setattr(logfile_writers.DataFlashWriter, "to_bytes", to_bytes)
    path = syn.write_dataflash(tmp_path / "redefined.BIN")
    log = read_log(path)
    t = log.frame[schema.TIME].to_numpy()
    assert t[-1] == pytest.approx(4.9)  # what was logged before the redefinition, not a misreading of the rest
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=1e-6)
    (change,) = _only(log.meta["repairs"], "format_change")
    assert change["stream"] == "ATT"
    assert "the format of ATT is redefined at byte" in change["note"] and "('Qffffff' -> 'Qfffffff')" in change["note"]
    fmt_at = path.read_bytes().index(b"Qfffffff") - 9  # header 3, type 1, length 1, name 4, then the format
    assert change["n"] == path.stat().st_size - fmt_at and f"redefined at byte {fmt_at:,}" in change["note"]


def test_a_sample_written_out_of_order_is_put_back_and_its_rows_marked(tmp_path, monkeypatch):
    import logfile_writers

    original = logfile_writers.DataFlashWriter.to_bytes
    att = 40_000_000 + 5_000_000

    def to_bytes(self):  # ATT of t = 5.0 s written just after ATT of t = 5.1 s
        att_id = self.types["ATT"][0]
        self.messages = [(us + 100_001 if us == att and m[2] == att_id else us, m) for us, m in self.messages]
        return original(self)

    monkeypatch.setattr(logfile_writers.DataFlashWriter, "to_bytes", to_bytes)
    log = read_log(syn.write_dataflash(tmp_path / "swapped.BIN"))
    t = log.frame[schema.TIME].to_numpy()
    np.testing.assert_allclose(log.frame["theta"], syn.theta_of(t), atol=1e-6)  # in time order again
    (moved,) = _only(log.meta["repairs"], "reordered")
    assert moved["stream"] == "ATT" and moved["n"] == 1 and moved["start_s"] == pytest.approx(5.0)
    # the rows on the intervals either side of the moved sample
    np.testing.assert_array_equal(np.flatnonzero(log.frame[schema.REPAIRED].to_numpy()), [49, 50])


SHARED_CUT = DATA / "ardupilot_cutprop" / "hover_25mm_cut_1.BIN"


@pytest.mark.skipif(not SHARED_CUT.is_file(), reason="shared logs not present")
def test_a_clock_set_back_mid_flight_moves_the_events_after_it_too(tmp_path):
    # the shared flight's TimeUS set back by 30 s from its middle on: the landing (an EV event, whose few
    # stamps alone look in order) must move with the samples logged around it, not land the flight early
    from dataflash_edit import DataFlashLog

    log = DataFlashLog(SHARED_CUT.read_bytes())
    times = [m["TimeUS"] for m in log.values("ATT")]
    middle = (times[0] + times[-1]) // 2
    first_after = {}

    def set_back(k, us):
        if us > middle and "k" not in first_after:
            first_after["k"] = k
        return us - 30_000_000 if "k" in first_after and k >= first_after["k"] else us

    log.restamp(set_back)
    path = tmp_path / "setback.BIN"
    path.write_bytes(log.to_bytes())
    original, moved = read_log(SHARED_CUT), read_log(path)
    assert _only(moved.meta["repairs"], "time_reset")
    late = moved.meta["duration_s"] - original.meta["duration_s"]  # the later part's placement after the join
    assert 0.0 < late < 1.0

    def landing(frame):
        t, landed = frame[schema.TIME].to_numpy(), frame[schema.LANDED].to_numpy()
        return t[np.flatnonzero(~landed)[-1]]

    assert landing(moved.frame) == pytest.approx(landing(original.frame) + late, abs=0.11)  # one 10 Hz row
    assert moved.frame[schema.LANDED].to_numpy().sum() == original.frame[schema.LANDED].to_numpy().sum()


def test_a_disarmed_record_while_the_motors_run_is_damage_and_a_real_disarm_is_kept():
    from quadfdd.logs.timeline.records import DISARM_STOP_S, disarmed_while_running

    t = np.arange(0.0, 20.0, 0.1)
    running = (t >= 2.0) & (t < 15.0)
    armed = t < 15.0  # disarmed at 15 s, the motors stopped with it: kept
    same, note = disarmed_while_running(armed, running, t, "EV", 0.02)
    assert note is None and np.array_equal(same, armed)
    late = running | ((t >= 15.0) & (t < 15.0 + DISARM_STOP_S - 0.05))  # the outputs stop within the allowance
    assert disarmed_while_running(armed, late, t, "EV", 0.02)[1] is None
    armed = t < 5.0  # a damaged event: disarmed at 5 s in flight, the motors run on to 15 s
    fixed, note = disarmed_while_running(armed, running, t, "EV", 0.02)
    assert np.array_equal(fixed, running | (t < 2.0)) and note.startswith("EV: the vehicle is recorded disarmed (5.00..19.90 s)")
    # the state before a record's first event is inferred (its opposite): a first event ARMED at 14 s (a damaged
    # landing event) leaves the flight before it disarmed; recorded from the start, it would be kept
    armed = t >= 14.0
    fixed, note = disarmed_while_running(armed, running, t, "EV", 0.02, recorded_from=14.0)
    assert np.array_equal(fixed, running | (t >= 14.0)) and "recorded disarmed (0.00..13.90 s)" in note
    assert disarmed_while_running(armed, running, t, "EV", 0.02, recorded_from=0.0)[1] is None
    early = t >= 2.5  # a log that starts a moment before its ARMED event, the motors spinning up: kept
    assert disarmed_while_running(early, running | (t >= 1.0), t, "EV", 0.02, recorded_from=2.5)[1] is None


HOVER_2 = DATA / "ardupilot_cutprop" / "hover_good_prop_2.BIN"


@pytest.mark.skipif(not HOVER_2.is_file(), reason="shared logs not present")
@pytest.mark.parametrize("was, now", [(15, 11), (17, 10)], ids=["AUTO_ARMED as DISARMED", "LAND as ARMED"])
def test_a_damaged_arming_event_does_not_end_a_healthy_flight_silently(tmp_path, was, now):
    """One byte of an EV: AUTO_ARMED (15) read as DISARMED (11) at take-off read the whole flight after it as
    disarmed; the landing's LAND (17) read as ARMED (10) made the state before it, inferred as the opposite of the
    first event, disarmed for the whole flight. 'log' said it has no airborne sample; the motors run, so the
    record is damaged there and said so."""
    from dataflash_edit import DataFlashLog

    log = DataFlashLog(HOVER_2.read_bytes())
    log.edit("EV", lambda m: {**m, "Id": now} if m["Id"] == was else m)
    path = tmp_path / "ev.BIN"
    path.write_bytes(log.to_bytes())
    got = CliRunner().invoke(main, ["log", str(path), "--json"])
    clean = CliRunner().invoke(main, ["log", str(HOVER_2), "--json"])
    (row,), (row_clean,) = json.loads(got.output)["logs"], json.loads(clean.output)["logs"]
    assert row["verdict"] == row_clean["verdict"] and row["n_scored"] == row_clean["n_scored"], got.output
    assert any("recorded disarmed" in n and "the arming record is damaged" in n for n in row["notes"]), row["notes"]


def test_a_landed_record_while_the_motors_hold_flying_thrust_is_damage_and_a_real_landing_is_kept():
    from quadfdd.logs.timeline.records import LANDED_FLYING_S, landed_while_flying

    t = np.arange(0.0, 60.0, 0.1)
    command = np.where((t >= 10.0) & (t < 50.0), 0.6, 0.1)  # idle, the flight, idle
    armed = np.ones(t.size, dtype=bool)
    landed = (t < 10.5) | (t >= 50.0)  # the detector leaves landed half a second after lift-off
    same, note = landed_while_flying(landed, command, armed, t, "EV")
    assert note is None and np.array_equal(same, landed)
    brief = landed | ((t >= 30.0) & (t < 30.0 + LANDED_FLYING_S - 0.5))  # a landed blip shorter than the hold
    assert landed_while_flying(brief, command, armed, t, "EV")[1] is None
    damaged = (t < 10.5) | (t >= 12.0)  # LAND_COMPLETE written where NOT_LANDED was, just after lift-off
    fixed, note = landed_while_flying(damaged, command, armed, t, "EV")
    assert np.array_equal(fixed, (t < 10.5) | (t >= 50.0)), np.flatnonzero(fixed != landed)
    assert note.startswith("EV: the vehicle is recorded landed (12.00..59.90 s) while its motors hold flying thrust")


@pytest.mark.skipif(not HOVER_2.is_file(), reason="shared logs not present")
def test_a_damaged_landing_event_does_not_end_a_healthy_flight(tmp_path):
    """One byte of an EV (NOT_LANDED, 28, read as LAND_COMPLETE, 18) at take-off: the flight read as landed, and
    'log' blamed its hover thrust on another vehicle; the motors hold flying thrust, so the record is damaged."""
    from dataflash_edit import DataFlashLog

    log = DataFlashLog(HOVER_2.read_bytes())
    log.edit("EV", lambda m: {**m, "Id": 18} if m["Id"] == 28 else m)
    path = tmp_path / "landed.BIN"
    path.write_bytes(log.to_bytes())
    got = CliRunner().invoke(main, ["log", str(path), "--json"])
    clean = CliRunner().invoke(main, ["log", str(HOVER_2), "--json"])
    (row,), (row_clean,) = json.loads(got.output)["logs"], json.loads(clean.output)["logs"]
    assert row["verdict"] == row_clean["verdict"], got.output
    assert any("recorded landed" in n and "the landing record is damaged" in n for n in row["notes"]), row["notes"]
