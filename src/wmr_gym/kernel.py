"""The compiled closed-loop kernel: one implementation behind simulate, rollout and the envs.

Every batch array has the batch axis first, one row per member, and each member carries its own
gains, plant parameters, the controller's nominal parameters, reference, torque limit and state,
so that a batch can mix (gains, scenario variant) pairs and separate plant from model.

Timing: samples t_k = k dt, k = 0..N. At each sample the controller sees the state, its torques
are saturated and held over [t_k, t_k + dt) while a fixed-step RK4 advances the plant; the last
sample t_N is evaluated (for the metrics and the trajectory row) but not integrated past.

A member whose state or torque turns non-finite, or whose state leaves the bounds below, stops
where it is and is flagged diverged; its metrics cover the samples before that.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ._jit import jit, parallel_jit
from .angles import angle_of
from .controllers.backstepping import backstepping_torques
from .controllers.kinematic import frame_error, velocity_command
from .controllers.pid import pid_output
from .dynamics import posture_rate, state_rate, velocity_rate, wheel_torques
from .params import COM_OFFSET
from .references import reference_frame

BACKSTEPPING, PID, TORQUE = 0, 1, 2
CONTROLLER_KINDS = {"backstepping": BACKSTEPPING, "pid": PID, "torque": TORQUE}
MAX_GAINS = 9
N_CONTROLLER_STATE = 4  # integral of z1, integral of z2, previous z1, previous z2

# Bounds beyond which a state counts as diverged (far above anything a working loop reaches: the
# paper's gains on paper-offset with unbounded torque command speeds of about 800 m/s).
MAX_SPEED = 1e4  # m/s
MAX_YAW_RATE = 1e5  # rad/s
MAX_DISTANCE = 1e6  # m, on either coordinate

TRACKING_TOLERANCE_POSITION = 0.02  # m
TRACKING_TOLERANCE_HEADING = 0.02  # rad
VELOCITY_SETTLING_FRACTION = 0.02  # the paper's 2% criterion

TRAJECTORY_COLUMNS = (
    "t",
    "x",
    "y",
    "theta",
    "v",
    "omega",
    "tau_r",
    "tau_l",
    "e1",
    "e2",
    "e3",
    "z1",
    "z2",
    "v_c",
    "omega_c",
)
N_COLUMNS = len(TRAJECTORY_COLUMNS)

METRIC_NAMES = (
    "settling_time_velocity",
    "settling_time_tracking",
    "peak_torque",
    "itae_position",
    "iae_position",
    "itae_heading",
    "iae_heading",
    "energy",
    "final_position_error",
    "final_heading_error",
    "diverged",
)
N_METRICS = len(METRIC_NAMES)

# Running accumulators of the metrics, one row per member.
(
    ACC_IAE,
    ACC_ITAE,
    ACC_IAE_HEADING,
    ACC_ITAE_HEADING,
    ACC_ENERGY,
    ACC_PEAK,
    ACC_LAST_UNSETTLED,
    ACC_POSITION,
    ACC_HEADING,
    ACC_SAMPLES,
    ACC_DIVERGED,
) = range(11)
N_ACCUMULATORS = 11


@jit
def new_accumulators(batch):
    """Fresh (batch, N_ACCUMULATORS) accumulators: zero sums, no unsettled sample yet."""
    acc = np.zeros((batch, N_ACCUMULATORS))
    acc[:, ACC_LAST_UNSETTLED] = -1.0
    return acc


@jit
def _control(
    ctrl,
    g,
    nominal,
    x,
    y,
    cos_th,
    sin_th,
    v,
    omega,
    t,
    ref_kind,
    ref,
    cstate,
    ext_r,
    ext_l,
    dt,
    first,
):
    """Controller output at one sample; updates the PID memory in ``cstate``.

    Returns (tau_R, tau_L, e1, e2, e3, z1, z2, v_c, omega_c). For TORQUE the torques are the
    external ones and z is measured against the reference velocities (v_r, omega_r).
    """
    x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = reference_frame(ref_kind, ref, t)
    e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, cos_th, sin_th, c_r, s_r)
    e3 = angle_of(s3, c3)
    if ctrl == TORQUE:
        return ext_r, ext_l, e1, e2, e3, v_r - v, w_r - omega, v_r, w_r
    v_c, w_c, v_c_dot, w_c_dot = velocity_command(
        g[0], g[1], g[2], e1, e2, c3, s3, v, omega, v_r, w_r, v_r_dot, w_r_dot, nominal[COM_OFFSET]
    )
    z1 = v_c - v  # eq. (19)
    z2 = w_c - omega  # eq. (24)
    if ctrl == BACKSTEPPING:
        tau_r, tau_l = backstepping_torques(g[3], g[4], z1, z2, v, omega, v_c_dot, w_c_dot, nominal)
    else:
        u1 = pid_output(g[3], g[4], g[5], z1, cstate[0], cstate[2], dt, first)
        u2 = pid_output(g[6], g[7], g[8], z2, cstate[1], cstate[3], dt, first)
        cstate[0] += z1 * dt
        cstate[1] += z2 * dt
        cstate[2] = z1
        cstate[3] = z2
        tau_r, tau_l = wheel_torques(u1, u2)
    return tau_r, tau_l, e1, e2, e3, z1, z2, v_c, w_c


@jit
def _rk4(x, y, th, v, w, cos_th, sin_th, tau_r, tau_l, coef, dt):
    """One classical Runge-Kutta step of the plant under held torques; the first stage reuses
    the sample's cos(theta), sin(theta)."""
    h = 0.5 * dt
    a1, b1, c1 = posture_rate(cos_th, sin_th, v, w, coef[COM_OFFSET])
    d1, f1 = velocity_rate(v, w, tau_r, tau_l, coef)
    a2, b2, c2, d2, f2 = state_rate(
        x + h * a1, y + h * b1, th + h * c1, v + h * d1, w + h * f1, tau_r, tau_l, coef
    )
    a3, b3, c3, d3, f3 = state_rate(
        x + h * a2, y + h * b2, th + h * c2, v + h * d2, w + h * f2, tau_r, tau_l, coef
    )
    a4, b4, c4, d4, f4 = state_rate(
        x + dt * a3, y + dt * b3, th + dt * c3, v + dt * d3, w + dt * f3, tau_r, tau_l, coef
    )
    s = dt / 6.0
    return (
        x + s * (a1 + 2.0 * (a2 + a3) + a4),
        y + s * (b1 + 2.0 * (b2 + b3) + b4),
        th + s * (c1 + 2.0 * (c2 + c3) + c4),
        v + s * (d1 + 2.0 * (d2 + d3) + d4),
        w + s * (f1 + 2.0 * (f2 + f3) + f4),
    )


@jit
def _within_bounds(x, y, th, v, w):
    # written so that NaN fails every comparison
    return (
        abs(x) <= MAX_DISTANCE
        and abs(y) <= MAX_DISTANCE
        and abs(th) < math.inf
        and abs(v) <= MAX_SPEED
        and abs(w) <= MAX_YAW_RATE
    )


@jit
def record_sample(acc, zbuf, k, t, e1, e2, e3, z1, z2, tau_r, tau_l, dt, n_steps):
    """Fold sample k into the running metrics (the one definition of every integral metric).

    Integrals of errors use the trapezoid rule over samples; energy and peak torque cover the
    held torques of the intervals [t_k, t_k + dt) inside the horizon (k < n_steps); |z1|, |z2| go to ``zbuf`` for the 2% settling
    time, whose threshold is known only at the end.
    """
    ep = math.sqrt(e1 * e1 + e2 * e2)
    eh = abs(e3)
    if k > 0:
        t_prev = t - dt
        ep_prev = acc[ACC_POSITION]
        eh_prev = acc[ACC_HEADING]
        acc[ACC_IAE] += 0.5 * dt * (ep_prev + ep)
        acc[ACC_ITAE] += 0.5 * dt * (t_prev * ep_prev + t * ep)
        acc[ACC_IAE_HEADING] += 0.5 * dt * (eh_prev + eh)
        acc[ACC_ITAE_HEADING] += 0.5 * dt * (t_prev * eh_prev + t * eh)
    if k < n_steps:  # the last sample's torque is never applied inside the horizon
        acc[ACC_ENERGY] += dt * (tau_r * tau_r + tau_l * tau_l)
        peak = max(abs(tau_r), abs(tau_l))
        if peak > acc[ACC_PEAK]:
            acc[ACC_PEAK] = peak
    if ep > TRACKING_TOLERANCE_POSITION or eh > TRACKING_TOLERANCE_HEADING:
        acc[ACC_LAST_UNSETTLED] = k
    acc[ACC_POSITION] = ep
    acc[ACC_HEADING] = eh
    acc[ACC_SAMPLES] = k + 1
    zbuf[k, 0] = abs(z1)
    zbuf[k, 1] = abs(z2)


@jit
def finalize_metrics(acc, zbuf, dt, n_steps, out):
    """Write the METRIC_NAMES values of one member into ``out``."""
    duration = n_steps * dt
    n = int(acc[ACC_SAMPLES])
    diverged = acc[ACC_DIVERGED] != 0.0
    if diverged:
        st_velocity = duration
        st_tracking = duration
    else:
        st_tracking = min((acc[ACC_LAST_UNSETTLED] + 1.0) * dt, duration)
        m1 = 0.0
        m2 = 0.0
        for k in range(n):
            m1 = max(m1, zbuf[k, 0])
            m2 = max(m2, zbuf[k, 1])
        tol1 = VELOCITY_SETTLING_FRACTION * m1
        tol2 = VELOCITY_SETTLING_FRACTION * m2
        last = -1
        for k in range(n - 1, -1, -1):
            if zbuf[k, 0] > tol1 or zbuf[k, 1] > tol2:
                last = k
                break
        st_velocity = min((last + 1.0) * dt, duration)
    out[0] = st_velocity
    out[1] = st_tracking
    out[2] = acc[ACC_PEAK]
    out[3] = acc[ACC_ITAE]
    out[4] = acc[ACC_IAE]
    out[5] = acc[ACC_ITAE_HEADING]
    out[6] = acc[ACC_IAE_HEADING]
    out[7] = acc[ACC_ENERGY]
    out[8] = acc[ACC_POSITION]
    out[9] = acc[ACC_HEADING]
    out[10] = 1.0 if diverged else 0.0


@jit
def advance(
    ctrl,
    g,
    plant,
    nominal,
    ref_kind,
    ref,
    torque_limit,
    ext_r,
    ext_l,
    state,
    cstate,
    acc,
    zbuf,
    traj,
    k0,
    k1,
    n_steps,
    dt,
):
    """Process samples k0..k1-1 of one member, integrating after each sample with k < n_steps.

    ``state`` (5,), ``cstate`` (N_CONTROLLER_STATE,) and ``acc`` (N_ACCUMULATORS,) are updated in
    place; ``zbuf`` is (n_steps + 1, 2); ``traj`` is (n_steps + 1, N_COLUMNS) to record rows, or
    has zero rows to record none. A diverged member is left untouched.
    """
    if acc[ACC_DIVERGED] != 0.0:
        return
    x, y, th, v, w = state[0], state[1], state[2], state[3], state[4]
    record = traj.shape[0] > 0
    for k in range(k0, k1):
        t = k * dt
        cos_th = math.cos(th)
        sin_th = math.sin(th)
        tau_r, tau_l, e1, e2, e3, z1, z2, v_c, w_c = _control(
            ctrl,
            g,
            nominal,
            x,
            y,
            cos_th,
            sin_th,
            v,
            w,
            t,
            ref_kind,
            ref,
            cstate,
            ext_r,
            ext_l,
            dt,
            k == 0,
        )
        tau_r = min(max(tau_r, -torque_limit), torque_limit)
        tau_l = min(max(tau_l, -torque_limit), torque_limit)
        if not (abs(tau_r) < math.inf and abs(tau_l) < math.inf):
            acc[ACC_DIVERGED] = 1.0
            break
        record_sample(acc, zbuf, k, t, e1, e2, e3, z1, z2, tau_r, tau_l, dt, n_steps)
        if record:
            row = traj[k]
            row[0] = t
            row[1] = x
            row[2] = y
            row[3] = th
            row[4] = v
            row[5] = w
            row[6] = tau_r
            row[7] = tau_l
            row[8] = e1
            row[9] = e2
            row[10] = e3
            row[11] = z1
            row[12] = z2
            row[13] = v_c
            row[14] = w_c
        if k < n_steps:
            nx, ny, nth, nv, nw = _rk4(x, y, th, v, w, cos_th, sin_th, tau_r, tau_l, plant, dt)
            if not _within_bounds(nx, ny, nth, nv, nw):
                acc[ACC_DIVERGED] = 1.0
                break
            x, y, th, v, w = nx, ny, nth, nv, nw
    state[0] = x
    state[1] = y
    state[2] = th
    state[3] = v
    state[4] = w


@jit
def simulate_member(
    ctrl, g, plant, nominal, ref_kind, ref, torque_limit, state0, n_steps, dt, traj, metrics
):
    """Whole horizon of one member with its trajectory kept; returns the number of rows written."""
    state = state0.copy()
    cstate = np.zeros(N_CONTROLLER_STATE)
    acc = new_accumulators(1)[0]
    zbuf = np.empty((n_steps + 1, 2))
    advance(
        ctrl,
        g,
        plant,
        nominal,
        ref_kind,
        ref,
        torque_limit,
        0.0,
        0.0,
        state,
        cstate,
        acc,
        zbuf,
        traj,
        0,
        n_steps + 1,
        n_steps,
        dt,
    )
    finalize_metrics(acc, zbuf, dt, n_steps, metrics)
    return int(acc[ACC_SAMPLES])


@parallel_jit
def rollout_batch(
    ctrl, gains, plant, nominal, ref_kind, ref, torque_limit, state0, n_steps, dt, metrics
):
    """Metrics-only whole horizons of a batch (the tuner's path), threaded over members."""
    no_traj = np.empty((0, N_COLUMNS))
    for i in prange(gains.shape[0]):
        state = state0[i].copy()
        cstate = np.zeros(N_CONTROLLER_STATE)
        acc = new_accumulators(1)[0]
        zbuf = np.empty((n_steps + 1, 2))
        advance(
            ctrl,
            gains[i],
            plant[i],
            nominal[i],
            ref_kind[i],
            ref[i],
            torque_limit[i],
            0.0,
            0.0,
            state,
            cstate,
            acc,
            zbuf,
            no_traj,
            0,
            n_steps + 1,
            n_steps,
            dt,
        )
        finalize_metrics(acc, zbuf, dt, n_steps, metrics[i])


@jit
def _advance_member(
    ctrl,
    gains,
    plant,
    nominal,
    ref_kind,
    ref,
    torque_limit,
    ext_tau,
    state,
    cstate,
    acc,
    zbuf,
    k0,
    k1,
    n_steps,
    dt,
    i,
    no_traj,
):
    advance(
        ctrl,
        gains[i],
        plant[i],
        nominal[i],
        ref_kind[i],
        ref[i],
        torque_limit[i],
        ext_tau[i, 0],
        ext_tau[i, 1],
        state[i],
        cstate[i],
        acc[i],
        zbuf[i],
        no_traj,
        k0[i],
        k1[i],
        n_steps,
        dt,
    )


@parallel_jit
def advance_batch(
    ctrl,
    gains,
    plant,
    nominal,
    ref_kind,
    ref,
    torque_limit,
    ext_tau,
    state,
    cstate,
    acc,
    zbuf,
    k0,
    k1,
    n_steps,
    dt,
):
    """Advance every member from sample k0[i] to k1[i] (the envs' path), threaded over members.

    Persistent per-member arrays: ``state`` (B, 5), ``cstate`` (B, N_CONTROLLER_STATE), ``acc``
    (B, N_ACCUMULATORS), ``zbuf`` (B, n_steps + 1, 2); ``ext_tau`` (B, 2) is used by TORQUE.
    """
    no_traj = np.empty((0, N_COLUMNS))
    for i in prange(gains.shape[0]):
        _advance_member(
            ctrl,
            gains,
            plant,
            nominal,
            ref_kind,
            ref,
            torque_limit,
            ext_tau,
            state,
            cstate,
            acc,
            zbuf,
            k0,
            k1,
            n_steps,
            dt,
            i,
            no_traj,
        )


@jit
def advance_batch_serial(
    ctrl,
    gains,
    plant,
    nominal,
    ref_kind,
    ref,
    torque_limit,
    ext_tau,
    state,
    cstate,
    acc,
    zbuf,
    k0,
    k1,
    n_steps,
    dt,
):
    """:func:`advance_batch` on one thread, for a handful of members (no thread start-up)."""
    no_traj = np.empty((0, N_COLUMNS))
    for i in range(gains.shape[0]):
        _advance_member(
            ctrl,
            gains,
            plant,
            nominal,
            ref_kind,
            ref,
            torque_limit,
            ext_tau,
            state,
            cstate,
            acc,
            zbuf,
            k0,
            k1,
            n_steps,
            dt,
            i,
            no_traj,
        )


@jit
def metrics_from_rows(rows, n_steps, dt, diverged, out):
    """The metrics of a recorded trajectory (rows in TRAJECTORY_COLUMNS order), through the same
    accumulators as the kernel."""
    acc = new_accumulators(1)[0]
    zbuf = np.empty((max(rows.shape[0], 1), 2))
    for k in range(rows.shape[0]):
        r = rows[k]
        record_sample(acc, zbuf, k, r[0], r[8], r[9], r[10], r[11], r[12], r[6], r[7], dt, n_steps)
    acc[ACC_DIVERGED] = 1.0 if diverged else 0.0
    finalize_metrics(acc, zbuf, dt, n_steps, out)
