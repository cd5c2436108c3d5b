"""Multirotor airframes as data: where the motors sit, which way they spin, the body inertia.

Axes: roll about x, pitch about y, yaw about z, right-handed. The state orders angles
(yaw, pitch, roll) = (psi, theta, phi), so matrices built here use that row order.

`spin[i]` is the physical direction of rotor i's angular velocity along +z (+1 or -1). The drag
reaction of rotor i on the body is then -spin[i] * Q_i with Q_i >= 0, and its angular momentum
along z is spin[i] * J_r * Omega_i.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadfdd.core import schema
from quadfdd.core.errors import QuadfddError

AXES = schema.AXES
#: arm length (m) and body inertia (Jxx, Jyy, Jzz, kg·m²) of the flight presets: nominal values (the
#: flight models learn each vehicle's gains from its data; only the signs and ratios of the arms matter)
NOMINAL_ARM_M = 0.25
NOMINAL_INERTIA = (0.029, 0.029, 0.055)


@dataclass(frozen=True)
class Airframe:
    """Geometry and inertia of a multirotor.

    Attributes
    ----------
    name : str
        Preset or user name.
    motor_names : tuple of str, length n
        Human names of the motors, in motor order (motor 1 first).
    roll_arm, pitch_arm : tuple of float, length n
        Roll / pitch torque (N·m) produced by 1 N of thrust of each motor, i.e. the signed lever arm (m).
    spin : tuple of int, length n
        Physical spin direction of each rotor about +z (+1 or -1).
    inertia : tuple of float, length 3
        (Jxx, Jyy, Jzz) moments of inertia about roll, pitch, yaw (kg·m²).
    """

    name: str
    motor_names: tuple[str, ...]
    roll_arm: tuple[float, ...]
    pitch_arm: tuple[float, ...]
    spin: tuple[int, ...]
    inertia: tuple[float, float, float]

    def __post_init__(self):
        n = len(self.motor_names)
        for field in ("roll_arm", "pitch_arm", "spin"):
            if len(getattr(self, field)) != n:
                raise QuadfddError(
                    f"airframe {self.name!r}: {field} has {len(getattr(self, field))} entries but there "
                    f"are {n} motors; give one entry per motor"
                )
        if any(s not in (1, -1) for s in self.spin):
            raise QuadfddError(f"airframe {self.name!r}: spin directions must be +1 or -1, got {self.spin}")
        if len(self.inertia) != 3 or min(self.inertia) <= 0:
            raise QuadfddError(
                f"airframe {self.name!r}: inertia must be three positive numbers (Jxx, Jyy, Jzz), "
                f"got {self.inertia}"
            )

    @property
    def n_motors(self) -> int:
        """Number of motors."""
        return len(self.motor_names)

    @property
    def jxx(self) -> float:
        return self.inertia[0]

    @property
    def jyy(self) -> float:
        return self.inertia[1]

    @property
    def jzz(self) -> float:
        return self.inertia[2]

    def torque_matrix(self, thrust_gain: float, drag_gain: float) -> np.ndarray:
        """Map from per-motor drive (thrust = thrust_gain·u, drag = drag_gain·u) to (yaw, pitch, roll) torque.

        Returns
        -------
        M : ndarray of shape (3, n_motors)
            Rows yaw, pitch, roll; yaw = -spin·drag_gain, pitch = pitch_arm·thrust_gain,
            roll = roll_arm·thrust_gain.
        """
        spin = np.asarray(self.spin, dtype=float)
        return np.vstack([
            -spin * drag_gain,
            np.asarray(self.pitch_arm) * thrust_gain,
            np.asarray(self.roll_arm) * thrust_gain,
        ])

    def channels_of_motor(self, motor: int) -> list[str]:
        """The channels (yaw, pitch, roll) that motor `motor` (1-based) acts on directly."""
        i = motor - 1
        out = ["yaw"]
        if abs(self.pitch_arm[i]) > 1e-12:
            out.append("pitch")
        if abs(self.roll_arm[i]) > 1e-12:
            out.append("roll")
        return out

    @classmethod
    def from_positions(cls, name, positions, spin, inertia, motor_names=None) -> Airframe:
        """Build from motor positions (x forward, y right, z down, m) with thrust along -z.

        The torque of thrust F at r = (x, y) is r × (0, 0, -F) = (-y F, x F, 0): roll arm -y, pitch arm x.
        """
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] < 2:
            raise QuadfddError(f"airframe {name!r}: positions must be an (n, 2) or (n, 3) array, got {pos.shape}")
        names = tuple(motor_names) if motor_names else tuple(f"M{i + 1}" for i in range(len(pos)))
        def arms(v):  # cos(90°) is 6e-17, not 0: such an arm is none (`channels_of_motor`)
            return tuple(float(a) if abs(a) > 1e-12 else 0.0 for a in v)

        return cls(name, names, arms(-pos[:, 1]), arms(pos[:, 0]), tuple(int(s) for s in spin),
                   tuple(float(j) for j in inertia))


def quanser_hover(l: float = 0.197, inertia=(0.0552, 0.0552, 0.110)) -> Airframe:
    """The Quanser 3 DOF Hover as the paper's Eq. 1 and 3 drive it (`docs/design-notes.md` § Motor order and channels).

    Roll is driven by V1 - V3 (front, back), pitch by V2 - V4 (right, left); with the paper's
    Kt,c < 0 in Kt,c (V1 + V3 - V2 - V4), front and back spin along +z, right and left along -z.
    """
    return Airframe(
        name="quanser-hover",
        motor_names=("front", "right", "back", "left"),
        roll_arm=(l, 0.0, -l, 0.0),
        pitch_arm=(0.0, l, 0.0, -l),
        spin=(1, -1, 1, -1),
        inertia=tuple(inertia),
    )


def quad_plus(arm: float = NOMINAL_ARM_M, inertia=NOMINAL_INERTIA) -> Airframe:
    """A quad in + configuration, motors 1..4 = front, right, back, left; front and back spin
    clockwise seen from above (+z with z down)."""
    pos = [(arm, 0), (0, arm), (-arm, 0), (0, -arm)]
    return Airframe.from_positions("quad-plus", pos, (1, -1, 1, -1), inertia,
                                   ("front", "right", "back", "left"))


def quad_x(arm: float = NOMINAL_ARM_M, inertia=NOMINAL_INERTIA) -> Airframe:
    """A quad in X configuration in the PX4 / ArduPilot motor order.

    Motor 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW), seen from above.
    With z down, clockwise seen from above is +z.
    """
    d = arm / np.sqrt(2.0)
    pos = [(d, d), (-d, -d), (d, -d), (-d, d)]
    return Airframe.from_positions("quad-x", pos, (-1, -1, 1, 1), inertia,
                                   ("front-right", "rear-left", "front-left", "rear-right"))


CW, CCW = -1, 1  # ArduPilot's yaw factors

#: ArduPilot's motor tables (libraries/AP_Motors/AP_MotorsMatrix.cpp, setup_quad_matrix,
#: setup_hexa_matrix, setup_octa_matrix): entry k is motor k + 1 (``add_motors`` passes the index as the
#: motor number), as (arm angle from the nose, clockwise seen from above, in degrees; yaw factor,
#: AP_MOTORS_MATRIX_YAW_FACTOR_CW = -1, CCW = +1). Key: (FRAME_CLASS, FRAME_TYPE) -> (preset, motors).
#: `tests/test_frames.py` holds ArduPilot's own mixer factors (roll cos(angle + 90°), pitch cos(angle))
#: against `torque_matrix` of each.
ARDUPILOT_MATRICES = {
    (1, 0): ("ardupilot-quad-plus", ((90, CCW), (-90, CCW), (0, CW), (180, CW))),
    (1, 1): ("quad-x", ((45, CCW), (-135, CCW), (-45, CW), (135, CW))),
    (1, 12): ("quad-bf-x", ((135, CW), (45, CCW), (-135, CCW), (-45, CW))),
    (1, 13): ("quad-dji-x", ((45, CCW), (-45, CW), (-135, CCW), (135, CW))),
    (1, 14): ("quad-cw-x", ((45, CCW), (135, CW), (-135, CCW), (-45, CW))),
    (2, 0): ("hexa-plus", ((0, CW), (180, CCW), (-120, CW), (60, CCW), (-60, CCW), (120, CW))),
    (2, 1): ("hexa-x", ((90, CW), (-90, CCW), (-30, CW), (150, CCW), (30, CCW), (-150, CW))),
    (2, 13): ("hexa-dji-x", ((30, CCW), (-30, CW), (-90, CCW), (-150, CW), (150, CCW), (90, CW))),
    (2, 14): ("hexa-cw-x", ((30, CCW), (90, CW), (150, CCW), (-150, CW), (-90, CCW), (-30, CW))),
    (3, 0): ("octo-plus", ((0, CW), (180, CW), (45, CCW), (135, CCW), (-45, CCW), (-135, CCW), (-90, CW),
                           (90, CW))),
    (3, 1): ("octo-x", ((22.5, CW), (-157.5, CW), (67.5, CCW), (157.5, CCW), (-22.5, CCW), (-112.5, CCW),
                        (-67.5, CW), (112.5, CW))),
    (3, 13): ("octo-dji-x", ((22.5, CCW), (-22.5, CW), (-67.5, CCW), (-112.5, CW), (-157.5, CCW), (157.5, CW),
                             (112.5, CCW), (67.5, CW))),
    (3, 14): ("octo-cw-x", ((22.5, CCW), (67.5, CW), (112.5, CCW), (157.5, CW), (-157.5, CCW), (-112.5, CW),
                            (-67.5, CCW), (-22.5, CW))),
}


def from_angles(name: str, motors, arm: float = NOMINAL_ARM_M, inertia=NOMINAL_INERTIA) -> Airframe:
    """An airframe from ArduPilot-style motor definitions: (arm angle from the nose, clockwise seen from
    above, in degrees; yaw factor) per motor. The arm at angle a points to (x, y) = (cos a, sin a)·arm
    (x forward, y right); a clockwise rotor (yaw factor -1) spins about +z (z down)."""
    angles = np.radians([a for a, _ in motors])
    positions = np.column_stack([arm * np.cos(angles), arm * np.sin(angles)])
    return Airframe.from_positions(name, positions, tuple(-int(yaw) for _, yaw in motors), inertia,
                                   tuple(_place(a) for a, _ in motors))


def _place(angle: float) -> str:
    """"front", "front-right", "right", ... of an arm at `angle` degrees from the nose, clockwise."""
    names = ("front", "front-right", "right", "rear-right", "rear", "rear-left", "left", "front-left")
    return names[int(round((angle % 360.0) / 45.0)) % 8]


def _matrix(name: str):
    motors = next(m for preset, m in ARDUPILOT_MATRICES.values() if preset == name)
    return lambda arm=NOMINAL_ARM_M, inertia=NOMINAL_INERTIA: from_angles(name, motors, arm, inertia)


PRESETS = {"quanser-hover": quanser_hover, "quad-plus": quad_plus, "quad-x": quad_x,
           **{name: _matrix(name) for name, _ in ARDUPILOT_MATRICES.values() if name != "quad-x"}}


def airframe_preset(name: str, **kwargs) -> Airframe:
    """An airframe preset by name: one of PRESETS."""
    try:
        return PRESETS[name](**kwargs)
    except KeyError:
        raise QuadfddError(f"unknown airframe {name!r}; choose one of {sorted(PRESETS)}") from None
