"""Long flight logs for the scale test and benchmark: the signals of `synthetic_logs` at a high rate for
a long time, written with the suite's own writers (`logfile_writers`), about `megabytes` large.

The shared real logs are 1-3 MB; these are made about ten times larger."""

from __future__ import annotations

import numpy as np

import synthetic_logs as syn
from logfile_writers import DataFlashWriter, TlogWriter, ULogWriter, euler_to_quaternion

#: bytes one sample instant takes in each writer's output (measured on these writers), to size the logs
BYTES_PER_INSTANT = {"tlog": 8 + 40 + 8 + 49, "ulog": 2 * 35 + 31, "dataflash": 29 + 31 + 33}


def instants(fmt: str, megabytes: float, rate: float) -> np.ndarray:
    n = int(megabytes * 1e6 / BYTES_PER_INSTANT[fmt])
    return np.arange(n) / rate


def write_long_tlog(path, megabytes: float = 25.0, rate: float = 1000.0):
    """ATTITUDE and SERVO_OUTPUT_RAW at `rate`, HEARTBEAT at 2 Hz, SYS_STATUS at 5 Hz."""
    w = TlogWriter()
    mav, ml = w.mav, w.mavlink
    for k, t in enumerate(instants("tlog", megabytes, rate)):
        if k % int(rate / 2) == 0:
            w.add(t, mav.heartbeat_encode(ml.MAV_TYPE_QUADROTOR, ml.MAV_AUTOPILOT_PX4, ml.MAV_MODE_FLAG_SAFETY_ARMED, 0, 4))
        if k % int(rate / 5) == 0:
            w.add(t, mav.sys_status_encode(0, 0, 0, 500, 15000, -1, -1, 0, 0, 0, 0, 0, 0))
        pwm = [1500 + m for m in range(4)]
        w.add(t, mav.servo_output_raw_encode(int(t * 1e6) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0))
        w.add(t, mav.attitude_encode(int(t * 1000) & 0xFFFFFFFF, float(syn.phi_of(t % 10)), float(syn.theta_of(t)),
                                     0.5, 0.01, -0.02, 0.2))
    w.write(path)
    return path


def write_long_ulog(path, megabytes: float = 25.0, rate: float = 1000.0):
    """vehicle_attitude, vehicle_angular_velocity and actuator_motors at `rate`, battery at 5 Hz."""
    w = ULogWriter(syn.START_US)
    att = w.topic("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")])
    rate_id = w.topic("vehicle_angular_velocity", [("uint64_t", "timestamp"), ("float[3]", "xyz")])
    mot = w.topic("actuator_motors", [("uint64_t", "timestamp"), ("float[4]", "control")])
    bat = w.topic("battery_status", [("uint64_t", "timestamp"), ("float", "voltage_v")])
    q = euler_to_quaternion(0.5, 0.05, -0.02)
    for k, t in enumerate(instants("ulog", megabytes, rate)):
        us = int(syn.START_US + t * 1e6)
        w.sample(att, us, *q)
        w.sample(rate_id, us, 0.01, -0.02, 0.2)
        w.sample(mot, us, 0.5, 0.51, 0.52, 0.53)
        if k % int(rate / 5) == 0:
            w.sample(bat, us, 15.0)
    w.write(path)
    return path


def write_long_dataflash(path, megabytes: float = 25.0, rate: float = 400.0):
    """ATT, RATE and RCOU at `rate`, BAT at 5 Hz."""
    w = DataFlashWriter()
    w.define("ATT", "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
    w.define("RATE", "Qffffff", "TimeUS,RDes,R,PDes,P,YDes,Y")
    w.define("RCOU", "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)))
    w.define("BAT", "QBff", "TimeUS,Instance,Volt,Curr")
    for k, t in enumerate(instants("dataflash", megabytes, rate)):
        us = int(40_000_000 + t * 1e6)
        w.message("ATT", us, 0.0, 1.0, 0.0, 2.0, 0.0, 30.0)
        w.message("RATE", us, 0.0, 0.5, 0.0, -1.0, 0.0, 10.0)
        w.message("RCOU", us, 1500, 1510, 1520, 1530, *[0] * 10)
        if k % int(rate / 5) == 0:
            w.message("BAT", us, 0, 15.0, 5.0)
    w.write(path)
    return path


WRITERS = {"tlog": write_long_tlog, "ulog": write_long_ulog, "dataflash": write_long_dataflash}
SUFFIX = {"tlog": ".tlog", "ulog": ".ulg", "dataflash": ".BIN"}
