"""The closed loop of `simulate` compiled with numba: one integrator per run, runs in parallel threads.

Imported only when numba is installed (the ``speed`` extra). Each run steps through the same
sequence as the numpy loop in `quadfdd.plant.simulate` (sensors, derivative filter, LQR, drive and
actuator faults, logging, one RK4 step of `dynamics.full_dynamics` with the inputs held, the
Ornstein–Uhlenbeck disturbance) with the same arithmetic in the same order, on scalars and buffers
allocated once per run; the random numbers are drawn beforehand by the caller in the numpy loop's
order. The reference `x_ref` is (n_refs, 1 or n_runs, 6): constant or one per control step, alike for
every run or one per run. The numpy loop is the reference it is tested against (1e-10). Plain (not ``parallel``) numba
that releases the GIL: it compiles in seconds, and the caller splits the runs over threads.
"""

from __future__ import annotations

import numba
import numpy as np

N_BODY = 6


@numba.njit(cache=True, nogil=True, inline="always")
def _aero(omega_of_v, v, thrust, drag, c, tau):
    """Aerodynamic torques at the steady rotor speeds of voltages `v` (for `dynamics.fault_torque`)."""
    m = v.shape[0]
    drive_gain, emf = c[0, 0], c[0, 1]
    yaw = 0.0
    pitch = 0.0
    roll = 0.0
    for i in range(m):
        omega = drive_gain * v[i] / (emf + drag[i])
        omega_of_v[i] = omega
        yaw += c[1, i] * drag[i] * omega
        t = thrust[i] * omega
        pitch += c[2, i] * t
        roll += c[3, i] * t
    tau[0], tau[1], tau[2] = -yaw, pitch, roll


@numba.njit(cache=True, nogil=True)
def _run(r, x0, c, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck, stuck_value,
         sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf, dist0,
         noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates_log, volts, volts_cmd, tau_f):
    m = x0.shape[1] - N_BODY
    nx = N_BODY + m + (m if vibrating else 0)
    v_base, v_min, v_max = limits[0], limits[1], limits[2]
    encoder_step, filter_rates = sensor[0], sensor[1] > 0.5
    x = np.empty(nx)
    x[:N_BODY + m] = x0[r]
    if vibrating:
        x[N_BODY + m:] = angle0[r]
    kk, xs = np.empty((4, nx)), np.empty(nx)
    drive_gain, emf, jxx, jyy, jzz = c[0, 0], c[0, 1], c[0, 2], c[0, 3], c[0, 4]
    ha = 0.5 * dt
    refs = x_ref.shape[0]
    rr_ref = r if x_ref.shape[1] > 1 else 0  # a reference per run, or one for all
    z = np.zeros((3, 2))
    ang, rate, x_hat, d = np.empty(3), np.empty(3), np.empty(6), np.empty(3)
    vc, v, amp = np.empty(m), np.empty(m), np.empty(m)
    stuck_at = stuck_value[r].copy()
    w_tmp, tau_a, tau_n = np.empty(m), np.empty(3), np.empty(3)
    scale = np.sqrt(1 - phi_ou**2)
    # views made once per run (each view costs reference counting in the step loop)
    thrust_h, drag_h, inertia_h = healthy[0, r], healthy[1, r], healthy[2, r]
    thrust_d, drag_d, inertia_d = damaged[0, r], damaged[1, r], damaged[2, r]
    thrust, drag, inertia = thrust_h.copy(), drag_h.copy(), inertia_h.copy()
    rotors_damaged = False
    x_body = x[:N_BODY + m]
    for j in range(3):
        d[j] = dist0[r, j]
    for k in range(n_steps):
        t = k * dt
        active = t >= onset[r] - 1e-12
        since = t - onset[r] if active else 0.0
        # sensors: quantised encoders (+ sensor faults), the derivative filter
        for j in range(3):
            a = x[j]
            if encoder_step != 0:
                a = np.rint(a / encoder_step) * encoder_step
            ang[j] = a + (sensor_bias[r, j] + sensor_drift[r, j] * since if active else 0.0)
        for j in range(3):
            rate[j] = z[j, 0] * cf[0] + z[j, 1] * cf[1]
            z0, z1 = z[j, 0], z[j, 1]
            z[j, 0] = z0 * ad[0, 0] + z1 * ad[0, 1] + ang[j] * bd[0]
            z[j, 1] = z0 * ad[1, 0] + z1 * ad[1, 1] + ang[j] * bd[1]
        for j in range(3):
            x_hat[j] = ang[j]
            x_hat[3 + j] = rate[j] if filter_rates else x[3 + j]
        # controller
        kr = min(k, refs - 1)
        for i in range(m):
            s = 0.0
            for j in range(6):
                s += (x_ref[kr, rr_ref, j] - x_hat[j]) * gain[i, j]
            vc[i] = min(max(v_base + s, v_min), v_max)
        # drive and actuator faults
        for i in range(m):
            vi = drive_gain_f[r, i] * vc[i] + drive_bias[r, i] if active else vc[i]
            if stuck[r, i] and active:
                if np.isnan(stuck_at[i]):
                    stuck_at[i] = vi
                vi = stuck_at[i]
            v[i] = min(max(vi, v_min), v_max)
        if active != rotors_damaged:  # the rotors' constants in buffers, copied when the fault sets in
            rotors_damaged = active
            for i in range(m):
                thrust[i] = thrust_d[i] if active else thrust_h[i]
                drag[i] = drag_d[i] if active else drag_h[i]
                inertia[i] = inertia_d[i] if active else inertia_h[i]
        if k % every == 0:
            jl = k // every
            for i in range(N_BODY + m):
                state[r, jl, i] = x_body[i]
            for j in range(3):
                angles[r, jl, j] = ang[j]
                rates_log[r, jl, j] = x_hat[3 + j]
            for i in range(m):
                volts[r, jl, i] = v[i]
                volts_cmd[r, jl, i] = vc[i]
            _aero(w_tmp, v, thrust, drag, c, tau_a)
            _aero(w_tmp, vc, thrust_h, drag_h, c, tau_n)
            for j in range(3):
                tau_f[r, jl, j] = tau_a[j] - tau_n[j]
        if k == n_steps - 1:
            break
        for i in range(m):
            amp[i] = vib_amp[r, i] if active else 0.0
        # one RK4 step with the inputs and the disturbance held: stage st evaluates the derivative at
        # xs (x itself, then x + ha k1, x + ha k2, x + dt k3) into kk[st]. The derivative is written out
        # here rather than called: an array passed to a function costs reference counting (atomic
        # operations) on every call, four times a step
        for i in range(nx):
            xs[i] = x[i]
        for st in range(4):
            if st > 0:
                hs = dt if st == 3 else ha
                for i in range(nx):
                    xs[i] = x[i] + hs * kk[st - 1, i]
            # `dynamics.full_dynamics` (and `simulate._with_imbalance` when vibrating)
            yaw = 0.0
            pitch = 0.0
            roll = 0.0
            h = 0.0
            h_dot = 0.0
            vib_pitch = 0.0
            vib_roll = 0.0
            for i in range(m):
                omega = xs[N_BODY + i]
                omega_dot = (drive_gain * v[i] - (emf + drag[i]) * omega) / inertia[i]
                kk[st, N_BODY + i] = omega_dot
                yaw += c[1, i] * drag[i] * omega
                t_i = thrust[i] * omega
                pitch += c[2, i] * t_i
                roll += c[3, i] * t_i
                h += c[1, i] * inertia[i] * omega
                h_dot += c[1, i] * inertia[i] * omega_dot
                if vibrating:
                    mag = amp[i] * omega**2
                    vib_pitch += mag * np.cos(xs[N_BODY + m + i])
                    vib_roll += mag * np.sin(xs[N_BODY + m + i])
                    kk[st, N_BODY + m + i] = c[1, i] * omega
            rr, qq, pp = xs[3], xs[4], xs[5]
            # (aerodynamic + body gyroscopic + rotor gyroscopic) + disturbance, as in full_dynamics
            tau_yaw = -yaw + (jxx - jyy) * qq * pp + -h_dot
            tau_pitch = pitch + (jzz - jxx) * rr * pp + pp * h
            tau_roll = roll + (jyy - jzz) * rr * qq + -qq * h
            if vibrating:
                tau_yaw = tau_yaw + (d[0] + 0.0)
                tau_pitch = tau_pitch + (d[1] + vib_pitch)
                tau_roll = tau_roll + (d[2] + vib_roll)
            else:
                tau_yaw = tau_yaw + d[0]
                tau_pitch = tau_pitch + d[1]
                tau_roll = tau_roll + d[2]
            kk[st, 0], kk[st, 1], kk[st, 2] = rr, qq, pp
            kk[st, 3], kk[st, 4], kk[st, 5] = tau_yaw / jzz, tau_pitch / jyy, tau_roll / jxx
        h6 = dt / 6.0
        for i in range(nx):
            x[i] = x[i] + h6 * (kk[0, i] + 2 * kk[1, i] + 2 * kk[2, i] + kk[3, i])
        for j in range(3):
            d[j] = phi_ou * d[j] + scale * d_sigma[j] * noise[k, r, j]


@numba.njit(cache=True, nogil=True)
def closed_loop(first, stop, x0, c, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck, stuck_value,
                sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf, dist0,
                noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates, volts, volts_cmd, tau_f):
    """The closed loop of runs first..stop−1; fills their rows of the log arrays (n_runs, samples, ·).

    Releases the GIL: the caller runs disjoint ranges of runs in threads."""
    for r in range(first, stop):
        _run(r, x0, c, limits, healthy, damaged, onset, drive_gain_f, drive_bias, stuck, stuck_value,
             sensor_bias, sensor_drift, vib_amp, angle0, vibrating, gain, x_ref, sensor, ad, bd, cf, dist0,
             noise, d_sigma, phi_ou, dt, every, n_steps, state, angles, rates, volts, volts_cmd, tau_f)
