"""The closed loop of `simulate` compiled with numba: runs side by side in lanes, lanes in threads.

Imported only when numba is installed (the ``speed`` extra). Each run steps through the same
sequence as the numpy loop in `quadfdd.plant.simulate` (sensors, derivative filter, LQR, drive and
actuator faults, logging, one RK4 step of `dynamics.full_dynamics` with the inputs held, the
Ornstein–Uhlenbeck disturbance) with the same functions: every force, torque, sensor model, fault and
the control law is one elementwise function of `plant.dynamics`, `plant.faults`, `plant.controller`
or `vehicle.sensors` that numba compiles here and numpy calls there. This module only composes them
(sums over the rotors, the fault switches, RK4). Up to `LANES` runs are
stepped together, every quantity an array over them and every statement a loop over them, so that the
processor overlaps their arithmetic (one run's step waits on its previous one); buffers are allocated
once per block of runs. The random numbers are drawn beforehand by the caller in the numpy loop's
order. The reference `x_ref` is (n_refs, 1 or n_runs, 6): constant or one per control step, alike for
every run or one per run. The numpy loop is the reference it is tested against (1e-10). Plain (not
``parallel``) numba that releases the GIL: the caller splits the runs over threads. numpy's error
model: a division by zero gives inf or NaN as in the numpy loop, and no check of each divisor stands
in the way of running the lanes' divisions side by side (the same numbers, faster: `benchmarks/simulate.py`
measures the loop, the README's performance table holds what it measured).
"""

from __future__ import annotations

import numba
import numpy as np

from quadfdd.plant import controller, dynamics, faults
from quadfdd.vehicle import sensors

N_BODY = 6
#: runs stepped side by side: many runs gain from overlapping their arithmetic, one run alone loses (the
#: lanes' loops then cost more than they overlap); `benchmarks/simulate.py` measures both
LANES = 128


def _jit(f):
    """The elementwise physics function `f`, compiled to be inlined into the loop."""
    return numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")(f)


_rotor_accel = _jit(dynamics.rotor_accel)
_steady_speed = _jit(dynamics.rotor_steady_speed)
_rotor_shares = _jit(dynamics.rotor_shares)
_aerodynamic = _jit(dynamics.aerodynamic)
_body_gyroscopic = _jit(dynamics.body_gyroscopic)
_rotor_gyroscopic = _jit(dynamics.rotor_gyroscopic)
_restoring = _jit(dynamics.restoring)
_disturbance_step = _jit(dynamics.disturbance_step)
_saturate = _jit(dynamics.saturate)
_drive_output = _jit(faults.drive_output)
_sensor_error = _jit(faults.sensor_error)
_imbalance = _jit(faults.imbalance)
_lqr_law = _jit(controller.lqr_law)
_quantize = _jit(sensors.quantize)
_filter_step = _jit(sensors.filter_step)


@numba.njit(cache=True, nogil=True, inline="always", error_model="numpy")
def _aero(omega_of_v, v, thrust, drag, c, tau):
    """Aerodynamic torques at the steady rotor speeds of voltages `v` (for `dynamics.fault_torque`)."""
    m = v.shape[0]
    drive_gain, emf = c[0, 0], c[0, 1]
    yaw = 0.0
    pitch = 0.0
    roll = 0.0
    for i in range(m):
        omega = _steady_speed(drive_gain, emf, drag[i], v[i])
        omega_of_v[i] = omega
        d, p, r, _, _ = _rotor_shares(c[1, i], c[2, i], c[3, i], thrust[i], drag[i], 0.0, omega, 0.0)
        yaw += d
        pitch += p
        roll += r
    tau[0], tau[1], tau[2] = _aerodynamic(yaw, pitch, roll)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _lanes(r0, r1, x0, c, restoring, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck, stuck_value,
           sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf, dist0,
           noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates_log, volts, volts_cmd, tau_f):
    """Runs r0..r1−1 as lanes: every quantity of the loop is an array (…, lanes), each statement a loop
    over the lanes, so that the compiler can run several runs' arithmetic side by side (one run's steps
    are a chain of divisions and sums that each wait on the previous one). Each lane's arithmetic is the
    one-run loop's, in the same order: the numbers do not depend on the lanes."""
    B = r1 - r0
    m = x0.shape[1] - N_BODY
    nbm = N_BODY + m
    nx = nbm + (m if vibrating else 0)
    v_base, v_min, v_max = limits[0], limits[1], limits[2]
    encoder_step, filter_rates = sensor[0], sensor[1] > 0.5
    drive_gain, emf, jxx, jyy, jzz = c[0, 0], c[0, 1], c[0, 2], c[0, 3], c[0, 4]
    ha = 0.5 * dt
    h6 = dt / 6.0
    refs = x_ref.shape[0]
    per_run_ref = x_ref.shape[1] > 1
    scale = np.sqrt(1 - phi_ou**2)
    X = np.empty((nx, B))
    XS = np.empty((nx, B))
    KK = np.empty((4, nx, B))
    Z0, Z1 = np.zeros((3, B)), np.zeros((3, B))
    D = np.empty((3, B))
    STK = np.empty((m, B))
    TH, DR, IN = np.empty((m, B)), np.empty((m, B)), np.empty((m, B))
    THH, DRH, INH = np.empty((m, B)), np.empty((m, B)), np.empty((m, B))
    THD, DRD, IND = np.empty((m, B)), np.empty((m, B)), np.empty((m, B))
    DG, DB, VIB = np.empty((m, B)), np.empty((m, B)), np.empty((m, B))
    STUCK = np.empty((m, B), dtype=np.bool_)
    SB, SD = np.empty((3, B)), np.empty((3, B))
    ON = np.empty(B)
    DAM = np.zeros(B, dtype=np.bool_)
    ACT = np.empty(B, dtype=np.bool_)
    SINCE = np.empty(B)
    ANG, RATE, XH = np.empty((3, B)), np.empty((3, B)), np.empty((6, B))
    VC, V, AMP = np.empty((m, B)), np.empty((m, B)), np.empty((m, B))
    S = np.empty(B)
    YAW, PIT, ROL, H, HD, VP, VR = np.empty(B), np.empty(B), np.empty(B), np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    XR = np.empty((6, B))
    for b in range(B):
        r = r0 + b
        for i in range(nbm):
            X[i, b] = x0[r, i]
        if vibrating:
            for i in range(m):
                X[nbm + i, b] = angle0[r, i]
        for j in range(3):
            D[j, b] = dist0[r, j]
            SB[j, b] = sensor_bias[r, j]
            SD[j, b] = sensor_drift[r, j]
        for i in range(m):
            STK[i, b] = stuck_value[r, i]
            THH[i, b], DRH[i, b], INH[i, b] = healthy[0, r, i], healthy[1, r, i], healthy[2, r, i]
            THD[i, b], DRD[i, b], IND[i, b] = damaged[0, r, i], damaged[1, r, i], damaged[2, r, i]
            TH[i, b], DR[i, b], IN[i, b] = THH[i, b], DRH[i, b], INH[i, b]
            DG[i, b], DB[i, b], VIB[i, b] = drive_gain_f[r, i], drive_bias[r, i], vib_amp[r, i]
            STUCK[i, b] = stuck[r, i]
        ON[b] = onset[r]
    w_tmp, tau_a, tau_n = np.empty(m), np.empty(3), np.empty(3)
    v1, t1, d1, vc1 = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    for k in range(n_steps):
        t = k * dt
        kr = min(k, refs - 1)
        for b in range(B):
            a_ = t >= ON[b] - 1e-12
            ACT[b] = a_
            SINCE[b] = t - ON[b] if a_ else 0.0
        # sensors
        for j in range(3):
            for b in range(B):
                a = _quantize(X[j, b], encoder_step)
                ANG[j, b] = a + (_sensor_error(SB[j, b], SD[j, b], SINCE[b]) if ACT[b] else 0.0)
        for j in range(3):
            for b in range(B):
                RATE[j, b], Z0[j, b], Z1[j, b] = _filter_step(Z0[j, b], Z1[j, b], ANG[j, b], ad, bd, cf)
        for j in range(3):
            for b in range(B):
                XH[j, b] = ANG[j, b]
                XH[3 + j, b] = RATE[j, b] if filter_rates else X[3 + j, b]
        # controller
        for j in range(6):
            for b in range(B):
                XR[j, b] = x_ref[kr, r0 + b if per_run_ref else 0, j]
        for i in range(m):
            for b in range(B):
                S[b] = 0.0
            for j in range(6):
                g = gain[i, j]
                for b in range(B):
                    S[b] += (XR[j, b] - XH[j, b]) * g
            for b in range(B):
                VC[i, b] = _lqr_law(v_base, S[b], v_min, v_max)
        # drive and actuator faults
        for i in range(m):
            for b in range(B):
                vi = _drive_output(DG[i, b], DB[i, b], VC[i, b]) if ACT[b] else VC[i, b]
                if STUCK[i, b] and ACT[b]:
                    if np.isnan(STK[i, b]):
                        STK[i, b] = vi
                    vi = STK[i, b]
                V[i, b] = _saturate(vi, v_min, v_max)
        for b in range(B):
            if ACT[b] != DAM[b]:
                DAM[b] = ACT[b]
                for i in range(m):
                    TH[i, b] = THD[i, b] if ACT[b] else THH[i, b]
                    DR[i, b] = DRD[i, b] if ACT[b] else DRH[i, b]
                    IN[i, b] = IND[i, b] if ACT[b] else INH[i, b]
        if k % every == 0:
            jl = k // every
            for b in range(B):
                r = r0 + b
                for i in range(nbm):
                    state[r, jl, i] = X[i, b]
                for j in range(3):
                    angles[r, jl, j] = ANG[j, b]
                    rates_log[r, jl, j] = XH[3 + j, b]
                for i in range(m):
                    volts[r, jl, i] = V[i, b]
                    volts_cmd[r, jl, i] = VC[i, b]
                    v1[i], t1[i], d1[i], vc1[i] = V[i, b], TH[i, b], DR[i, b], VC[i, b]
                _aero(w_tmp, v1, t1, d1, c, tau_a)
                for i in range(m):
                    t1[i], d1[i] = THH[i, b], DRH[i, b]
                _aero(w_tmp, vc1, t1, d1, c, tau_n)
                for j in range(3):
                    tau_f[r, jl, j] = tau_a[j] - tau_n[j]
        if k == n_steps - 1:
            break
        for i in range(m):
            for b in range(B):
                AMP[i, b] = VIB[i, b] if ACT[b] else 0.0
        for i in range(nx):
            for b in range(B):
                XS[i, b] = X[i, b]
        for st in range(4):
            if st > 0:
                hs = dt if st == 3 else ha
                for i in range(nx):
                    for b in range(B):
                        XS[i, b] = X[i, b] + hs * KK[st - 1, i, b]
            for b in range(B):
                YAW[b] = 0.0
                PIT[b] = 0.0
                ROL[b] = 0.0
                H[b] = 0.0
                HD[b] = 0.0
                VP[b] = 0.0
                VR[b] = 0.0
            for i in range(m):
                c1, c2, c3 = c[1, i], c[2, i], c[3, i]
                for b in range(B):
                    omega = XS[N_BODY + i, b]
                    omega_dot = _rotor_accel(drive_gain, emf, DR[i, b], IN[i, b], omega, V[i, b])
                    KK[st, N_BODY + i, b] = omega_dot
                    d, p, r, h, hd = _rotor_shares(c1, c2, c3, TH[i, b], DR[i, b], IN[i, b], omega, omega_dot)
                    YAW[b] += d
                    PIT[b] += p
                    ROL[b] += r
                    H[b] += h
                    HD[b] += hd
                if vibrating:
                    for b in range(B):
                        p, r, rate = _imbalance(AMP[i, b], c1, XS[N_BODY + i, b], XS[nbm + i, b])
                        VP[b] += p
                        VR[b] += r
                        KK[st, nbm + i, b] = rate
            for b in range(B):
                rr, qq, pp = XS[3, b], XS[4, b], XS[5, b]
                ay, ap, ar = _aerodynamic(YAW[b], PIT[b], ROL[b])
                by, bp, br = _body_gyroscopic(jxx, jyy, jzz, rr, qq, pp)
                gy, gp, gr = _rotor_gyroscopic(qq, pp, H[b], HD[b])
                tau_yaw = ay + by + gy
                tau_pitch = ap + bp + gp
                tau_roll = ar + br + gr
                if vibrating:
                    tau_yaw = tau_yaw + (D[0, b] + 0.0)
                    tau_pitch = tau_pitch + (D[1, b] + VP[b])
                    tau_roll = tau_roll + (D[2, b] + VR[b])
                else:
                    tau_yaw = tau_yaw + D[0, b]
                    tau_pitch = tau_pitch + D[1, b]
                    tau_roll = tau_roll + D[2, b]
                tau_yaw = tau_yaw + _restoring(jzz, restoring[0, 0], restoring[1, 0], XS[0, b])
                tau_pitch = tau_pitch + _restoring(jyy, restoring[0, 1], restoring[1, 1], XS[1, b])
                tau_roll = tau_roll + _restoring(jxx, restoring[0, 2], restoring[1, 2], XS[2, b])
                KK[st, 0, b], KK[st, 1, b], KK[st, 2, b] = rr, qq, pp
                KK[st, 3, b], KK[st, 4, b], KK[st, 5, b] = tau_yaw / jzz, tau_pitch / jyy, tau_roll / jxx
        for i in range(nx):
            for b in range(B):
                X[i, b] = X[i, b] + h6 * (KK[0, i, b] + 2 * KK[1, i, b] + 2 * KK[2, i, b] + KK[3, i, b])
        for j in range(3):
            sj = scale * d_sigma[j]
            for b in range(B):
                D[j, b] = _disturbance_step(D[j, b], phi_ou, sj, noise[k, r0 + b, j])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def closed_loop(first, stop, x0, c, restoring, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck, stuck_value,
                sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf, dist0,
                noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates, volts, volts_cmd, tau_f):
    """The closed loop of runs first..stop−1, `LANES` at a time; fills their rows of the log arrays
    (n_runs, samples, ·).

    Releases the GIL: the caller runs disjoint ranges of runs in threads."""
    for r0 in range(first, stop, LANES):
        _lanes(r0, min(r0 + LANES, stop), x0, c, restoring, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck,
               stuck_value, sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf,
               dist0, noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates, volts, volts_cmd, tau_f)
