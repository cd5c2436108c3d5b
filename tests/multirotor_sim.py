"""A hovering ArduPilot multirotor of any motor count, with noise and an optional weak or stopped motor,
written as a DataFlash log (`logfile_writers.DataFlashWriter`) with its FRAME_CLASS / FRAME_TYPE and
SERVOn_FUNCTION parameters.

The "physics" is that of `flight_sim`, independent of the pipeline: AR(1) attitude errors, the loop's
torque demand -K·error, and ArduPilot's own mixer (AP_MotorsMatrix: motor i's command is throttle +
roll·cos(angle + 90°) + pitch·cos(angle) + yaw·yaw_factor, from its table of arm angles and yaw
factors, given here as ArduPilot writes them). A motor that keeps a share `eff` of its effectiveness
after `fault_at` needs the command u / eff for the same thrust (saturating at 1: a stopped motor is
pinned at its maximum) and tilts the vehicle towards its arm while the loop compensates.
"""

from __future__ import annotations

import numpy as np

from logfile_writers import DataFlashWriter

RATE = 50.0
HOVER = 0.5
BATTERY = 16.0
CW, CCW = -1, 1
#: ArduPilot's AP_MotorsMatrix.cpp tables: (FRAME_CLASS, FRAME_TYPE) -> (arm angle deg, yaw factor) per motor
FRAMES = {
    (1, 1): ((45, CCW), (-135, CCW), (-45, CW), (135, CW)),
    (2, 1): ((90, CW), (-90, CCW), (-30, CW), (150, CCW), (30, CCW), (-150, CW)),
    (3, 1): ((22.5, CW), (-157.5, CW), (67.5, CCW), (157.5, CCW), (-22.5, CCW), (-112.5, CCW), (-67.5, CW),
             (112.5, CW)),
}


def mixer(frame) -> np.ndarray:
    """ArduPilot's factors of `frame`: rows motors, columns (roll, pitch, yaw)."""
    table = FRAMES[frame]
    a = np.radians([m[0] for m in table])
    return np.column_stack([np.cos(a + np.pi / 2), np.cos(a), [m[1] for m in table]])


def hover_signals(seed: int, frame=(2, 1), duration: float = 60.0, fault_at: float | None = None,
                  motor: int = 5, eff: float = 0.5) -> dict:
    """Arrays t, angles (phi, theta, psi), rates (p, q, r), commands u (n, motors), the fault mask."""
    rng = np.random.default_rng(seed)
    mix = mixer(frame)
    n = int(duration * RATE) + 1
    t = np.arange(n) / RATE
    err = np.zeros((n, 3))
    for k in range(1, n):
        err[k] = 0.9 * err[k - 1] + rng.normal(0.0, 0.004, 3)
    faulty = np.zeros(n, bool) if fault_at is None else t >= fault_at
    angle = np.radians(FRAMES[frame][motor - 1][0])
    err[faulty, 0] += 0.05 * np.sin(angle)  # a weak motor on the right rolls the vehicle right
    err[faulty, 1] -= 0.05 * np.cos(angle)  # one in front pitches the nose down
    u = HOVER + (-2.0 * err) @ mix.T * 0.25 + rng.normal(0.0, 0.003, (n, len(mix)))
    u[faulty, motor - 1] = u[faulty, motor - 1] / max(eff, 1e-9)
    u = np.clip(u, 0.0, 1.0)
    refs = np.column_stack([0.02 * np.cos(0.2 * t), 0.02 * np.sin(0.2 * t), 0.3 + 0.01 * t])  # roll, pitch, yaw
    angles = refs + err
    rates = np.gradient(angles, t, axis=0)
    return {"t": t, "angles": angles, "refs": refs, "rates": rates, "u": u, "fault": faulty}


def write_dataflash(path, seed: int, frame=(2, 1), duration: float = 60.0, fault_at: float | None = None,
                    motor: int = 5, eff: float = 0.5, params: dict | None = None):
    """The DataFlash log of `hover_signals`: ATT, RATE, RCOU, BAT at 50 Hz, armed and airborne from the
    start; PARM FRAME_CLASS, FRAME_TYPE, SERVOn_FUNCTION 33 + i on output n = i + 1, MOT_PWM_MIN/MAX
    1000/2000 (and `params`, which replace or add)."""
    s = hover_signals(seed, frame, duration, fault_at, motor, eff)
    n_motors = s["u"].shape[1]
    w = DataFlashWriter()
    w.define("PARM", "QNf", "TimeUS,Name,Value")
    w.define("ATT", "Qffffff", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
    w.define("RATE", "Qffffff", "TimeUS,RDes,R,PDes,P,YDes,Y")
    w.define("RCOU", "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)))
    w.define("BAT", "QBfffffcfB", "TimeUS,Instance,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct")
    w.define("EV", "QB", "TimeUS,Id")
    t0 = 30_000_000
    settings = {"FRAME_CLASS": frame[0], "FRAME_TYPE": frame[1], "MOT_PWM_MIN": 1000, "MOT_PWM_MAX": 2000,
                **{f"SERVO{i + 1}_FUNCTION": 33 + i for i in range(n_motors)}, **(params or {})}
    for name, value in settings.items():
        w.message("PARM", t0, name, float(value))
    w.message("EV", t0, 10)  # armed
    w.message("EV", t0 + 1, 28)  # airborne
    for k, t in enumerate(s["t"]):
        us = int(round(t0 + 1000 + t * 1e6))
        roll, pitch, yaw = np.degrees(s["angles"][k])
        droll, dpitch, dyaw = np.degrees(s["refs"][k])
        w.message("ATT", us, float(droll), float(roll), float(dpitch), float(pitch), float(dyaw), float(yaw))
        p, q, r = np.degrees(s["rates"][k])
        w.message("RATE", us, 0.0, float(p), 0.0, float(q), 0.0, float(r))
        pwm = [int(round(1000 + 1000 * v)) for v in s["u"][k]] + [0] * (14 - n_motors)
        w.message("RCOU", us, *pwm)
        if k % 5 == 0:
            w.message("BAT", us, 0, BATTERY, BATTERY, 10.0, 0.0, 0.0, 0, 0.01, 90)
    w.write(path)
    return path
