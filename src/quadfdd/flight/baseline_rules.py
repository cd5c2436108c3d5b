"""Rules a user already has, to hold the flight scorer against on the same logs.

- **Trim rule** (`TrimRule`): each motor's mean command over the all-motor mean, in the middle of the
  flight, against the spread of the same ratios on the vehicle's healthy flights: a propeller that
  lost thrust needs a larger command to hold the vehicle level. Flagged when a ratio leaves
  mean ± k·sd, the motor named; ``sided="higher"`` flags only a ratio above the band (a weak motor
  needs more command), the practitioner's one-sided rule.
- **ArduPilot's thrust-loss check** (`thrust_loss_check`), as ArduCopter's ``Copter::thrust_loss_check``
  (``ArduCopter/crash_check.cpp``) and ``AP_MotorsMatrix::check_for_failed_motor``
  (``libraries/AP_Motors/AP_MotorsMatrix.cpp``) state it: the vehicle asks for little tilt (target
  roll and pitch within 15°), the throttle is high (at least 0.9, or the mixer at its upper limit: a
  motor at its maximum output) and at least 0.25, the vehicle descends, and it still has attitude
  control (attitude error below 30°), all for 1 s: "Potential Thrust Loss (motor)". The motor named is
  the one with the highest output through the firmware's first-order filter (time constant 0.5 s). The
  firmware's thrust-balance flag acts only on six or more motors, so on a quadrotor the motor is always
  the highest filtered output.
- **PX4's ESC-current motor-failure check** (`motor_current_check`), as ``FailureDetector::updateMotorStatus``
  (``src/modules/commander/failure_detector/FailureDetector.cpp``) with its default parameters: a
  motor whose normalised thrust command is above ``FD_ACT_MOT_THR`` (0.2) while its ESC current is below
  thrust × ``FD_ACT_MOT_C2T`` (2.0 A at full thrust) for ``FD_ACT_MOT_TOUT`` (100 ms). It needs ESC
  current telemetry.

The rules take arrays (seconds, normalised commands in 0..1, degrees, m/s, A), so that any reader can
feed them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadfdd.core.errors import QuadfddError
from quadfdd.core.estimator import check_is_fitted
from quadfdd.data.dataset import sample_period
from quadfdd.fdd.rules import first_persistent

#: share of the flight's time span, centred, that the trim rule reads ("the middle of the flight")
MIDDLE_SHARE = 0.5
#: blocks (s) the healthy flights' trim ratios are spread over
TRIM_BLOCK_S = 5.0
#: ... and at least this many blocks per healthy flight (shorter blocks on a short flight)
TRIM_MIN_BLOCKS = 3
#: the smallest k of mean ± k·sd the trim rule uses
TRIM_MIN_K = 3.0

#: ArduCopter crash_check.cpp: THRUST_LOSS_CHECK_TRIGGER_SEC
THRUST_LOSS_TRIGGER_S = 1.0
#: THRUST_LOSS_CHECK_ANGLE_DEVIATION_CD (1500 cd)
THRUST_LOSS_MAX_TILT_DEG = 15.0
#: THRUST_LOSS_CHECK_MINIMUM_THROTTLE
THRUST_LOSS_MIN_THROTTLE = 0.9
#: the check's floor on the throttle ("prevent checks triggering from ... low commanded throttle")
THRUST_LOSS_FLOOR_THROTTLE = 0.25
#: CRASH_CHECK_ANGLE_DEVIATION_DEG: beyond it the vehicle has lost attitude control
ATTITUDE_ERROR_MAX_DEG = 30.0
#: check_for_failed_motor's filter: alpha = dt / (dt + 0.5)
MOTOR_FILTER_S = 0.5

#: PX4 FailureDetector defaults: FD_ACT_MOT_THR, FD_ACT_MOT_C2T (A at full thrust), FD_ACT_MOT_TOUT (s)
PX4_MOTOR_THRUST_MIN = 0.2
PX4_CURRENT_PER_THRUST = 2.0
PX4_MOTOR_TIMEOUT_S = 0.1


def _as_commands(commands) -> np.ndarray:
    c = np.asarray(commands, dtype=float)
    if c.ndim != 2 or c.shape[1] < 2 or c.shape[0] < 1:
        raise QuadfddError(f"motor commands must be an array of shape (n_samples, n_motors >= 2), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise QuadfddError("motor commands hold NaN or inf values")
    return c


def middle_rows(t, share: float = MIDDLE_SHARE) -> np.ndarray:
    """Boolean mask of the rows whose time lies in the centred `share` of the span of `t`."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.zeros(0, dtype=bool)
    mid, half = (t[0] + t[-1]) / 2.0, (t[-1] - t[0]) * share / 2.0
    return (t >= mid - half) & (t <= mid + half)


def trim_ratios(commands) -> np.ndarray:
    """Each motor's mean command over the mean of all motors' mean commands, shape (n_motors,)."""
    means = _as_commands(commands).mean(axis=0)
    total = means.mean()
    if not total > 0:
        raise QuadfddError("the motors' mean command is not positive: no trim ratio")
    return means / total


def block_trim_ratios(t, commands, block_s: float = TRIM_BLOCK_S, min_blocks: int = TRIM_MIN_BLOCKS) -> np.ndarray:
    """`trim_ratios` of each whole block of the rows, shape (n_blocks, n_motors): blocks of `block_s`
    seconds, or `min_blocks` equal blocks when the rows span less than `min_blocks` × `block_s`."""
    t, c = np.asarray(t, dtype=float), _as_commands(commands)
    block_s = min(float(block_s), (t[-1] - t[0]) / max(int(min_blocks), 1))
    if not block_s > 0:
        return np.zeros((0, c.shape[1]))
    edges = np.arange(t[0], t[-1] + 1e-9, block_s)
    out = [trim_ratios(c[(t >= a) & (t < a + block_s)]) for a in edges[:-1]
           if np.sum((t >= a) & (t < a + block_s)) >= 2]
    return np.array(out).reshape(-1, c.shape[1])


@dataclass
class TrimResult:
    """The trim rule on one flight: its ratios, their z-scores against the healthy spread, the motors out."""

    ratios: np.ndarray
    z: np.ndarray
    k: float
    motors: list = field(default_factory=list)

    @property
    def flagged(self) -> bool:
        return bool(self.motors)


class TrimRule:
    """Each motor's share of the commands in the middle of a flight against the healthy flights' spread.

    Parameters
    ----------
    k : float or None
        Half-width of the band in healthy standard deviations. None: chosen on the healthy flights as the
        smallest k that flags none of them when each is left out of the spread in turn, never below
        `min_k` (with one healthy flight, `min_k`).
    block_s : float
        The healthy spread is that of the ratios of `block_s` blocks of each healthy flight's middle (at
        least `TRIM_MIN_BLOCKS` blocks per flight: shorter ones on a short flight).
    min_k : float
    middle : float
        Share of each flight's time span read (`middle_rows`).
    sided : {"both", "higher"}
        Flag a ratio out of the band on either side, or only above it ("higher": the one-sided
        practitioner's rule, ``TrimRule(k=3, sided="higher")``: a propeller that lost thrust needs a
        *larger* command; a motor commanded less is the loop unloading it).

    Attributes
    ----------
    mean_, sd_ : ndarray of shape (n_motors,)
    k_ : float
    n_flights_, n_blocks_ : int
    """

    _fitted_attribute = "mean_"
    _fit_hint = "call fit(healthy_flights) first"

    def __init__(self, k=None, block_s=TRIM_BLOCK_S, min_k=TRIM_MIN_K, middle=MIDDLE_SHARE, sided="both"):
        self.k = k
        self.block_s = block_s
        self.min_k = min_k
        self.middle = middle
        self.sided = sided

    def _middle(self, t, commands, middle=None):
        t, c = np.asarray(t, dtype=float), _as_commands(commands)
        keep = middle_rows(t, self.middle if middle is None else middle)
        if keep.sum() < 2:
            raise QuadfddError("fewer than 2 samples in the middle of the flight for the trim rule")
        return t[keep], c[keep]

    def _spread(self, flights):
        blocks = np.vstack([block_trim_ratios(*self._middle(t, c), self.block_s) for t, c in flights])
        if len(blocks) < 2:
            raise QuadfddError(f"the healthy flights hold {len(blocks)} block(s) of {self.block_s:g} s in their "
                               "middle; the trim rule's spread needs at least 2")
        return blocks.mean(axis=0), np.maximum(blocks.std(axis=0, ddof=1), 1e-9), len(blocks)

    def fit(self, flights) -> TrimRule:
        """Fit on healthy flights: a list of (t, commands) pairs (seconds; shape (n, n_motors))."""
        flights = list(flights)
        if not flights:
            raise QuadfddError("the trim rule needs at least one healthy flight")
        self.mean_, self.sd_, self.n_blocks_ = self._spread(flights)
        self.n_flights_ = len(flights)
        if self.k is not None:
            self.k_ = float(self.k)
        else:
            worst = []
            for j in range(len(flights)) if len(flights) > 1 else []:
                mean, sd, _ = self._spread([f for i, f in enumerate(flights) if i != j])
                worst.append(float(np.max(np.abs(trim_ratios(self._middle(*flights[j])[1]) - mean) / sd)))
            self.k_ = max(float(self.min_k), *worst) if worst else float(self.min_k)
        return self

    def diagnose(self, t, commands, middle=None) -> TrimResult:
        """The rule on one flight (its middle, or the centred share `middle` of it); the motors out of
        the band, furthest first (1-based)."""
        check_is_fitted(self)
        ratios = trim_ratios(self._middle(t, commands, middle)[1])
        if ratios.size != self.mean_.size:
            raise QuadfddError(f"the flight has {ratios.size} motors, the healthy flights {self.mean_.size}")
        z = (ratios - self.mean_) / self.sd_
        if self.sided == "higher":  # only a motor commanded more than its healthy share: a weak motor
            out = [int(i) + 1 for i in np.argsort(-z) if z[i] > self.k_]
        else:
            out = [int(i) + 1 for i in np.argsort(-np.abs(z)) if abs(z[i]) > self.k_]
        return TrimResult(ratios, z, self.k_, out)


def first_held(t, condition, hold_s: float) -> int | None:
    """Index of the first sample at which `condition` has held for `hold_s` seconds (None if never).

    A sample stands for the interval to the next one (the median sample spacing), as a firmware
    counter of loop iterations does: n consecutive samples hold n·dt seconds.
    """
    t, cond = np.asarray(t, dtype=float), np.asarray(condition, dtype=bool)
    if t.size == 0:
        return None
    dt = sample_period(t) or 1.0
    need = max(1, int(np.ceil(hold_s / dt - 1e-9)))
    start = first_persistent(cond, need)  # the persistence rule's first stretch; held at its last sample
    return None if start is None else start + need - 1


def filtered_outputs(t, outputs, tau_s: float = MOTOR_FILTER_S) -> np.ndarray:
    """Each motor's output through check_for_failed_motor's first-order filter, alpha = dt / (dt + tau)."""
    t, u = np.asarray(t, dtype=float), _as_commands(outputs)
    out = np.empty_like(u)
    out[0] = u[0]
    for i in range(1, len(u)):
        dt = max(t[i] - t[i - 1], 0.0)
        out[i] = out[i - 1] + dt / (dt + tau_s) * (u[i] - out[i - 1])
    return out


@dataclass
class ThrustLossResult:
    """ArduPilot's thrust-loss check over one flight.

    Attributes
    ----------
    first_s : float or None
        When "Potential Thrust Loss" would first be raised.
    motor : int or None
        The motor it names (1-based), the highest filtered output then.
    n_triggers : int
        How often it would be raised (the firmware's counter restarts after each).
    conditions : dict str -> float
        Share of the samples meeting each condition (why it does or does not fire).
    """

    first_s: float | None
    motor: int | None
    n_triggers: int
    conditions: dict

    @property
    def triggered(self) -> bool:
        return self.first_s is not None


def thrust_loss_check(t, outputs, throttle_in, target_roll_deg, target_pitch_deg, climb_rate,
                      attitude_error_deg, throttle_limited=None, saturation: float = 0.98) -> ThrustLossResult:
    """ArduCopter's thrust-loss check on logged series (see the module docstring).

    Parameters
    ----------
    t : array of shape (n,)
        Seconds.
    outputs : array of shape (n, n_motors)
        Motor outputs normalised to 0..1.
    throttle_in : array of shape (n,)
        The throttle the attitude controller is asked for, 0..1 (ArduPilot CTUN.ThI).
    target_roll_deg, target_pitch_deg : array of shape (n,)
        The attitude target.
    climb_rate : array of shape (n,)
        Vertical speed, positive up (any unit: only its sign is used).
    attitude_error_deg : array of shape (n,)
        Angle between the attitude and its target.
    throttle_limited : array of shape (n,) of bool, optional
        The mixer's throttle upper limit; default: a motor's output at or above `saturation`.
    """
    t = np.asarray(t, dtype=float)
    u = _as_commands(outputs)
    thr = np.asarray(throttle_in, dtype=float)
    if throttle_limited is None:
        throttle_limited = u.max(axis=1) >= saturation
    conds = {
        "level target (tilt within 15 deg)": np.hypot(np.asarray(target_roll_deg, dtype=float),
                                                      np.asarray(target_pitch_deg, dtype=float))
        <= THRUST_LOSS_MAX_TILT_DEG,
        "throttle at least 0.9 or a motor at its maximum": (thr >= THRUST_LOSS_MIN_THROTTLE)
        | np.asarray(throttle_limited, dtype=bool),
        "throttle at least 0.25": thr >= THRUST_LOSS_FLOOR_THROTTLE,
        "descending": np.asarray(climb_rate, dtype=float) < 0,
        "attitude error below 30 deg": np.asarray(attitude_error_deg, dtype=float) < ATTITUDE_ERROR_MAX_DEG,
    }
    n = t.size
    for name, c in conds.items():
        if c.shape != (n,):
            raise QuadfddError(f"the thrust-loss condition {name!r} has shape {c.shape}, expected ({n},)")
    every = np.logical_and.reduce(list(conds.values()))
    filt = filtered_outputs(t, u)
    first, motor, n_triggers, start = None, None, 0, 0
    while start < n:
        k = first_held(t[start:], every[start:], THRUST_LOSS_TRIGGER_S)
        if k is None:
            break
        k += start
        n_triggers += 1
        if first is None:
            first, motor = float(t[k]), int(np.argmax(filt[k])) + 1
        start = k + 1
    shares = {name: float(np.mean(c)) if n else 0.0 for name, c in conds.items()}
    shares["all at once"] = float(np.mean(every)) if n else 0.0
    return ThrustLossResult(first, motor, n_triggers, shares)


def motor_current_check(t, thrust, current, thrust_min: float = PX4_MOTOR_THRUST_MIN,
                        current_per_thrust: float = PX4_CURRENT_PER_THRUST,
                        timeout_s: float = PX4_MOTOR_TIMEOUT_S) -> dict[int, float]:
    """PX4's ESC under-current check: motor (1-based) -> first time it is flagged.

    Parameters
    ----------
    t : array of shape (n,)
    thrust : array of shape (n, n_motors)
        Normalised thrust commands (actuator_motors), 0..1.
    current : array of shape (n, n_motors)
        ESC current (A). A motor is judged only after its ESC has reported a current above zero.
    """
    t = np.asarray(t, dtype=float)
    thr, cur = np.abs(_as_commands(thrust)), np.asarray(current, dtype=float)
    if cur.shape != thr.shape:
        raise QuadfddError(f"ESC currents have shape {cur.shape}, the thrust commands {thr.shape}")
    out = {}
    for i in range(thr.shape[1]):
        reported = np.maximum.accumulate(np.nan_to_num(cur[:, i]) > 0)
        low = reported & (thr[:, i] > thrust_min) & (cur[:, i] < thr[:, i] * current_per_thrust)
        k = first_held(t, low, timeout_s)
        if k is not None:
            out[i + 1] = float(t[k])
    return out
