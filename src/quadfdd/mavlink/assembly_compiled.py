"""The sample assembly of a fleet, compiled: each vehicle's `quadfdd.mavlink.stream.SampleAssembler` over one
datagram's rows, in the same call that admits them by its link (`quadfdd.mavlink.links_compiled.admit_row`;
numba, imported only when it is installed).

The state of every system id's assembler lives in arrays (`quadfdd.mavlink.fleet_assembly.AssemblyArrays` makes
them and reads the counts and samples back): the latest value of each role, the time stamps, the clock's
offset, the rate's intervals and each aged role's (`_Age`) in rings. A message's fields come from the
datagram's bytes (the scan's rows say where its payload is) or, for messages decoded elsewhere, from a table
of their values (`fleet_assembly.values_of`): the same columns either way (`VALUES`). The rules are
`SampleAssembler.add_type`'s, line for line; what needs Python stops the call at its row: the vehicle's first
autopilot HEARTBEAT (the vehicle's kind is checked, `check_vehicle`), the motor lag's decay of an interval not
met yet (numpy's ``exp``, as `MotorLag.decay`: kept in a table, `decay`), and the error of a stream with no
setpoint. `tests/test_stream_paths.py` holds the samples and counts equal to the assemblers'.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from quadfdd.mavlink.links_compiled import MSGID, admit_row

#: the message types assembled (`kind_of`): 0 is none
ATTITUDE, SERVO, SYS_STATUS, BATTERY_STATUS, HEARTBEAT, EXTENDED_SYS_STATE, ESC, TARGET = range(1, 9)
N_KIND = 9
#: per message type, its fields in `values` (and the bytes' layout, `layout`): ATTITUDE time_boot_ms yaw pitch roll
#: yawspeed pitchspeed rollspeed; SERVO_OUTPUT_RAW time_usec port servo1..16; SYS_STATUS voltage_battery;
#: BATTERY_STATUS id voltages[10]; HEARTBEAT type autopilot base_mode; EXTENDED_SYS_STATE landed_state;
#: ESC_TELEMETRY_1_TO_4 rpm[4]; ATTITUDE_TARGET time_boot_ms q[4]
N_VALUES = 18
#: `layout` codes of a field's type
U8, U16, U32, F32 = 1, 2, 4, 5
#: statuses: the end of the rows, a sample, the links' tracks ran out, a first HEARTBEAT to check, a decay to
#: compute, no setpoint in time
END, SAMPLE, GROW, CHECK, DECAY, NO_SETPOINT = range(6)
#: how a call starts at its first row: afresh; admitted for `system` already (its HEARTBEAT check to come, or
#: done); the ATTITUDE stopped for its decay (given)
FRESH, ADMITTED, CHECKED, DECAYED = range(4)
MAX_MOTORS = 16
#: roles held (`ints[s, HAS + role]`); the aged ones first, in `AGED_ROLES`' order
MOTORS, BATTERY, SETPOINT, ESC_ROLE, ARMED, LANDED = range(6)
N_AGED = 4
#: rings (`rings[s, ring]`): the ATTITUDE intervals, then each aged role's
RATE_RING = 0
# per vehicle, integers (`ints`)
HAS, ARMED_VALUE, LANDED_VALUE = 0, 6, 7
STAMP_ATTITUDE, STAMP_TARGET, STAMP_SERVO = 8, 9, 10  # -1: none yet
SETPOINT_MS, FIRST_COMPLETE_MS, BEHIND, JUMP_MS, HAS_LAST, HAS_NOW = 11, 12, 13, 14, 15, 16
RING_N, RING_POS = 17, 22  # 5 each
FRESH_AGE, NEW_AGE, HAS_MEDIAN, HAS_AGE_LAST = 27, 31, 35, 39  # 4 each
COUNTS = 43
NON_FINITE, OUT_OF_ORDER, CLOCK_RESTARTS, CLOCK_WRAPS, INCOMPLETE, NO_SETPOINT_YET, STALE_SETPOINT, SAMPLES, STALE = \
    range(COUNTS, COUNTS + 9)
#: the names of the counts, in order (`SampleAssembler.counts`)
COUNT_NAMES = ("non_finite", "out_of_order", "clock_restarts", "clock_wraps", "incomplete", "no_setpoint_yet",
               "stale_setpoint", "samples", "stale")
RECEIVED = 52  # + kind
N_INTS = RECEIVED + N_KIND
# per vehicle, floats (`floats`)
OFFSET_MS, NOW_MS, U, BATTERY_V, SETPOINT_VALUES, ESC_VALUES = 0, 1, 2, 18, 19, 22
LAST_T, LAST_PSI, LAST_PHI, LAST_OMEGA, LAST_VOLTS = 38, 39, 40, 41, 57
AGE_LAST, AGE_MEDIAN = 73, 77
N_FLOATS = 81
# the sample (`out`): t psi theta phi r q p, V1..Vn, Omega1..n, battery_v one after the other, then at fixed places
OUT_ARMED, OUT_LANDED, OUT_REPAIRED, OUT_REFS, OUT_PSI_REF, OUT_THETA_REF, OUT_PHI_REF = 40, 41, 42, 43, 44, 45, 46
OUT_MEASURED_BATTERY, OUT_MS, OUT_DT, OUT_MODE = 47, 48, 49, 50
N_OUT = 51
# `consts_i`: n_motors, needs_setpoint, an assumed battery voltage given, RATE_MIN_INTERVALS, CLOCK_RESET_MS, then
# the links' `not_vehicle` (256)
C_MOTORS, C_NEEDS_SETPOINT, C_ASSUMED, C_MIN_INTERVALS, C_RESET_MS, C_NOT_VEHICLE = range(6)
# `consts_f`: pwm_lo, pwm_hi, the assumed battery voltage, k_omega, setpoint hold and wait (ms), LOST_PERIODS,
# RPM_TO_RAD_S, 2 pi, then the links' `rules` (4)
C_PWM_LO, C_PWM_HI, C_BATTERY, C_K_OMEGA, C_HOLD_MS, C_WAIT_MS, C_LOST_PERIODS, C_RPM, C_TWO_PI, C_RULES = range(10)
UINT32 = np.int64(1 << 32)
HALF_UINT32 = np.int64(1 << 31)
#: `decay`'s slots (its rows: the intervals, their decays, and the count in [2, 0])
DECAY_SLOTS = 1024


@numba.njit(cache=True)
def _byte(buf, start, length, offset):
    """The payload's byte at `offset` (0 past its length: MAVLink 2 truncates trailing zero bytes)."""
    return np.int64(buf[start + offset]) if offset < length else np.int64(0)


@numba.njit(cache=True)
def _field(buf, start, length, offset, code):
    """A little-endian field of the payload at `start` (`length` bytes) as a float: its unsigned integer, or its
    float32 exactly."""
    bits = _byte(buf, start, length, offset)
    if code == U8:
        return np.float64(bits)
    bits |= _byte(buf, start, length, offset + 1) << 8
    if code == U16:
        return np.float64(bits)
    bits |= (_byte(buf, start, length, offset + 2) << 16) | (_byte(buf, start, length, offset + 3) << 24)
    if code == U32:
        return np.float64(bits)
    exponent, mantissa = (bits >> 23) & 255, bits & 0x7FFFFF
    if exponent == 255:
        value = np.inf if mantissa == 0 else np.nan
    elif exponent == 0:
        value = math.ldexp(np.float64(mantissa), -149)
    else:
        value = math.ldexp(np.float64(mantissa | 0x800000), exponent - 150)
    return -value if bits >> 31 else value


@numba.njit(cache=True)
def _fill(buf, rows, i, kind, layout, values):
    """``values[i]`` from the payload of row `i` in the datagram's bytes `buf` (`layout[kind]`: (offset, code)
    per field)."""
    start = rows[i, 0] + rows[i, 2]  # the scan's POS + HEADER
    length = rows[i, 4]
    for k in range(layout.shape[1]):
        code = layout[kind, k, 1]
        if code == 0:
            break
        values[i, k] = _field(buf, start, length, layout[kind, k, 0], code)


@numba.njit(cache=True)
def _median(rings, s, ring, n):
    """`stream._median` (numpy's median) of the `n` values of one ring (sorted by insertion: at most `RATE_WINDOW`
    values, and quick to compile)."""
    ordered = np.empty(n)
    for k in range(n):
        value, j = rings[s, ring, k], k
        while j > 0 and ordered[j - 1] > value:
            ordered[j] = ordered[j - 1]
            j -= 1
        ordered[j] = value
    half = n // 2
    return ordered[half] if n % 2 else (ordered[half - 1] + ordered[half]) / 2.0


@numba.njit(cache=True)
def _push(ints, rings, s, ring, value):
    """Append to a ring of `RATE_WINDOW` (a deque of that maxlen: the oldest goes when it is full)."""
    size = rings.shape[2]
    pos = ints[s, RING_POS + ring]
    rings[s, ring, pos] = value
    ints[s, RING_POS + ring] = (pos + 1) % size
    if ints[s, RING_N + ring] < size:
        ints[s, RING_N + ring] += 1


@numba.njit(cache=True)
def _nearest_turn(angle, reference, two_pi):
    """`quadfdd.logs.conversions.nearest_turn` of two floats (round half to even)."""
    return angle + two_pi * np.rint((reference - angle) / two_pi)


@numba.njit(cache=True)
def _age_update(ints, floats, rings, s, a, min_intervals):
    """`_Age.update` of aged role `a` at the last ATTITUDE's time."""
    ints[s, FRESH_AGE + a] = 1
    if not ints[s, HAS_NOW]:
        return
    now = floats[s, NOW_MS]
    known = ints[s, HAS_AGE_LAST + a]
    if known and now <= floats[s, AGE_LAST + a]:
        return
    if known:
        _push(ints, rings, s, 1 + a, now - floats[s, AGE_LAST + a])
        ints[s, NEW_AGE + a] += 1
        n = ints[s, RING_N + 1 + a]
        if ints[s, NEW_AGE + a] >= min_intervals or not ints[s, HAS_MEDIAN + a] and n >= min_intervals:
            floats[s, AGE_MEDIAN + a] = _median(rings, s, 1 + a, n)
            ints[s, HAS_MEDIAN + a], ints[s, NEW_AGE + a] = 1, 0
    floats[s, AGE_LAST + a] = now
    ints[s, HAS_AGE_LAST + a] = 1


@numba.njit(cache=True)
def _stamped(ints, s, stamp, now):
    """`add_type`'s rule for a time-stamped message: False (counted out of order) when `now` is not newer than the
    last of its type; a stamp of 0 is no time."""
    if now == 0:
        return True
    last = ints[s, stamp]
    if last >= 0 and not 0 < (now - last) % UINT32 < HALF_UINT32:
        ints[s, OUT_OF_ORDER] += 1
        return False
    ints[s, stamp] = now
    return True


@numba.njit(cache=True)
def _restart_clock(ints, floats, rings, s, now, last):
    """`SampleAssembler._restart_clock`."""
    n = ints[s, RING_N + RATE_RING]
    period = _median(rings, s, RATE_RING, n) if n else 0.0
    floats[s, OFFSET_MS] += np.float64(last - now) + period
    ints[s, STAMP_ATTITUDE], ints[s, STAMP_TARGET], ints[s, STAMP_SERVO] = now, -1, -1
    ints[s, SETPOINT_MS] = ints[s, JUMP_MS] = -1
    ints[s, HAS + SETPOINT] = 0
    ints[s, BEHIND] = 0
    ints[s, CLOCK_RESTARTS] += 1


@numba.njit(cache=True)
def _attitude_in_order(ints, floats, rings, s, now, reset_ms):
    """`SampleAssembler._attitude_in_order`."""
    last = ints[s, STAMP_ATTITUDE]
    if last >= 0:
        ahead = (now - last) % UINT32
        if ahead >= HALF_UINT32 and last - now > reset_ms:
            ints[s, BEHIND] += 1
            if ints[s, BEHIND] == 2:
                _restart_clock(ints, floats, rings, s, now, last)
                return True
        else:
            ints[s, BEHIND] = 0
        if ahead == 0 or ahead >= HALF_UINT32:
            return False
        if ahead > reset_ms:
            jump = ints[s, JUMP_MS]
            if jump < 0 or not 0 < (now - jump) % UINT32 <= reset_ms:
                ints[s, JUMP_MS] = now
                return False
            ahead = (now - jump) % UINT32
        ints[s, JUMP_MS] = -1
        _push(ints, rings, s, RATE_RING, np.float64(ahead))
        if now < last:
            floats[s, OFFSET_MS] += np.float64(UINT32)
            ints[s, CLOCK_WRAPS] += 1
    ints[s, STAMP_ATTITUDE] = now
    return True


@numba.njit(cache=True)
def _decay_of(decay, dt):
    """The motor lag's decay over `dt` s from the table (NaN: not in it)."""
    size = decay.shape[1]
    h = np.int64(dt * 1e6) % size if dt < 1e12 else 0
    for _ in range(size):
        key = decay[0, h]
        if key != key:
            return np.nan
        if key == dt:
            return decay[1, h]
        h = (h + 1) % size
    return np.nan


@numba.njit(cache=True)
def _keep_decay(decay, dt, value):
    """Put the decay `value` of `dt` into the table (emptied when three quarters full)."""
    size = decay.shape[1]
    if decay[2, 0] >= 0.75 * size:
        decay[0, :] = np.nan
        decay[2, 0] = 0.0
    h = np.int64(dt * 1e6) % size if dt < 1e12 else 0
    while decay[0, h] == decay[0, h] and decay[0, h] != dt:
        h = (h + 1) % size
    if decay[0, h] != decay[0, h]:
        decay[2, 0] += 1.0
    decay[0, h], decay[1, h] = dt, value


@numba.njit(cache=True)
def _role(x, kind, checked, s, not_vehicle, consts_i, consts_f, ints, floats, rings):
    """`SampleAssembler.add_type` of a message other than ATTITUDE (its values `x`): END, or CHECK for the
    vehicle's first autopilot HEARTBEAT when not `checked` yet."""
    n_motors = consts_i[C_MOTORS]
    age = -1
    if kind == SERVO:
        if x[1] != 0:  # not port 0
            return END
        if not _stamped(ints, s, STAMP_SERVO, np.int64(x[0])):
            return END
        lo, hi = consts_f[C_PWM_LO], consts_f[C_PWM_HI]
        span = hi - lo
        for k in range(n_motors):
            u = (x[2 + k] - lo) / span
            floats[s, U + k] = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        role = age = MOTORS
    elif kind == SYS_STATUS:
        if x[0] == 0 or x[0] == 65535:
            return END
        floats[s, BATTERY_V] = x[0] / 1000.0
        role = age = BATTERY
    elif kind == BATTERY_STATUS:
        total, cells = 0.0, 0
        for k in range(10):
            if x[1 + k] != 65535:
                total += x[1 + k]
                cells += 1
        if x[0] != 0 or cells == 0 or not total > 0:
            return END
        floats[s, BATTERY_V] = total / 1000.0
        role = age = BATTERY
    elif kind == HEARTBEAT:
        mav_type, autopilot = np.int64(x[0]), np.int64(x[1])
        if autopilot == 8 or not_vehicle[mav_type & 255]:  # not `heartbeat_is_autopilot`
            return END
        if not checked and ints[s, RECEIVED + HEARTBEAT] == 0:
            return CHECK
        ints[s, ARMED_VALUE] = 1 if np.int64(x[2]) & 128 else 0
        role = ARMED
    elif kind == EXTENDED_SYS_STATE:
        if x[0] == 0:
            return END
        ints[s, LANDED_VALUE] = 1 if x[0] == 1 else 0
        role = LANDED
    elif kind == ESC:
        if n_motors > 4:
            return END
        for k in range(n_motors):
            floats[s, ESC_VALUES + k] = abs(x[k]) * consts_f[C_RPM]
        role = age = ESC_ROLE
    else:  # ATTITUDE_TARGET: `quaternion_to_euler` of one quaternion, in the same operations
        w, qx, qy, qz = x[1], x[2], x[3], x[4]
        if w == 0 and qx == 0 and qy == 0 and qz == 0:
            return END
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        w, qx, qy, qz = w / norm, qx / norm, qy / norm, qz / norm
        sine = 2.0 * (w * qy - qz * qx)
        psi = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        theta = math.asin(-1.0 if sine < -1.0 else (1.0 if sine > 1.0 else sine))
        phi = math.atan2(2.0 * (w * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        if not (np.isfinite(psi) and np.isfinite(theta) and np.isfinite(phi)):
            ints[s, NON_FINITE] += 1
            return END
        ms = np.int64(x[0])
        if not _stamped(ints, s, STAMP_TARGET, ms):
            return END
        if ms == 0:
            ms = max(ints[s, STAMP_ATTITUDE], 0)
        ints[s, SETPOINT_MS] = ms
        floats[s, SETPOINT_VALUES], floats[s, SETPOINT_VALUES + 1], floats[s, SETPOINT_VALUES + 2] = psi, theta, phi
        role = age = SETPOINT
    ints[s, RECEIVED + kind] += 1
    ints[s, HAS + role] = 1
    if age >= 0:
        _age_update(ints, floats, rings, s, age, consts_i[C_MIN_INTERVALS])
    return END


@numba.njit(cache=True)
def _attitude(x, s, consts_i, consts_f, ints, floats, rings, decay, out):
    """`SampleAssembler._add_attitude` up to the rotor speeds: END (no sample), or what `_finish` returns; DECAY
    when the motor lag's decay over the interval (`out[OUT_DT]`) is not in the table."""
    for k in range(1, 7):
        if not np.isfinite(x[k]):
            ints[s, NON_FINITE] += 1
            return END
    ms = np.int64(x[0])
    if not _attitude_in_order(ints, floats, rings, s, ms, consts_i[C_RESET_MS]):
        ints[s, OUT_OF_ORDER] += 1
        return END
    ints[s, RECEIVED + ATTITUDE] += 1
    now = np.float64(ms) + floats[s, OFFSET_MS]
    floats[s, NOW_MS], ints[s, HAS_NOW] = now, 1
    measured = ints[s, HAS + BATTERY]
    if not ints[s, HAS + MOTORS] or not measured and not consts_i[C_ASSUMED]:
        ints[s, INCOMPLETE] += 1
        return END
    battery = floats[s, BATTERY_V] if measured else consts_f[C_BATTERY]
    n = consts_i[C_MOTORS]
    t = now / 1000.0
    psi, phi = x[1], x[3]
    if ints[s, HAS_LAST]:  # yaw and roll continuous through +-180 degrees
        psi = _nearest_turn(psi, floats[s, LAST_PSI], consts_f[C_TWO_PI])
        phi = _nearest_turn(phi, floats[s, LAST_PHI], consts_f[C_TWO_PI])
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = t, psi, x[2], phi, x[4], x[5], x[6]
    for k in range(n):
        out[7 + k] = floats[s, U + k] * battery
    out[7 + 2 * n] = battery
    out[OUT_MEASURED_BATTERY], out[OUT_MS] = measured, np.float64(ms)
    if ints[s, HAS + ESC_ROLE]:
        out[OUT_MODE] = 0.0  # measured rotor speeds
    elif not ints[s, HAS_LAST]:
        out[OUT_MODE] = 1.0  # the steady state
    else:  # the previous sample's voltages held until now
        out[OUT_MODE] = 2.0
        dt = t - floats[s, LAST_T]
        dt = 0.0 if 0.0 > dt else dt
        a = _decay_of(decay, dt)
        if a != a:
            out[OUT_DT] = dt
            return DECAY
        return _finish(s, a, consts_i, consts_f, ints, floats, out)
    return _finish(s, 0.0, consts_i, consts_f, ints, floats, out)


@numba.njit(cache=True)
def _finish(s, a, consts_i, consts_f, ints, floats, out):
    """The rest of `_add_attitude` from the rotor speeds (`a`: the motor lag's decay): SAMPLE, END (withheld)
    or NO_SETPOINT."""
    n = consts_i[C_MOTORS]
    mode, k_omega = out[OUT_MODE], consts_f[C_K_OMEGA]
    for k in range(n):
        if mode == 0.0:
            out[7 + n + k] = floats[s, ESC_VALUES + k]
        elif mode == 1.0:
            out[7 + n + k] = k_omega * out[7 + k]
        else:
            out[7 + n + k] = a * floats[s, LAST_OMEGA + k] + (1.0 - a) * (k_omega * floats[s, LAST_VOLTS + k])
    out[OUT_ARMED] = ints[s, ARMED_VALUE] if ints[s, HAS + ARMED] else -1.0
    out[OUT_LANDED] = ints[s, LANDED_VALUE] if ints[s, HAS + LANDED] else -1.0
    floats[s, LAST_T], floats[s, LAST_PSI], floats[s, LAST_PHI] = out[0], out[1], out[3]
    for k in range(n):
        floats[s, LAST_OMEGA + k], floats[s, LAST_VOLTS + k] = out[7 + n + k], out[7 + k]
    ints[s, HAS_LAST] = 1
    now = floats[s, NOW_MS]
    repaired = 0.0
    for role in range(N_AGED):  # as any(): the roles after the first stale one keep their fresh mark
        if not ints[s, HAS + role]:
            continue
        if ints[s, FRESH_AGE + role]:
            ints[s, FRESH_AGE + role] = 0
        elif (ints[s, HAS_MEDIAN + role] and ints[s, HAS_AGE_LAST + role]
              and now - floats[s, AGE_LAST + role] > consts_f[C_LOST_PERIODS] * floats[s, AGE_MEDIAN + role]):
            repaired = 1.0
            ints[s, STALE] += 1
            break
    out[OUT_REPAIRED] = repaired
    ms = np.int64(out[OUT_MS])
    out[OUT_REFS] = 0.0
    if ints[s, HAS + SETPOINT] and ints[s, SETPOINT_MS] >= 0 and (ms - ints[s, SETPOINT_MS]) % UINT32 <= consts_f[C_HOLD_MS]:
        two_pi = consts_f[C_TWO_PI]
        out[OUT_REFS] = 1.0
        out[OUT_PSI_REF] = _nearest_turn(floats[s, SETPOINT_VALUES], out[1], two_pi)
        out[OUT_THETA_REF] = floats[s, SETPOINT_VALUES + 1]
        out[OUT_PHI_REF] = _nearest_turn(floats[s, SETPOINT_VALUES + 2], out[3], two_pi)
    elif consts_i[C_NEEDS_SETPOINT]:  # withheld
        if ints[s, HAS + SETPOINT]:
            ints[s, STALE_SETPOINT] += 1
            return END
        ints[s, NO_SETPOINT_YET] += 1
        if ints[s, FIRST_COMPLETE_MS] < 0:
            ints[s, FIRST_COMPLETE_MS] = ms
        elif ms - ints[s, FIRST_COMPLETE_MS] > consts_f[C_WAIT_MS]:
            return NO_SETPOINT
        return END
    ints[s, SAMPLES] += 1
    return SAMPLE


@numba.njit(cache=True)
def _assemble(i, s, checked, rows, buf, from_buf, values, layout, kind_of, not_vehicle, consts_i, consts_f, ints, floats,
              rings, decay, out):
    """`SampleAssembler.add_type` of row `i`, admitted for system `s`: END, or a status that stops the call."""
    kind = kind_of[rows[i, MSGID]]
    if kind == 0:
        return END
    if from_buf:
        _fill(buf, rows, i, kind, layout, values)
    if kind == ATTITUDE:
        return _attitude(values[i], s, consts_i, consts_f, ints, floats, rings, decay, out)
    return _role(values[i], kind, checked, s, not_vehicle, consts_i, consts_f, ints, floats, rings)


@numba.njit(cache=True)
def feed_rows(rows, start, now, slot, resume, system, value, buf, values, layout, ids, systems, components, tracks,
              last_time, seen, hits, meta, consts_i, consts_f, ints, floats, rings, decay, out):
    """Admit ``rows[start:]`` (`quadfdd.mavlink.links_compiled.admit_rows`' arguments) and assemble each row admitted
    into its vehicle's sample, up to the first sample completed or the first row that needs Python. `resume`
    says how row `start` is taken (`FRESH`; `ADMITTED` or `CHECKED` for `system`; `DECAYED`: its ATTITUDE's decay
    is `value`). The values of a row are read from the datagram's bytes `buf` into ``values[i]``, else (`buf`
    empty) they are there already. `ids`: per message id, the links' code (`code_of`) and the assembly's
    (`kind_of`). Returns ``(row, status, system)``: the row of a SAMPLE (in `out`) or of a stop
    (GROW: not taken; CHECK: its HEARTBEAT; DECAY: the interval in ``out[OUT_DT]``; NO_SETPOINT), or at the END
    the system of the last row when it was admitted (else 0)."""
    timed = now == now
    code_of, kind_of = ids[0], ids[1]
    not_vehicle, rules, from_buf = consts_i[C_NOT_VEHICLE:], consts_f[C_RULES:], buf.shape[0] > 0
    i, last = start, 0
    if resume != FRESH:
        if resume == DECAYED:
            _keep_decay(decay, out[OUT_DT], value)
            status = _finish(system, value, consts_i, consts_f, ints, floats, out)
        else:
            status = _assemble(i, system, resume == CHECKED, rows, buf, from_buf, values, layout, kind_of, not_vehicle,
                               consts_i, consts_f, ints, floats, rings, decay, out)
        if status != END:
            return i, status, system
        i, last = i + 1, system
    for j in range(i, rows.shape[0]):
        s = admit_row(rows, j, now, timed, slot, code_of, not_vehicle, rules, systems, components, tracks, last_time,
                      seen, hits, meta)
        if s < 0:
            return j, GROW, 0
        last = s
        if s:
            status = _assemble(j, s, False, rows, buf, from_buf, values, layout, kind_of, not_vehicle, consts_i, consts_f,
                               ints, floats, rings, decay, out)
            if status != END:
                return j, status, s
    return rows.shape[0], END, last
