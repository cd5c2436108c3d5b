"""Column names and units of a quadfdd dataset: the contract between plant, io, model and monitors.

One row per logged sample. Angles in rad, rates in rad/s, voltages in V, rotor speeds in rad/s,
time in s. A dataset may come from the simulator or from a flight log; columns a source cannot
provide are absent (never filled with zeros).
"""

from __future__ import annotations

N_MOTORS_QUAD = 4

#: run identifier (int) and time since the start of the run (s)
RUN, TIME = "run", "t"

#: fault label columns: label ("healthy", "A", "B", ...), kind, components ("1,3"), severity, onset (s)
FAULT, FAULT_KIND, FAULT_COMPONENTS, FAULT_SEVERITY, FAULT_ONSET = (
    "fault", "fault_kind", "fault_components", "fault_severity", "fault_onset",
)
LABEL_COLUMNS = [FAULT, FAULT_KIND, FAULT_COMPONENTS, FAULT_SEVERITY, FAULT_ONSET]

#: the torque axes, in the order of every torque array (yaw, pitch, roll), as the angles below
AXES = ("yaw", "pitch", "roll")

#: measured attitude angles (rad): yaw, pitch, roll
ANGLES = ["psi", "theta", "phi"]
#: Euler-angle rates (rad/s): the time derivatives of psi, theta, phi. The hover stand's state and the
#: paper's model are written in them; the simulator and the stand's reader derive them from the angles
#: (the Quanser derivative filter). A flight log does not carry them.
EULER_RATES = ["psi_dot", "theta_dot", "phi_dot"]
#: body angular rates (rad/s): r about the body z axis, q about y, p about x, what a gyro measures (a
#: flight log's rates). Listed in the order of AXES (yaw, pitch, roll), as every rate array:
#: ``BODY_RATES[k]`` pairs with ``ANGLES[k]`` and ``EULER_RATES[k]``. They equal the Euler-angle rates
#: at level attitude only (`quadfdd.vehicle.kinematics.body_rates` relates the two exactly).
BODY_RATES = ["r", "q", "p"]


def voltages(n: int = N_MOTORS_QUAD) -> list[str]:
    """Measured terminal (applied) motor voltages V1..Vn (V)."""
    return [f"V{i}" for i in range(1, n + 1)]


def commanded(n: int = N_MOTORS_QUAD) -> list[str]:
    """Commanded motor voltages Vc1..Vcn (V): the controller's output before the drive."""
    return [f"Vc{i}" for i in range(1, n + 1)]


#: what each voltage column is: ``V*`` what reaches the motor (after the drive and its faults), ``Vc*`` what
#: the controller asks for. A Quanser hover logs the controller's output (over unsaturated samples the
#: shared record's four voltages sum to 4 x the base voltage with no spread): the paper's "motor voltage"
#: is read here as ``Vc*``; a flight log's motor commands turned into voltages are ``V*`` columns.
VOLTAGE_KINDS = {"V": "terminal voltage at the motor (after the drive)",
                 "Vc": "commanded voltage (the controller's output, what a Quanser hover logs)"}


def voltage_kind(column: str) -> str | None:
    """Which voltage a column holds (`VOLTAGE_KINDS`: V3 -> terminal, Vc3 -> commanded), or None."""
    base = column[:-5] if column.endswith("_true") else column
    for prefix in ("Vc", "V"):
        if base.startswith(prefix) and base[len(prefix):].isdigit():
            return VOLTAGE_KINDS[prefix]
    return None


def rotor_speeds(n: int = N_MOTORS_QUAD) -> list[str]:
    """Measured (or estimated) rotor speeds Omega1..Omegan (rad/s, magnitude)."""
    return [f"Omega{i}" for i in range(1, n + 1)]


def true_of(columns: list[str]) -> list[str]:
    """Names of the noise-free (true) counterparts of measured columns: `psi` -> `psi_true`."""
    return [f"{c}_true" for c in columns]


#: simulated ground truth: the actuator faults' torque disturbance (N·m) on yaw, pitch, roll
FAULT_TORQUE = ["fault_torque_yaw", "fault_torque_pitch", "fault_torque_roll"]

#: the paper's 7 primary variables for the quadrotor stand
PRIMARY = ANGLES + voltages()

UNITS = {
    RUN: "", TIME: "s", FAULT: "", FAULT_KIND: "", FAULT_COMPONENTS: "", FAULT_SEVERITY: "",
    FAULT_ONSET: "s",
    **{c: "rad" for c in ANGLES}, **{c: "rad/s" for c in EULER_RATES + BODY_RATES}, **{c: "N·m" for c in FAULT_TORQUE},
}


def unit_of(column: str) -> str:
    """Unit of a dataset column (strips a `_true` suffix)."""
    base = column[:-5] if column.endswith("_true") else column
    if base in UNITS:
        return UNITS[base]
    if base.startswith(("Vc", "V")) and base.lstrip("Vc").isdigit():
        return "V"
    if base.startswith("Omega"):
        return "rad/s"
    return ""

#: extra columns of a flight log (quadfdd.logs.read): battery voltage (V), armed / landed flags (bool),
#: attitude setpoints (rad) when the log carries them
BATTERY_V, ARMED, LANDED = "battery_v", "armed", "landed"
REFS = ["psi_ref", "theta_ref", "phi_ref"]
#: bool column of a flight log: some monitored value of the row was not measured near its time
#: (bridged across a gap, held across NaN, filled after CRC failures, reordered); see
#: ``FlightLog.meta["repairs"]`` for what and where
REPAIRED = "repaired"
UNITS.update({BATTERY_V: "V", ARMED: "", LANDED: "", REPAIRED: "", **{c: "rad" for c in REFS}})


#: the largest magnitude a signal of each kind can have (angles rad, rates rad/s, voltages V, rotor speeds
#: rad/s, time s): loose on purpose (1600 turns of an unwrapped angle, 30x a gyro's 2000 deg/s range, 50
#: rotor speeds' worth of any motor), so that only a corrupt value lies beyond (1e200, 1e308), and every
#: square or product the models form stays far from overflow
PHYSICAL_BOUNDS = {"angle": 1e4, "rate": 1e3, "voltage": 1e4, "rotor speed": 1e6, "time": 1e10}


def physical_bound(column: str) -> tuple[str, float] | None:
    """(kind, largest magnitude) of a dataset column's signal (`PHYSICAL_BOUNDS`), None for other columns."""
    base = column[:-5] if column.endswith("_true") else column
    if base in ANGLES or base in REFS:
        kind = "angle"
    elif base in EULER_RATES or base in BODY_RATES:
        kind = "rate"
    elif base == BATTERY_V or (base.startswith(("Vc", "V")) and base.lstrip("Vc").isdigit()):
        kind = "voltage"
    elif base.startswith("Omega") and base[5:].isdigit():
        kind = "rotor speed"
    elif base == TIME:
        kind = "time"
    else:
        return None
    return kind, PHYSICAL_BOUNDS[kind]
