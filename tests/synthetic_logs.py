"""Small flight logs with known contents, written in the real formats, for the reader tests.

Every signal is a simple function of time (below), so a test can compute what the reader must return
independently of the reader.
"""

from __future__ import annotations

import numpy as np

from logfile_writers import DataFlashWriter, TlogWriter, ULogWriter, euler_to_quaternion

DURATION = 10.0
START_US = 5_000_000
ARM_AT, TAKEOFF_AT, FAULT_AT = 1.0, 2.0, 6.0
EFFICIENCY = (0.3, 1.0, 1.0, 1.0)


def psi_of(t):
    return 3.0 + 0.2 * t  # passes +pi at t = 0.71 s: the wrapped yaw jumps, the read one must not


def theta_of(t):
    return 0.1 * np.sin(t)


def phi_of(t):
    return -0.05 + 0.02 * t


def rates_of(t):
    """Body rates (p, q, r) in rad/s."""
    t = np.asarray(t, dtype=float)
    return 0.01 * t, np.full_like(t, -0.02), np.full_like(t, 0.2)


def pwm_of(t, motor):
    """PWM (µs) of motor 1..4: linear in time, so linear interpolation reproduces it exactly."""
    return 1200.0 + 50.0 * motor + 20.0 * np.asarray(t, dtype=float)


def battery_of(t):
    return 16.0 - 0.05 * np.asarray(t, dtype=float)


def rpm_of(t, motor):
    return 4000.0 + 100.0 * motor + 30.0 * np.asarray(t, dtype=float)


def _times(rate):
    return np.arange(int(DURATION * rate) + 1) / rate


def nan_at(t, spans) -> bool:
    """Whether `t` lies in one of the closed intervals `spans` [(start, stop), ...] (s)."""
    return any(a - 1e-9 <= t <= b + 1e-9 for a, b in spans)


def write_ulog(path, *, motors="actuator_outputs", esc=False, battery=True, attitude=True, labels=True,
               armed=True, n_outputs=8, fault=True, arming_topic=True, nan_attitude=(), attitude_instance=0,
               label_damage=None):
    """A PX4 ULog: attitude 50 Hz, rates 100 Hz, motors 25 Hz, battery 5 Hz, states as events; the
    attitude quaternion is NaN inside the `nan_attitude` spans [(start, stop), ...] (s) and logged as
    instance (multi_id) `attitude_instance`; `label_damage` {label sample index: (mode, efficiency of
    motor 1)} writes those label samples as a damaged byte would."""
    w = ULogWriter(START_US)
    w.info("sys_name", "PX4")
    w.info("ver_hw", "TEST_BOARD")

    def us(t):
        return int(round(START_US + t * 1e6))

    ids = {}
    if attitude:
        ids["att"] = w.topic("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")],
                             multi_id=attitude_instance)
    ids["rate"] = w.topic("vehicle_angular_velocity", [("uint64_t", "timestamp"), ("float[3]", "xyz")])
    if motors == "actuator_outputs":
        ids["mot"] = w.topic("actuator_outputs", [("uint64_t", "timestamp"), ("uint32_t", "noutputs"),
                                                  (f"float[{n_outputs}]", "output")])
    elif motors == "actuator_motors":
        ids["mot"] = w.topic("actuator_motors", [("uint64_t", "timestamp"), ("float[12]", "control")])
    if battery:
        ids["bat"] = w.topic("battery_status", [("uint64_t", "timestamp"), ("float", "voltage_v")])
    if esc:
        w.format("esc_report", [("uint64_t", "timestamp"), ("int32_t", "esc_rpm"), ("uint8_t", "actuator_function")])
        ids["esc"] = w.topic("esc_status", [("uint64_t", "timestamp"), ("uint8_t", "esc_count"),
                                            ("esc_report[4]", "esc")])
    if arming_topic:
        ids["arm"] = w.topic("actuator_armed", [("uint64_t", "timestamp"), ("bool", "armed")])
    ids["land"] = w.topic("vehicle_land_detected", [("uint64_t", "timestamp"), ("bool", "landed")])
    if labels:
        ids["rfly"] = w.topic("rfly_ctrl_lxl", [("uint64_t", "timestamp"), ("uint32_t", "id"), ("int32_t", "mode"),
                                                ("float[8]", "controls")])

    if arming_topic:  # PX4 publishes some states with timestamp 0 before the logger starts
        w.sample(ids["arm"], 0, False)
    if attitude:
        for t in _times(50):
            q = [np.nan] * 4 if nan_at(t, nan_attitude) else euler_to_quaternion(psi_of(t), theta_of(t), phi_of(t))
            w.sample(ids["att"], us(t), *q)
    for t in _times(100):
        p, q, r = rates_of(t)
        w.sample(ids["rate"], us(t), float(p), float(q), float(r))
    for t in _times(25):
        pwm = [pwm_of(t, m) for m in range(1, 5)]
        if motors == "actuator_outputs":
            w.sample(ids["mot"], us(t), n_outputs, *pwm, *[900.0] * (n_outputs - 4))
        elif motors == "actuator_motors":
            w.sample(ids["mot"], us(t), *[(p - 1000.0) / 1000.0 for p in pwm], *[np.nan] * 8)
    if battery:
        for t in _times(5):
            w.sample(ids["bat"], us(t), float(battery_of(t)))
    if esc:
        for t in _times(10):
            fields = []
            for m in range(1, 5):
                fields += [us(t), int(round(rpm_of(t, m))), 100 + m]
            w.sample(ids["esc"], us(t), 4, *fields)
    if arming_topic:
        w.sample(ids["arm"], us(0.0), False)
        if armed:
            w.sample(ids["arm"], us(ARM_AT), True)
    w.sample(ids["land"], us(0.0), True)
    w.sample(ids["land"], us(TAKEOFF_AT), False)
    if labels:
        for k, t in enumerate(_times(10)):
            active = fault and t >= FAULT_AT
            mode, eff = (label_damage or {}).get(k, (int(active), None))
            effs = list(EFFICIENCY if active else (0.0,) * 4)
            effs[0] = effs[0] if eff is None else eff
            w.sample(ids["rfly"], us(t), 123450 if active else 0, mode, *effs, 0.0, 0.0, 0.0, 0.0)
    w.write(path)
    return path


RC3_MIN, RC3_MAX = 1100.0, 1900.0
#: SERVO1 drives motor 2 and SERVO2 motor 1: the reader must follow SERVOn_FUNCTION
SERVO_OF_MOTOR = {1: 2, 2: 1, 3: 3, 4: 4}


def yaw_deg_of(t):
    """ArduPilot logs yaw in 0..360°: this one passes 360 -> 0 at t = 2.5 s."""
    return (350.0 + 4.0 * np.asarray(t, dtype=float)) % 360.0


#: attitude messages of older or leaner ArduPilot logs, as ArduCopter defines them (angles ×100 in c/C)
OLD_ATTITUDE = {
    "NKF1": ("QccCfffffffccc", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ"),  # EKF2, ArduCopter 3.4
    "XKF1": ("QBccCfffffffccce", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH"),  # EKF3
    "AHR2": ("QccCfLLffff", "TimeUS,Roll,Pitch,Yaw,Alt,Lat,Lng,Q1,Q2,Q3,Q4"),
}


def write_dataflash(path, *, rcou=True, armed=True, nan_attitude=(), attitude="ATT", battery="BAT"):
    """An ArduPilot DataFlash log: ATT, RATE, RCOU at 10 Hz, BAT at 5 Hz, EV and PARM; ATT's Roll, Pitch
    and Yaw are NaN inside the `nan_attitude` spans [(start, stop), ...] (s). `attitude` "NKF1", "XKF1" or
    "AHR2" logs that message instead of ATT; `battery` "CURR" logs ArduCopter 3.4's CURR (Volt in
    centivolts, int16) instead of BAT."""
    w = DataFlashWriter()
    w.define("PARM", "QNf", "TimeUS,Name,Value")
    if attitude == "ATT":
        w.define("ATT", "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
    else:
        w.define(attitude, *OLD_ATTITUDE[attitude])
    w.define("RATE", "Qffffff", "TimeUS,RDes,R,PDes,P,YDes,Y")
    w.define("RCOU", "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)))
    if battery == "BAT":
        w.define("BAT", "QBff", "TimeUS,Instance,Volt,Curr")
    else:
        w.define("CURR", "QhhhHfh", "TimeUS,Throt,Volt,Curr,Vcc,CurrTot,Volt2")
    w.define("EV", "QB", "TimeUS,Id")
    t0 = 40_000_000
    for name, value in (("MOT_PWM_MIN", 0.0), ("MOT_PWM_MAX", 0.0), ("RC3_MIN", RC3_MIN), ("RC3_MAX", RC3_MAX)):
        w.message("PARM", t0, name, value)
    for motor, servo in SERVO_OF_MOTOR.items():
        w.message("PARM", t0, f"SERVO{servo}_FUNCTION", float(32 + motor))

    def us(t):
        return int(round(t0 + t * 1e6))

    if armed:
        w.message("EV", us(ARM_AT), 10)
    w.message("EV", us(TAKEOFF_AT), 28)
    for t in _times(10):
        p, q, r = rates_of(t)
        nan = np.nan if nan_at(t, nan_attitude) else 0.0
        roll, pitch, yaw = float(np.degrees(phi_of(t))), float(np.degrees(theta_of(t))), float(yaw_deg_of(t))
        if attitude == "ATT":
            w.message("ATT", us(t), 0.0, roll + nan, 0.0, pitch + nan, 0.0, yaw + nan)
        else:
            centi = [int(round(a * 100)) for a in (roll, pitch, yaw)]
            rest = {"NKF1": [0.0] * 7 + [0] * 3, "XKF1": [0.0] * 7 + [0] * 3 + [0],
                    "AHR2": [0.0, 0, 0, 1.0, 0.0, 0.0, 0.0]}[attitude]
            w.message(attitude, us(t), *([0] if attitude == "XKF1" else []), *centi, *rest)
        w.message("RATE", us(t), 0.0, float(np.degrees(p)), 0.0, float(np.degrees(q)), 0.0, float(np.degrees(r)))
        if rcou:
            channels = [0] * 14
            for motor, servo in SERVO_OF_MOTOR.items():
                channels[servo - 1] = int(round(pwm_of(t, motor)))
            w.message("RCOU", us(t), *channels)
    for t in _times(5):
        if battery == "BAT":
            w.message("BAT", us(t), 0, float(battery_of(t)), 5.0)
        else:
            w.message("CURR", us(t), 500, int(round(battery_of(t) * 100)), 500, 5000, 0.0, 0)
    w.write(path)
    return path


def setpoint_of(t):
    """(psi_ref, theta_ref, phi_ref) (rad) sent in ATTITUDE_TARGET: yaw passes +pi like psi_of."""
    return psi_of(t) + 0.1, theta_of(t) - 0.01, phi_of(t) + 0.02


def write_tlog(path, *, setpoint=False, mav_type=None):
    """A MAVLink telemetry log: HEARTBEAT 2 Hz (armed from ARM_AT; of a quadrotor, or MAV_TYPE `mav_type`),
    SYS_STATUS 5 Hz, SERVO_OUTPUT_RAW and ATTITUDE 20 Hz, and ATTITUDE_TARGET 20 Hz with `setpoint`."""
    w = TlogWriter()
    mav, ml = w.mav, w.mavlink
    for t in _times(20):
        if round(t * 20) % 10 == 0:
            base = ml.MAV_MODE_FLAG_SAFETY_ARMED if t >= ARM_AT else 0
            kind = ml.MAV_TYPE_QUADROTOR if mav_type is None else mav_type
            w.add(t, mav.heartbeat_encode(kind, ml.MAV_AUTOPILOT_PX4, base, 0, 4))
        if round(t * 20) % 4 == 0:
            w.add(t, mav.sys_status_encode(0, 0, 0, 500, int(round(battery_of(t) * 1000)), -1, -1, 0, 0, 0, 0, 0, 0))
        pwm = [int(round(pwm_of(t, m))) for m in range(1, 5)]
        w.add(t, mav.servo_output_raw_encode(int(t * 1e6), 0, *pwm, 0, 0, 0, 0))
        p, q, r = rates_of(t)
        w.add(t, mav.attitude_encode(int(round(t * 1000)), float(phi_of(t)), float(theta_of(t)),
                                     float(np.arctan2(np.sin(psi_of(t)), np.cos(psi_of(t)))),
                                     float(p), float(q), float(r)))
        if setpoint:
            q_ref = [float(v) for v in euler_to_quaternion(*setpoint_of(t))]
            w.add(t, mav.attitude_target_encode(int(round(t * 1000)), 0, q_ref, 0.0, 0.0, 0.0, 0.5))
    w.write(path)
    return path
