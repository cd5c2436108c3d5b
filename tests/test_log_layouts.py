"""The DataFlash reader follows the message layouts of every ArduCopter release since 3.4: a shared
4.1.3 log rewritten message by message into each release's layout of BAT/CURR, IMU and RCOU reads to
the same signals.

The layouts are those of ArduPilot's LogStructure history (libraries/DataFlash/LogStructure.h up to 3.6,
libraries/AP_Logger and AP_BattMonitor/LogStructure.h since 4.0): 3.4 logs the battery as CURR
(Qfff TimeUS,Volt,Curr,CurrTot); 3.5 and 3.6 as BAT without an instance field (BAT2 is the second
battery), 3.6 adding EnrgTot; 4.0 adds Instance, 4.1 RemPct, 4.4 renames it Inst and adds H, SH. IMU has
no instance field before 4.0 (IMU2 is the second); RCOU's channels were signed (h) in 3.4."""

from __future__ import annotations

import numpy as np
import pytest

from dataflash_edit import DataFlashLog
from quadfdd.core import schema
from quadfdd.logs.read import read_log
from shared_data import DATA

pytest.importorskip("pymavlink")

SHARED = DATA / "ardupilot_cutprop" / "hover_good_prop_1.BIN"
pytestmark = pytest.mark.skipif(not SHARED.is_file(), reason="shared ArduPilot logs not present")

BATTERY = {  # release -> (message, format, columns)
    "3.4": ("CURR", "Qfff", "TimeUS,Volt,Curr,CurrTot"),
    "3.5": ("BAT", "Qffffcf", "TimeUS,Volt,VoltR,Curr,CurrTot,Temp,Res"),
    "3.6": ("BAT", "Qfffffcf", "TimeUS,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res"),
    "4.0": ("BAT", "QBfffffcf", "TimeUS,Instance,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res"),
    "4.1": ("BAT", "QBfffffcfB", "TimeUS,Instance,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct"),
    "4.4": ("BAT", "QBfffffcfBBB", "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH"),
}
IMU = {
    "3.4": ("QffffffIIfBB", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp,GyHlt,AcHlt"),
    "3.6": ("QffffffIIfBBHH", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,ErrG,ErrA,Temp,GyHlt,AcHlt,GHz,AHz"),
    "4.1": ("QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz"),
}


@pytest.fixture(scope="module")
def original():
    return read_log(SHARED)


def _written(tmp_path, name, edit):
    log = DataFlashLog(SHARED.read_bytes())
    edit(log)
    path = tmp_path / name
    path.write_bytes(log.to_bytes())
    return read_log(path)


@pytest.mark.parametrize("release", sorted(BATTERY))
def test_the_battery_of_every_release_layout_is_read(tmp_path, original, release):
    message, fmt, columns = BATTERY[release]

    def edit(log):
        log.redefine("BAT", fmt, columns, rename=message)
        if "Inst" in columns.split(",") or "Instance" in columns.split(","):
            key = "Inst" if "Inst" in columns.split(",") else "Instance"
            # a second battery at half the voltage, interleaved: the reader keeps instance 0
            extra = [dict(v, **{key: 1, "Volt": v["Volt"] / 2}) for v in log.values("BAT")]
            log.insert_after("BAT", extra)

    log = _written(tmp_path, f"bat_{release}.BIN", edit)
    assert log.meta["topics_used"]["battery"] == message
    np.testing.assert_array_equal(log.frame[schema.BATTERY_V], original.frame[schema.BATTERY_V])
    for c in schema.voltages(4):
        np.testing.assert_array_equal(log.frame[c], original.frame[c])


@pytest.mark.parametrize("release", sorted(IMU))
def test_the_gyro_of_every_release_layout_is_read_without_rate(tmp_path, release):
    fmt, columns = IMU[release]

    def edit(log, keep_layout=False):
        log.edit("RATE", lambda m: None)
        if not keep_layout:
            log.edit("IMU", lambda m: m if m["I"] == 0 else None)  # instance 1 is IMU2 in these layouts
            log.redefine("IMU", fmt, columns)

    reference = _written(tmp_path, "imu_ref.BIN", lambda log: edit(log, keep_layout=True))
    log = _written(tmp_path, f"imu_{release}.BIN", edit)
    assert log.meta["topics_used"]["rates"] == "IMU"
    for c in schema.BODY_RATES:
        np.testing.assert_array_equal(log.frame[c], reference.frame[c])


def test_signed_motor_channels_of_3_4_are_read(tmp_path, original):
    log = _written(tmp_path, "rcou_3_4.BIN", lambda log: log.redefine(
        "RCOU", "Q" + "h" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15))))
    for c in schema.voltages(4):
        np.testing.assert_array_equal(log.frame[c], original.frame[c])
