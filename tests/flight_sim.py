"""A hovering quad-X with noise and an optional motor loss of effectiveness, as signals and as small
PX4 ULog files (written with `logfile_writers.ULogWriter`) and MAVLink messages.

The "physics" is deliberately simple and independent of the pipeline: attitude errors are AR(1)
noise; the attitude loop's torque demand is -K·error; the mixer of quad X (PX4 order) turns
throttle and torque demands into motor commands u_i. A motor that keeps a share `eff` of its
effectiveness after `fault_at` needs the command u_1 / eff for the same thrust, and the vehicle
tilts towards that motor (roll and pitch errors grow) while the loop compensates.
"""

from __future__ import annotations

import numpy as np

from logfile_writers import ULogWriter, euler_to_quaternion

RATE = 50.0
HOVER = 0.5
BATTERY = 16.0
#: quad-X mixer (PX4 order: front-right, rear-left, front-left, rear-right): rows motors, columns
#: (roll, pitch, yaw) torque demand; a positive roll demand raises the left motors
MIXER = np.array([[-1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0], [-1.0, -1.0, -1.0]]) * 0.25


def hover_signals(seed: int, duration: float = 40.0, fault_at: float | None = None, eff: float = 0.5,
                  rate: float = RATE) -> dict:
    """Arrays t, psi, theta, phi, refs, rates p q r, commands u (n, 4), battery, fault mode."""
    rng = np.random.default_rng(seed)
    n = int(duration * rate) + 1
    t = np.arange(n) / rate
    err = np.zeros((n, 3))  # roll, pitch, yaw errors
    for k in range(1, n):
        err[k] = 0.9 * err[k - 1] + rng.normal(0.0, 0.004, 3)
    faulty = np.zeros(n, bool) if fault_at is None else t >= fault_at
    # the weak front-right motor tilts the vehicle towards it: roll right (+), pitch down (nose, -)
    err[faulty, 0] += 0.05
    err[faulty, 1] -= 0.05
    demand = -2.0 * err
    u = HOVER + demand @ MIXER.T + rng.normal(0.0, 0.003, (n, 4))
    u[faulty, 0] = u[faulty, 0] / eff
    u = np.clip(u, 0.0, 1.0)
    heading = 0.3 + 0.01 * t  # the pilot turns slowly; the setpoint follows
    refs = np.column_stack([heading, 0.02 * np.sin(0.2 * t), 0.02 * np.cos(0.2 * t)])  # yaw, pitch, roll
    phi, theta, psi = refs[:, 2] + err[:, 0], refs[:, 1] + err[:, 1], refs[:, 0] + err[:, 2]
    rates = np.gradient(np.column_stack([phi, theta, psi]), t, axis=0)
    return {"t": t, "psi": psi, "theta": theta, "phi": phi, "refs": refs, "p": rates[:, 0], "q": rates[:, 1],
            "r": rates[:, 2], "u": u, "battery": np.full(n, BATTERY), "fault": faulty}


def write_hover_ulog(path, seed: int, duration: float = 40.0, fault_at: float | None = None, eff: float = 0.5,
                     armed: bool = True, attitude: bool = True, labels: bool = True):
    """A PX4 ULog of `hover_signals`: attitude, setpoint, rates, actuator_motors and battery at 50 Hz,
    armed and airborne from the start, RflyMAD labels (motor 1 at `eff` from `fault_at`)."""
    s = hover_signals(seed, duration, fault_at, eff)
    start = 2_000_000
    w = ULogWriter(start)
    w.info("sys_name", "PX4")
    ids = {}
    if attitude:
        ids["att"] = w.topic("vehicle_attitude", [("uint64_t", "timestamp"), ("float[4]", "q")])
    ids["sp"] = w.topic("vehicle_attitude_setpoint", [("uint64_t", "timestamp"), ("float", "roll_body"),
                                                      ("float", "pitch_body"), ("float", "yaw_body")])
    ids["rate"] = w.topic("vehicle_angular_velocity", [("uint64_t", "timestamp"), ("float[3]", "xyz")])
    ids["mot"] = w.topic("actuator_motors", [("uint64_t", "timestamp"), ("float[12]", "control")])
    ids["bat"] = w.topic("battery_status", [("uint64_t", "timestamp"), ("float", "voltage_v")])
    ids["arm"] = w.topic("actuator_armed", [("uint64_t", "timestamp"), ("bool", "armed")])
    if labels:
        ids["rfly"] = w.topic("rfly_ctrl_lxl", [("uint64_t", "timestamp"), ("uint32_t", "id"), ("int32_t", "mode"),
                                                ("float[8]", "controls")])
    w.sample(ids["arm"], start, armed)
    for k, t in enumerate(s["t"]):
        us = int(round(start + t * 1e6))
        if attitude:
            w.sample(ids["att"], us, *euler_to_quaternion(s["psi"][k], s["theta"][k], s["phi"][k]))
        w.sample(ids["sp"], us, s["refs"][k, 2], s["refs"][k, 1], s["refs"][k, 0])
        w.sample(ids["rate"], us, s["p"][k], s["q"][k], s["r"][k])
        w.sample(ids["mot"], us, *s["u"][k], *[np.nan] * 8)
        if k % 10 == 0:
            w.sample(ids["bat"], us, BATTERY)
            if labels:
                on = bool(s["fault"][k])
                w.sample(ids["rfly"], us, 123450 if on else 0, int(on), *((eff, 1.0, 1.0, 1.0) if on else (0.0,) * 4),
                         0.0, 0.0, 0.0, 0.0)
    w.write(path)
    return path


def model_and_faulty(folder, duration: float = 60.0, fault_at: float = 40.0):
    """A `FlightFDD` fitted on one healthy hover ULog (seed 2) and a faulty one (seed 1, motor 1 from
    `fault_at`) read at the model's rate, both written into `folder`: the fixture of the scorer's tests."""
    from quadfdd.flight.model import FlightFDD
    from quadfdd.logs.read import read_log

    model = FlightFDD().fit([read_log(write_hover_ulog(folder / "healthy.ulg", 2, duration=duration))])
    faulty = read_log(write_hover_ulog(folder / "faulty.ulg", 1, duration=duration, fault_at=fault_at),
                      rate_hz=model.rate_hz_)
    return model, faulty


def hover_frame(seed: int, duration: float, fault_at: float | None = None, eff: float = 0.5):
    """`hover_signals` as the frame of a flight log (armed, airborne), for `quadfdd.mavlink.replay`."""
    import pandas as pd

    s = hover_signals(seed, duration, fault_at, eff)
    frame = {"t": s["t"], "psi": s["psi"], "theta": s["theta"], "phi": s["phi"], "r": s["r"],
             "q": s["q"], "p": s["p"]}
    frame.update({f"V{i + 1}": s["u"][:, i] * s["battery"] for i in range(4)})
    frame.update({"psi_ref": s["refs"][:, 0], "theta_ref": s["refs"][:, 1], "phi_ref": s["refs"][:, 2],
                  "battery_v": s["battery"], "armed": True})
    return pd.DataFrame(frame)


def mavlink_rounds(seed: int, duration: float, fault_at: float | None = None, eff: float = 0.5):
    """Per sample k, the MAVLink messages an autopilot would send for `hover_signals` (HEARTBEAT armed
    once a second, SYS_STATUS, SERVO_OUTPUT_RAW, ATTITUDE_TARGET, ATTITUDE), by the product's replay
    (`quadfdd.mavlink.replay.frame_rounds`); time_boot_ms is the signals' time."""
    from quadfdd.mavlink.replay import MAV_AUTOPILOT_PX4, frame_rounds

    return [msgs for _, msgs in frame_rounds(hover_frame(seed, duration, fault_at, eff), 4,
                                             autopilot=MAV_AUTOPILOT_PX4)]
