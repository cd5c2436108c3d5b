"""Which vehicle a flight log's own parameters describe: ArduPilot's FRAME_CLASS / FRAME_TYPE and the
MAVLink vehicle types (MAV_TYPE: PX4's parameter, a HEARTBEAT's ``type``) to a kind of vehicle and, for
a multirotor whose motor order is known, its `Airframe`.

Only multirotors are scored; a helicopter, a plane, a VTOL, a rover or a boat is named and refused
(`VehicleKind.refusal`), and so is a multirotor frame without a motor table here (V, H, Y6, tricopter...).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.vehicle.airframe import ARDUPILOT_MATRICES, NOMINAL_INERTIA, Airframe, airframe_preset

#: ArduPilot's FRAME_CLASS values (AP_Motors_Class.h, motor_frame_class): (name, kind of vehicle)
FRAME_CLASSES = {
    0: ("undefined", None), 1: ("quad", "multirotor"), 2: ("hexa", "multirotor"), 3: ("octa", "multirotor"),
    4: ("octaquad", "multirotor"), 5: ("Y6", "multirotor"), 6: ("heli", "helicopter"), 7: ("tri", "multirotor"),
    8: ("singlecopter", "single-rotor vehicle"), 9: ("coaxcopter", "coaxial helicopter"),
    10: ("bicopter", "multirotor"), 11: ("heli dual", "helicopter"), 12: ("dodecahexa", "multirotor"),
    13: ("heliquad", "helicopter"), 14: ("deca", "multirotor"), 15: ("scripting matrix", "multirotor"),
    16: ("6DoF scripting", "multirotor"), 17: ("dynamic scripting matrix", "multirotor"),
}
#: ArduPilot's FRAME_TYPE values (motor_frame_type)
FRAME_TYPES = {0: "plus", 1: "X", 2: "V", 3: "H", 4: "V-tail", 5: "A-tail", 10: "Y6B", 11: "Y6F",
               12: "BetaFlight X", 13: "DJI X", 14: "clockwise X", 15: "I", 18: "BetaFlight X reversed",
               19: "Y4"}
#: MAVLink MAV_TYPE (common.xml) -> (name, kind of vehicle, number of motors of a multirotor)
MAV_TYPES = {
    1: ("fixed wing", "plane", None), 2: ("quadrotor", "multirotor", 4), 3: ("coaxial", "coaxial helicopter", None),
    4: ("helicopter", "helicopter", None), 7: ("airship", "airship", None), 8: ("free balloon", "balloon", None),
    9: ("rocket", "rocket", None), 10: ("ground rover", "rover", None), 11: ("surface boat", "boat", None),
    12: ("submarine", "submarine", None), 13: ("hexarotor", "multirotor", 6), 14: ("octorotor", "multirotor", 8),
    15: ("tricopter", "multirotor", 3), 16: ("flapping wing", "plane", None), 17: ("kite", "kite", None),
    19: ("VTOL tailsitter duorotor", "VTOL", None), 20: ("VTOL tailsitter quadrotor", "VTOL", None),
    21: ("VTOL tiltrotor", "VTOL", None), 22: ("VTOL fixed-rotor", "VTOL", None),
    23: ("VTOL tailsitter", "VTOL", None), 24: ("VTOL tiltwing", "VTOL", None), 25: ("VTOL", "VTOL", None),
    28: ("parafoil", "parafoil", None), 29: ("dodecarotor", "multirotor", 12), 35: ("decarotor", "multirotor", 10),
}
#: the X frame of each motor count, ArduPilot's motor order (a HEARTBEAT tells the count, not the type)
ARDUPILOT_X = {4: "quad-x", 6: "hexa-x", 8: "octo-x"}


@dataclass(frozen=True)
class VehicleKind:
    """What a log says the vehicle is.

    Attributes
    ----------
    kind : str or None
        ``"multirotor"``, ``"helicopter"``, ``"plane"``, ``"VTOL"``, ``"rover"``, ...; None when the log
        does not say.
    airframe : Airframe or None
        The motor layout, for a multirotor whose motor order is known.
    evidence : str
        Where it was read, in words (``"FRAME_CLASS 2 (hexa), FRAME_TYPE 1 (X)"``).
    n_motors : int or None
        The number of motors the log says the vehicle has, when it does.
    conflict : str or None
        Why the log's own facts disagree about the vehicle (then it is not scored).
    """

    kind: str | None
    airframe: Airframe | None
    evidence: str
    n_motors: int | None = None
    conflict: str | None = None

    @property
    def motors_to_read(self) -> int:
        """The motor outputs a reader takes for this vehicle: its own, else four."""
        return self.airframe.n_motors if self.airframe is not None else self.n_motors or 4

    @property
    def refusal(self) -> str | None:
        """Why a log of this vehicle cannot be scored, or None."""
        if self.conflict:
            return self.conflict
        if self.kind is None or (self.kind == "multirotor" and self.airframe is not None):
            return None
        if self.kind == "multirotor":
            return (f"it is a multirotor whose motor layout is not known here ({self.evidence}); the motor "
                    "layouts known are those of --airframe")
        return f"it is a {self.kind} ({self.evidence}), not a multirotor: only multirotors are scored"


UNKNOWN = VehicleKind(None, None, "the log names no vehicle type")


def ardupilot_kind(frame_class, frame_type) -> VehicleKind:
    """The vehicle of ArduCopter's FRAME_CLASS / FRAME_TYPE parameters."""
    cls, typ = int(frame_class), None if frame_type is None else int(frame_type)
    name, kind = FRAME_CLASSES.get(cls, (f"class {cls}", "vehicle of an unknown frame class"))
    evidence = f"FRAME_CLASS {cls} ({name})"
    if kind == "multirotor" and typ is not None:
        evidence += f", FRAME_TYPE {typ} ({FRAME_TYPES.get(typ, 'unknown type')})"
    if kind is None:
        return VehicleKind(None, None, evidence)
    entry = ARDUPILOT_MATRICES.get((cls, 1 if typ is None else typ)) if kind == "multirotor" else None
    airframe = airframe_preset(entry[0]) if entry else None
    return VehicleKind(kind, airframe, evidence, None if airframe is None else airframe.n_motors)


def mav_type_kind(mav_type, source: str, ardupilot_order: bool = False) -> VehicleKind:
    """The vehicle of a MAVLink MAV_TYPE read from `source` ("MAV_TYPE parameter", "HEARTBEAT type").

    A quadrotor is quad-x (PX4's and ArduPilot's motor 1 front-right); a hexa- or octorotor takes
    ArduPilot's X order only with `ardupilot_order` (PX4 numbers their motors otherwise), else its
    layout is unknown here.
    """
    value = int(mav_type)
    name, kind, n = MAV_TYPES.get(value, (f"type {value}", None, None))
    evidence = f"{source} {value} ({name})"
    if kind is None:
        return VehicleKind(None, None, evidence)
    preset = "quad-x" if n == 4 else ARDUPILOT_X.get(n) if ardupilot_order else None
    return VehicleKind(kind, airframe_preset(preset) if preset else None, evidence, n)


#: ArduPilot firmware names (the first MSG of a log: "ArduCopter V4.1.3 (2fb939a1)") -> kind of vehicle
FIRMWARES = (("ArduCopter", "copter"), ("APM:Copter", "copter"), ("ArduPlane", "plane"), ("APM:Plane", "plane"),
             ("ArduRover", "rover"), ("APM:Rover", "rover"), ("APMrover2", "rover"), ("ArduSub", "submarine"),
             ("AntennaTracker", "antenna tracker"), ("Blimp", "blimp"))
#: SERVOn_FUNCTION values of ArduPilot's motors 1..8 (33..40) and 9..12 (82..85)
MOTOR_FUNCTIONS = {**{33 + i: i + 1 for i in range(8)}, **{82 + i: i + 9 for i in range(4)}}


def ardupilot_motor_outputs(params: dict) -> dict[int, int]:
    """{motor: output channel} of the SERVOn_FUNCTION parameters that assign a motor (the first channel
    of each)."""
    out = {}
    for key, value in sorted(params.items(), key=lambda kv: _servo_number(kv[0]) or 0):
        n = _servo_number(key)
        if n is not None and int(value) in MOTOR_FUNCTIONS:
            out.setdefault(MOTOR_FUNCTIONS[int(value)], n)
    return out


def _servo_number(key: str):
    if key.startswith("SERVO") and key.endswith("_FUNCTION") and key[5:-9].isdigit():
        return int(key[5:-9])
    return None


def ardupilot_vehicle(params: dict, messages=(), damaged=()) -> VehicleKind:
    """The vehicle of an ArduPilot log, from its firmware (`messages`, the MSG texts), its FRAME_CLASS /
    FRAME_TYPE (Copter's meaning: Rover's FRAME_CLASS numbers rovers and boats) and the motors its
    SERVOn_FUNCTION parameters drive; `damaged`: the parameters the log holds but not as a number (a
    FRAME_CLASS among them is a damaged one, not a missing one)."""
    if "FRAME_CLASS" in damaged and "FRAME_CLASS" not in params:
        params = {**params, "FRAME_CLASS": np.nan}
    firmware = next((kind for text in messages for name, kind in FIRMWARES if str(text).startswith(name)), None)
    if firmware is None and params:  # no firmware line: the parameters only one vehicle has
        firmware = ("plane" if "Q_ENABLE" in params or "ARSPD_TYPE" in params else
                    "rover" if "CRUISE_SPEED" in params else "copter" if "FRAME_CLASS" in params else None)
    if firmware == "plane":
        vtol = params.get("Q_ENABLE", 0) >= 1
        return VehicleKind("VTOL" if vtol else "plane", None,
                           "ArduPlane" + (", Q_ENABLE 1 (QuadPlane)" if vtol else ""))
    if firmware not in (None, "copter"):
        if firmware == "rover" and params.get("FRAME_CLASS") == 2:
            firmware = "boat"
        return VehicleKind(firmware, None, f"an ArduPilot {firmware} firmware")
    if "FRAME_CLASS" not in params:
        return UNKNOWN
    assigned = ardupilot_motor_outputs(params)
    value = float(params["FRAME_CLASS"])
    if not (np.isfinite(value) and value == int(value) and int(value) in FRAME_CLASSES):
        # a DataFlash PARM has no checksum: a value ArduPilot's enum does not hold is a damaged byte, not a vehicle
        n = max(assigned) if assigned else None
        evidence = (f"FRAME_CLASS {value:g} is no frame class ArduPilot has ({min(FRAME_CLASSES)}..{max(FRAME_CLASSES)}):"
                    " a damaged parameter, not used")
        if n is None or n == 4:  # read as the default quad-x, the note saying why
            return VehicleKind(None, None, evidence, n)
        return VehicleKind("multirotor", None, f"{evidence}; its SERVOn_FUNCTION parameters drive {n} motors", n)
    kind = ardupilot_kind(params["FRAME_CLASS"], params.get("FRAME_TYPE"))
    if kind.airframe is not None and assigned and max(assigned) != kind.airframe.n_motors:
        return VehicleKind("multirotor", None, kind.evidence, max(assigned), conflict=(
            f"its frame, {kind.evidence}, has {kind.airframe.n_motors} motors but its SERVOn_FUNCTION parameters "
            f"drive motors 1..{max(assigned)}: the log disagrees with itself about the vehicle"))
    return kind


#: PX4's output function values of motors 1..12 (101..112), and the parameter families that assign them
PX4_MOTOR_FUNCTIONS = range(101, 113)
PX4_OUTPUT_FUNCTIONS = ("PWM_MAIN_FUNC", "PWM_AUX_FUNC", "UAVCAN_EC_FUNC", "DSHOT_FUNC", "PCA9685_FUNC")


def px4_motor_outputs(params: dict) -> set[int]:
    """The motors (1-based) PX4's output function parameters drive (empty when the log has none)."""
    return {int(value) - 100 for key, value in params.items()
            if key.startswith(PX4_OUTPUT_FUNCTIONS) and key.rstrip("0123456789") in PX4_OUTPUT_FUNCTIONS
            and int(value) in PX4_MOTOR_FUNCTIONS}


#: PX4's control allocation places at most this many rotors (CA_ROTOR_COUNT's range)
PX4_MAX_ROTORS = 12
#: a rotor further than this (m) from the centre of gravity is no multirotor's (the largest carry arms of ~2 m)
MAX_ROTOR_ARM_M = 5.0
#: two rotors closer than this (m) with the same spin are one rotor written twice
SAME_ROTOR_M = 0.01


def px4_rotor_geometry(params: dict) -> tuple[Airframe | None, str | None]:
    """(the rotors PX4's control allocation places, why they are not physical): CA_ROTOR_COUNT,
    CA_ROTORi_PX / PY in m (x forward, y right), CA_ROTORi_KM (positive for a counter-clockwise rotor); (None,
    None) when they are not logged. A ULog has no checksum: a count outside 1..`PX4_MAX_ROTORS` or not whole, a
    rotor further than `MAX_ROTOR_ARM_M` or one written twice, a geometry without torque about every axis or that
    cannot hover (`hover_problem`) is a damaged parameter, named, never a made-up frame."""
    if "CA_ROTOR_COUNT" not in params:
        return None, None
    raw = float(params["CA_ROTOR_COUNT"])
    if raw == 0:
        return None, None
    if not (1 <= raw <= PX4_MAX_ROTORS) or raw != int(raw):
        return None, f"CA_ROTOR_COUNT {raw:g} is not a rotor count PX4 takes (1..{PX4_MAX_ROTORS})"
    count = int(raw)
    keys = [(f"CA_ROTOR{i}_PX", f"CA_ROTOR{i}_PY", f"CA_ROTOR{i}_KM") for i in range(count)]
    if not all(k in params for ks in keys for k in ks):
        missing = next(k for ks in keys for k in ks if k not in params)
        return None, f"{missing} is missing or not a finite number"
    pos = np.array([(float(params[px]), float(params[py])) for px, py, _ in keys])
    far = np.flatnonzero(np.hypot(pos[:, 0], pos[:, 1]) > MAX_ROTOR_ARM_M)
    if far.size:
        i = int(far[0])
        return None, (f"rotor {i} sits at ({pos[i, 0]:.3g}, {pos[i, 1]:.3g}) m (CA_ROTOR{i}_PX/PY), further than "
                      f"{MAX_ROTOR_ARM_M:g} m from the centre")
    if not all(float(params[km]) != 0 for _, _, km in keys):
        return None, "a rotor's CA_ROTORi_KM is 0 (no spin direction)"
    spins = [-1 if float(params[km]) > 0 else 1 for _, _, km in keys]
    for i in range(count):
        for j in range(i + 1, count):
            if spins[i] == spins[j] and np.hypot(*(pos[i] - pos[j])) < SAME_ROTOR_M:
                return None, f"rotors {i} and {j} sit at the same place with the same spin (one rotor written twice)"
    geometry = Airframe.from_positions(f"px4-ca-{count}", pos, spins, NOMINAL_INERTIA)
    problem = hover_problem(geometry)
    return (None, problem) if problem else (geometry, None)


#: at hover each rotor of a flyable frame carries between these shares of the even thrust (1/n of the weight):
#: frames are built so (every preset and PX4's asymmetric SITL quad hover at exactly 1); at the usual hover near
#: half throttle a rotor at 1.5x has little thrust left to control with, at 2x none
HOVER_SHARE = (0.5, 1.5)


def hover_problem(airframe: Airframe) -> str | None:
    """Why `airframe` is no multirotor that can fly, or None: its rotors must give torque about roll, pitch and yaw
    (the allocation of rank 3) and hold a hover with every rotor near its even share of the thrust (the most even
    thrusts that cancel the torques, the least-norm solution, within `HOVER_SHARE`)."""
    torques = np.array([airframe.roll_arm, airframe.pitch_arm, airframe.spin], dtype=float)
    if np.linalg.matrix_rank(torques / np.maximum(np.abs(torques).max(axis=1, keepdims=True), 1e-300)) < 3:
        return "its rotors give no torque about every axis (roll, pitch and yaw)"
    system = np.vstack([torques, np.ones(airframe.n_motors)])
    thrust = np.linalg.lstsq(system, np.r_[0.0, 0.0, 0.0, 1.0], rcond=None)[0]
    share = thrust * airframe.n_motors
    if not np.allclose(system @ thrust, [0.0, 0.0, 0.0, 1.0], atol=1e-6) or not (
            HOVER_SHARE[0] <= share.min() and share.max() <= HOVER_SHARE[1]):
        return (f"its rotors hover only with thrusts of {share.min():.2f} to {share.max():.2f} times the even share "
                f"(a flyable frame's lie within {HOVER_SHARE[0]:g}..{HOVER_SHARE[1]:g})")
    return None


def same_layout(a: Airframe, b: Airframe) -> bool:
    """Whether two airframes put each motor on the same side of both axes with the same spin."""
    sign = np.sign
    return (a.n_motors == b.n_motors and a.spin == b.spin
            and bool(np.all(sign(a.roll_arm) == sign(b.roll_arm)) and np.all(sign(a.pitch_arm) == sign(b.pitch_arm))))


#: PX4's CA_AIRFRAME of a multirotor (its control allocation places the CA_ROTORi rotors as a multirotor's)
PX4_MULTIROTOR_AIRFRAME = 0


def px4_vehicle(params: dict) -> VehicleKind:
    """The vehicle of a PX4 log's parameters: MAV_TYPE, and the rotor geometry of the control allocation
    when logged (a quadrotor whose rotors sit as quad-x's is quad-x). A MAV_TYPE of no multirotor beside a
    multirotor's control allocation (CA_AIRFRAME 0, its rotors placed) disagrees with it: a ULog has no
    checksum, so the geometry is used when it passes the physical check (`px4_rotor_geometry`), the disagreement
    named; else both are named and the log refused. A VTOL's allocation places its lift rotors: no disagreement."""
    if "MAV_TYPE" not in params:
        return UNKNOWN
    kind = mav_type_kind(params["MAV_TYPE"], "MAV_TYPE")
    driven = px4_motor_outputs(params)
    if kind.kind == "multirotor" and kind.n_motors is not None and driven and max(driven) != kind.n_motors:
        return VehicleKind("multirotor", None, kind.evidence, max(driven), conflict=(
            f"its {kind.evidence} has {kind.n_motors} motors but its output functions (PWM_MAIN_FUNCn...) drive "
            f"motors 1..{max(driven)}: the log disagrees with itself about the vehicle"))
    geometry, problem = px4_rotor_geometry(params)
    if kind.kind != "multirotor":
        allocation = params.get("CA_AIRFRAME", PX4_MULTIROTOR_AIRFRAME)
        if kind.kind == "VTOL" or allocation != PX4_MULTIROTOR_AIRFRAME or (geometry is None and problem is None):
            return kind
        says = f"its {kind.evidence} is no multirotor but its control allocation places a multirotor's rotors"
        if problem is not None:
            return VehicleKind(kind.kind, None, kind.evidence, conflict=(
                f"{says} that are not physical ({problem}): the log disagrees with itself about the vehicle"))
        if driven and max(driven) != geometry.n_motors:
            return VehicleKind("multirotor", None, kind.evidence, geometry.n_motors, conflict=(
                f"{says} ({geometry.n_motors}) and its output functions (PWM_MAIN_FUNCn...) drive motors "
                f"1..{max(driven)}: the log disagrees with itself about the vehicle"))
        evidence = (f"CA_ROTOR_COUNT {geometry.n_motors}; {says}, physical ones: the MAV_TYPE taken as a damaged "
                    "parameter")
        return _from_geometry(geometry, airframe_preset("quad-x") if geometry.n_motors == 4 else None, evidence)
    if problem is not None:  # the MAV_TYPE's frame where it has one, else refused: the reason in the evidence
        return VehicleKind("multirotor", kind.airframe, f"{kind.evidence}; its control allocation is not "
                           f"physical, a damaged parameter, not used: {problem}", kind.n_motors)
    if geometry is None:
        return kind
    evidence = f"{kind.evidence}, CA_ROTOR_COUNT {geometry.n_motors}"
    if kind.n_motors is not None and geometry.n_motors != kind.n_motors:
        return VehicleKind("multirotor", None, evidence, geometry.n_motors, conflict=(
            f"its MAV_TYPE says {kind.n_motors} motors but its control allocation places {geometry.n_motors} "
            "rotors: the log disagrees with itself about the vehicle"))
    return _from_geometry(geometry, kind.airframe, evidence)


def _from_geometry(geometry: Airframe, preset: Airframe | None, evidence: str) -> VehicleKind:
    """The multirotor of a physical rotor geometry: `preset` when its rotors sit as the preset's, else itself."""
    if preset is not None and same_layout(preset, geometry):
        return VehicleKind("multirotor", preset, evidence, preset.n_motors)
    return VehicleKind("multirotor", geometry, evidence + " (the rotor positions of CA_ROTORi_PX/PY/KM)",
                       geometry.n_motors)
