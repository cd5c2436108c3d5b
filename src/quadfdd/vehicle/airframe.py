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

from quadfdd import schema
from quadfdd.errors import QuadfddError

AXES = schema.AXES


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
        return cls(name, names, tuple(-pos[:, 1]), tuple(pos[:, 0]), tuple(int(s) for s in spin),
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


def quad_plus(arm: float = 0.25, inertia=(0.029, 0.029, 0.055)) -> Airframe:
    """A quad in + configuration, motors 1..4 = front, right, back, left; front and back spin
    clockwise seen from above (+z with z down)."""
    pos = [(arm, 0), (0, arm), (-arm, 0), (0, -arm)]
    return Airframe.from_positions("quad-plus", pos, (1, -1, 1, -1), inertia,
                                   ("front", "right", "back", "left"))


def quad_x(arm: float = 0.25, inertia=(0.029, 0.029, 0.055)) -> Airframe:
    """A quad in X configuration in the PX4 / ArduPilot motor order.

    Motor 1 front-right (CCW), 2 rear-left (CCW), 3 front-left (CW), 4 rear-right (CW), seen from above.
    With z down, clockwise seen from above is +z.
    """
    d = arm / np.sqrt(2.0)
    pos = [(d, d), (-d, -d), (d, -d), (-d, d)]
    return Airframe.from_positions("quad-x", pos, (-1, -1, 1, 1), inertia,
                                   ("front-right", "rear-left", "front-left", "rear-right"))


PRESETS = {"quanser-hover": quanser_hover, "quad-plus": quad_plus, "quad-x": quad_x}


def airframe_preset(name: str, **kwargs) -> Airframe:
    """An airframe preset by name: one of PRESETS."""
    try:
        return PRESETS[name](**kwargs)
    except KeyError:
        raise QuadfddError(f"unknown airframe {name!r}; choose one of {sorted(PRESETS)}") from None
