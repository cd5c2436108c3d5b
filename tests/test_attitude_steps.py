"""A damaged attitude sample the body rates cannot have produced is set aside, not read as a flip
(`quadfdd.logs.timeline.attitude_steps`); a real motion, a fast one included, never is."""

from __future__ import annotations

import math
import re
import struct
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from quadfdd.cli import main
from quadfdd.logs.timeline import attitude_steps as K
from shared_data import DATA


def _hover(seconds=20.0, att_hz=10.0, rate_hz=50.0, amp=0.05, w=2.0):
    """A consistent attitude (roll A sin(wt), pitch half of it) and its body rates."""
    t = np.arange(0.0, seconds, 1.0 / att_hz)
    tr = np.arange(0.0, seconds, 1.0 / rate_hz)
    att = SimpleNamespace(source="ATT", t=t, values={"psi": np.zeros_like(t), "theta": 0.5 * amp * np.sin(w * t),
                                                      "phi": amp * np.sin(w * t)})
    rates = SimpleNamespace(source="RATE", t=tr, values={"p": amp * w * np.cos(w * tr),
                                                          "q": 0.5 * amp * w * np.cos(w * tr), "r": np.zeros_like(tr)})
    return att, rates


def _bad(att, rates):
    return K.unexplained_steps(att.t, att.values["theta"], att.values["phi"],
                               K.rate_bounds(att.t, rates.t, rates.values))


def test_one_damaged_roll_sample_is_set_aside_alone():
    att, rates = _hover()
    att.values["phi"][77] = math.radians(111.4)
    assert np.flatnonzero(_bad(att, rates)).tolist() == [77]
    (note,) = K.set_aside_damaged(att, rates)
    assert "ATT: 1 sample(s) between 7.70 and 7.70 s" in note and "body rates" in note
    assert all(np.isnan(att.values[a][77]) for a in ("psi", "theta", "phi"))  # the sample set aside whole
    assert np.isfinite(np.delete(att.values["phi"], 77)).all()


def test_a_damaged_pitch_run_of_two_samples_is_set_aside():
    att, rates = _hover()
    att.values["theta"][40:42] = [0.9, 0.95]
    assert np.flatnonzero(_bad(att, rates)).tolist() == [40, 41]


def test_a_fast_real_flip_is_a_motion_not_damage():
    # roll from 0 to 3 rad in 0.5 s, the gyro at 6 rad/s: a step of 0.6 rad per 10 Hz sample
    t = np.arange(0.0, 3.0, 0.1)
    tr = np.arange(0.0, 3.0, 0.01)
    phi = np.clip((t - 1.0) * 6.0, 0.0, 3.0)
    p = np.where((tr >= 1.0) & (tr <= 1.5), 6.0, 0.0)
    att = SimpleNamespace(source="ATT", t=t, values={"psi": 0 * t, "theta": 0 * t, "phi": phi})
    rates = SimpleNamespace(source="RATE", t=tr, values={"p": p, "q": 0 * tr, "r": 0 * tr})
    assert not _bad(att, rates).any()
    assert K.set_aside_damaged(att, rates) == []
    # inverted flight across ±π: the wrapped step is small
    att.values["phi"] = np.where(t < 1.5, math.pi - 0.01, -math.pi + 0.01)
    rates.values["p"] = np.full_like(tr, 0.2)
    assert not _bad(att, rates).any()


def test_a_step_that_stays_is_kept_after_the_reset_time():
    att, rates = _hover()
    att.values["phi"][100:] += 0.5  # an estimator reset: the rates never explain it
    bad = np.flatnonzero(_bad(att, rates))
    # set aside while within RESET_S of the last kept sample (9.9 s), kept from then on
    assert att.t[bad].min() == pytest.approx(10.0) and att.t[bad].max() <= 9.9 + K.RESET_S + 1e-9
    assert len(bad) == int(round(K.RESET_S * 10))


def test_without_rates_to_hold_a_step_to_nothing_is_set_aside():
    att, rates = _hover()
    att.values["phi"][77] = 1.5
    rates.values["p"] = np.full_like(rates.t, np.nan)
    assert not _bad(att, rates).any()


def _returning(att, rates):
    angles = np.column_stack([att.values[a] for a in ("psi", "theta", "phi")])
    return K.returning_steps(att.t, angles, K.rate_bounds(att.t, rates.t, rates.values))


def test_one_damaged_heading_sample_is_set_aside_alone():
    """A heading that jumps and comes back is a damaged sample: no rate turned the vehicle there and back."""
    att, rates = _hover()
    att.values["psi"][:] = math.radians(57.0)
    att.values["psi"][77] = math.radians(283.0)
    assert np.flatnonzero(_returning(att, rates)).tolist() == [77]
    (note,) = K.set_aside_damaged(att, rates)
    assert "ATT: 1 sample(s) between 7.70 and 7.70 s" in note and "heading" in note
    assert all(np.isnan(att.values[a][77]) for a in ("psi", "theta", "phi"))


def test_a_heading_reset_that_stays_and_a_turn_the_rates_show_are_kept():
    att, rates = _hover()
    att.values["psi"][100:] += 0.5  # a compass or lane reset: the heading steps and stays
    assert not _returning(att, rates).any()
    att, rates = _hover()
    att.values["psi"][:] = np.clip((att.t - 5.0) * 3.0, 0.0, 3.0)  # a fast turn at 3 rad/s, and back
    att.values["psi"][att.t > 7.0] = 3.0 - np.clip((att.t[att.t > 7.0] - 7.0) * 3.0, 0.0, 3.0)
    rates.values["r"] = np.where((rates.t >= 5.0) & (rates.t <= 8.0), 3.0, 0.0)
    assert not _returning(att, rates).any()


def _yaw_setpoint(att, psi_ref):
    return SimpleNamespace(source="ATT_SP", t=att.t, values={"psi_ref": np.asarray(psi_ref, dtype=float)})


def test_a_yaw_setpoint_that_jumps_and_comes_back_is_set_aside_and_a_reset_or_a_spin_kept():
    """A yaw setpoint moves at the yaw rate limit or as fast as the vehicle turns: a sample 58° away for 0.1 s
    that comes back is damaged; a step that stays (a reset at arming) or follows a fast turn of the vehicle is not."""
    att, rates = _hover()
    ref = np.full(att.t.size, math.radians(58.0))
    ref[77] = 0.0
    sp = _yaw_setpoint(att, ref)
    assert np.flatnonzero(K.returning_setpoints(sp, rates)).tolist() == [77]
    (note,) = K.set_aside_damaged(att, rates, sp)
    assert note.startswith("ATT_SP: 1 sample(s) between 7.70 and 7.70 s whose roll, pitch or yaw setpoint"), note
    assert np.isnan(sp.values["psi_ref"][77]) and np.isfinite(att.values["psi"]).all()  # another message
    # a step below what the limit allows over one interval (200°/s x 0.1 s + the floor) is a setpoint's motion
    ref[77] = math.radians(58.0 - 24.0)
    assert not K.returning_setpoints(_yaw_setpoint(att, ref), rates).any()
    reset = np.where(att.t < 5.0, 0.0, 1.0)  # a reset to the heading: steps and stays
    assert not K.returning_setpoints(_yaw_setpoint(att, reset), rates).any()
    spin = np.where((att.t > 5.0) & (att.t < 5.4), 3.0, 0.0)  # the setpoint follows a turn at 30 rad/s and back
    rates.values["r"] = np.where((rates.t >= 4.9) & (rates.t <= 5.5), 30.0, 0.0)
    assert not K.returning_setpoints(_yaw_setpoint(att, spin), rates).any()


@pytest.mark.parametrize("axis", ["phi_ref", "theta_ref"])
def test_a_roll_or_pitch_setpoint_that_jumps_and_comes_back_is_set_aside_and_a_fast_command_kept(axis):
    """The roll and pitch setpoints are held to their rate limits (220°/s) by the yaw setpoint's rule: 2° read
    as 40° for one sample is damaged; a step within what the limit allows, one that stays, or one the vehicle's
    rates follow is a command."""
    att, rates = _hover()
    ref = np.full(att.t.size, math.radians(2.0))
    ref[77] = math.radians(40.0)
    sp = SimpleNamespace(source="ATT_SP", t=att.t, values={axis: ref.copy()})
    assert np.flatnonzero(K.returning_setpoints(sp, rates)).tolist() == [77]
    (note,) = K.set_aside_damaged(att, rates, sp)
    assert note.startswith("ATT_SP: 1 sample(s) between 7.70 and 7.70 s whose roll, pitch or yaw setpoint"), note
    assert np.isnan(sp.values[axis][77]) and np.isfinite(np.delete(sp.values[axis], 77)).all()
    ref[77] = math.radians(2.0 + 24.0)  # below 220°/s x 0.1 s + the floor: a setpoint's motion
    assert not K.returning_setpoints(SimpleNamespace(t=att.t, values={axis: ref}), rates).any()
    step = np.where(att.t < 5.0, 0.0, 0.7)  # a command that steps and stays
    assert not K.returning_setpoints(SimpleNamespace(t=att.t, values={axis: step}), rates).any()
    flick = np.where((att.t > 5.0) & (att.t < 5.4), 0.7, 0.0)  # a stick flick the vehicle follows at 7 rad/s
    rates.values["p" if axis == "phi_ref" else "q"] = np.where((rates.t >= 4.9) & (rates.t <= 5.5), 7.0, 0.0)
    assert not K.returning_setpoints(SimpleNamespace(t=att.t, values={axis: flick}), rates).any()


def test_an_euler_flip_is_no_step():
    """(psi + π, π − theta, phi + π) is the same attitude: a tumble through 90° of pitch flips the angles,
    not the vehicle."""
    att, rates = _hover()
    k = slice(77, 80)
    att.values["psi"][k] += math.pi
    att.values["theta"][k] = math.pi - att.values["theta"][k]
    att.values["phi"][k] += math.pi
    assert not _returning(att, rates).any()


SHARED = sorted([*DATA.glob("*/*.BIN"), *DATA.glob("*/*.ulg")]) if DATA.is_dir() else []


@pytest.mark.skipif(not SHARED, reason="shared logs not present")
def test_no_shared_log_has_an_attitude_sample_set_aside():
    from quadfdd.logs.formats import read_raw

    for path in SHARED:
        raw = read_raw(path, n_motors=None, pwm_range=None, system=None, max_memory=None)
        att, rates = raw.streams["attitude"], raw.streams["rates"]
        assert not _bad(att, rates).any(), path.name
        assert not _returning(att, rates).any(), path.name
        assert not K.returning_setpoints(raw.streams["setpoint"], rates).any(), path.name


HOVER = DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN"


def _damaged_att(raw: bytes, offset: int, deg: float, code: str = "<h", at: float = 0.5) -> bytes:
    """`raw` with the int16 field at `offset` (centidegrees) of one ATT message (a share `at` into the flight)
    overwritten: what an unchecked byte of a DataFlash file does. ATT is message type 100 here, 28 bytes: header 3, TimeUS 8,
    DesRoll 2 (offset 11), Roll (13), DesPitch (15), Pitch (17)."""
    fmt = raw.find(b"\xa3\x95\x80\x64")  # its FMT record: type 100, length 28, name ATT
    assert fmt >= 0 and raw[fmt + 4] == 28 and raw[fmt + 5:fmt + 8] == b"ATT"
    starts, i = [], raw.find(b"\xa3\x95\x64")
    while i >= 0:
        if raw.startswith(b"\xa3\x95", i + 28):
            starts.append(i)
        i = raw.find(b"\xa3\x95\x64", i + 1)
    i = starts[int(len(starts) * at)]
    out = bytearray(raw)
    out[i + offset:i + offset + 2] = struct.pack(code, int(round(deg * 100)))
    return bytes(out)


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
def test_a_damaged_roll_in_a_healthy_hover_is_no_loss_of_control(tmp_path):
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), 13, 111.4))  # Roll
    got = CliRunner().invoke(main, ["log", str(bad)])
    assert got.exit_code in (0, 1), got.output
    assert "loss of control" not in got.output
    assert "ATT (the attitude and its setpoint): 1 sample(s) between" in got.output and "body rates" in got.output
    clean = CliRunner().invoke(main, ["log", str(HOVER)])
    assert clean.output.splitlines()[0].split(": ", 1)[1] == got.output.splitlines()[0].split(": ", 1)[1]


def verdict_and_alarms(out):
    """A `quadfdd log` output's verdict and its first-alarm lines: the alarms per flight-minute move by the one row
    set aside; the verdict, first alarm and episodes do not."""
    lines = out.output.splitlines()
    return lines[0].split(": ", 1)[1], [re.sub(r"\(\d+\.\d+ per flight-minute\)", "", line)
                                        for line in lines if line.startswith("  first alarm")]


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
def test_a_damaged_heading_in_a_healthy_hover_is_no_alarm(tmp_path):
    """One byte of ATT.Yaw (57° read as 283° for one sample) made the fast rule alarm on a healthy hover."""
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), 21, 283.0))  # Yaw
    got = CliRunner().invoke(main, ["log", str(bad)])
    assert "whose heading did and came back" in got.output, got.output
    clean = CliRunner().invoke(main, ["log", str(HOVER)])
    assert verdict_and_alarms(got) == verdict_and_alarms(clean)


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
@pytest.mark.parametrize("offset, deg", [(19, 547.34), (21, 645.83), (11, -250.0)], ids=["DesYaw", "Yaw", "DesRoll"])
def test_an_att_angle_out_of_ardupilots_range_is_set_aside(tmp_path, offset, deg):
    """ArduPilot writes ATT's headings in 0..360° and rolls in ±180°: one byte of DesYaw read 58° as 547° and the
    yaw error's spike made a healthy hover inconclusive."""
    from quadfdd.logs.read import read_log

    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), offset, deg, "<H" if deg > 0 else "<h"))
    log = read_log(bad)
    assert any(n.startswith("ATT: 1 message(s) with a roll beyond ±180° or a heading outside 0..360°")
               for n in log.meta["notes"]), log.meta["notes"]
    assert log.meta["n_repaired"] >= 1
    clean = read_log(HOVER)
    kept = ~log.frame["repaired"].to_numpy()
    np.testing.assert_allclose(log.frame.loc[kept, "psi_ref"], clean.frame.loc[kept, "psi_ref"], atol=1e-9)


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
@pytest.mark.parametrize("deg", [0.0, 200.0])
def test_a_damaged_yaw_setpoint_in_range_in_a_healthy_hover_is_set_aside(tmp_path, deg):
    """One byte of ATT.DesYaw in range (58° read as 0° or 200° for one sample): the yaw error's spike added an alarm
    episode to a healthy hover (and made it inconclusive scored by a model of the vehicle)."""
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), 19, deg, "<H"))
    got = CliRunner().invoke(main, ["log", str(bad)])
    assert "ATT (the attitude and its setpoint): 1 sample(s) between" in got.output, got.output
    assert "whose roll, pitch or yaw setpoint moved further than its rate limit" in got.output
    clean = CliRunner().invoke(main, ["log", str(HOVER)])
    assert verdict_and_alarms(got) == verdict_and_alarms(clean)


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
def test_a_damaged_roll_setpoint_in_a_healthy_training_flight_leaves_its_limits_alone(tmp_path):
    """One byte of ATT.DesRoll in range (2° read as 40° for one sample) in the training flight grew its
    calibrated detection limits some 500-fold (x 12326 against x 22): the sample is set aside instead."""
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), 11, 40.0, at=0.3))  # DesRoll, in the steady hover
    other = HOVER.with_name("hover_good_prop_2.BIN")

    def limits(train):
        got = CliRunner().invoke(main, ["log", "--train", str(train), str(other)])
        assert got.exit_code == 0, got.output
        return float(re.search(r"detection limits x ([\d.]+)", got.output).group(1))

    assert limits(bad) == pytest.approx(limits(HOVER), rel=0.05)


def test_the_euler_rate_bound_holds_for_the_exact_kinematics():
    """`euler_rate_bound` against the Euler rates that `body_rates` maps onto random body rates (solved)."""
    from quadfdd.vehicle.kinematics import body_rates, euler_rate_bound

    rng = np.random.default_rng(3)
    for _ in range(200):
        ang = np.array([rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)])
        w = rng.normal(0, 2, 3)  # body rates (r, q, p)
        jac = np.stack([body_rates(ang, e) for e in np.eye(3)], axis=1)  # linear in the Euler rates
        euler = np.linalg.solve(jac, w)
        bound = float(euler_rate_bound(ang[1], np.abs(w).sum()))
        assert max(abs(euler[1]), abs(euler[2])) <= bound * (1 + 1e-9)


def test_a_pitch_beyond_ninety_degrees_is_set_aside_and_a_pitch_of_ninety_kept():
    att, rates = _hover()
    att.values["theta"][[5, 9]] = [math.radians(250.7), -math.pi / 2]
    rates.values["q"][40:50] = -np.pi / 2 / 0.2  # the pitch of -90° at 0.9 s is a motion the rates explain
    sp = SimpleNamespace(source="ATT_SP", t=att.t.copy(), values={"theta_ref": np.zeros_like(att.t),
                                                                  "phi_ref": np.zeros_like(att.t)})
    sp.values["theta_ref"][3] = math.radians(-91.0)
    notes = K.set_aside_damaged(att, rates, sp)
    assert any(n.startswith("ATT: 1 sample(s) with a pitch") for n in notes), notes
    assert any(n.startswith("ATT_SP: 1 sample(s) with a pitch") for n in notes), notes
    assert np.isnan(att.values["theta"][5]) and np.isnan(att.values["phi"][5])
    assert np.isnan(sp.values["theta_ref"][3]) and np.isnan(sp.values["phi_ref"][3])
    assert np.isfinite(np.delete(sp.values["theta_ref"], 3)).all()  # another source: not one message
    assert np.isfinite(att.values["theta"][3])


def test_the_attitude_and_its_setpoint_of_one_message_are_set_aside_together():
    att, rates = _hover()
    sp = SimpleNamespace(source="ATT", t=att.t, values={"theta_ref": np.zeros_like(att.t),
                                                        "phi_ref": np.zeros_like(att.t)})
    sp.values["theta_ref"][12] = math.radians(250.7)  # DesPitch damaged: Roll of the same message is suspect
    att.values["phi"][30] = 1.5  # Roll damaged: DesRoll of the same message is suspect
    notes = K.set_aside_damaged(att, rates, sp)
    assert len(notes) == 2 and all(n.startswith("ATT (the attitude and its setpoint)") for n in notes), notes
    for s in (att, sp):
        assert all(np.isnan(v[[12, 30]]).all() for v in s.values.values())
        assert sum(int(np.isnan(v).sum()) for v in s.values.values()) == 2 * len(s.values)


@pytest.mark.skipif(not HOVER.is_file(), reason="shared logs not present")
def test_a_damaged_pitch_setpoint_in_a_healthy_hover_is_no_loss_of_control(tmp_path):
    bad = tmp_path / "damaged.BIN"
    bad.write_bytes(_damaged_att(HOVER.read_bytes(), 15, 250.66))  # DesPitch
    got = CliRunner().invoke(main, ["log", str(bad)])
    assert "loss of control" not in got.output, got.output
    assert "ATT (the attitude and its setpoint): 1 sample(s) with a pitch or pitch setpoint beyond ±90°" in got.output


def test_missing_rates_hold_no_heading_step_and_warn_nothing():
    """Rates missing (NaN) around a heading step: nothing holds the turn, nothing is set aside there, the check
    goes on after them (an infinite allowance summed over the log disabled it), and no RuntimeWarning (inf - inf)
    reaches the command line's output."""
    import warnings

    att, rates = _hover()
    att.values["psi"][77] = 2.0
    att.values["psi"][120] = 2.5
    rates.values["p"][(rates.t > 7.0) & (rates.t < 8.5)] = np.nan
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bad = _returning(att, rates)
    assert not bad[77] and bad[120]
