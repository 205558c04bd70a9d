"""The compiled closed-loop kernel: one implementation behind simulate, rollout and the envs.

Data (batch axis first, one row per member, each layout declared once below as an index table):

- :class:`Members`, what a member is: controller kind, gains, plant and nominal coefficients,
  reference, torque limit. A batch can mix (gains, scenario variant) pairs and separate the plant
  from the controller's model of it.
- :class:`MemberState`, what a member carries between calls: plant state, controller memory,
  metric accumulators, the |z| window of the velocity settling time, the external (torque-mode)
  wheel torques and the sample window [k0, k1) of the next call.
- :class:`Horizon`, what the batch shares: number of steps and step length.

Timing: samples t_k = k dt, k = 0..N, dt the control period. At each sample the controller sees
the state, its torques are saturated and held over [t_k, t_k + dt) while a fixed-step RK4 advances
the plant in ``Horizon.substeps`` steps of dt / substeps (one by default: the paper's 1 ms for
both); the last sample t_N is evaluated (for the metrics and the trajectory row) but not
integrated past. The metrics are sampled at the control period.

A member whose state or torque turns non-finite, or whose state leaves the bounds below, stops
where it is and is flagged diverged; its metrics cover the samples before that.

Each batch loop is one Python function compiled twice (:func:`~wmr_gym.jit.twin_builds`):
threaded over members, and on one thread for a handful of members.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import prange

from .angles import angle_of
from .controllers import BacksteppingGains, PIDGains
from .controllers.backstepping import backstepping_torques
from .controllers.kinematic import frame_error, velocity_command
from .controllers.pid import pid_output
from .dynamics import posture_rate, state_rate, velocity_rate, wheel_torques
from .jit import jit, twin_builds
from .layouts import index_table
from .params import COEF
from .realism import CONSTANT, NOISE, REALISM, STEP, STREAM
from .realism_kernel import back_emf, friction_torque, sample_key, standard_normal, wheel_speeds
from .references import reference_frame

BACKSTEPPING, PID, TORQUE = 0, 1, 2
CONTROLLER_KINDS = {"backstepping": BACKSTEPPING, "pid": PID, "torque": TORQUE}

# Gain slots: each controller's record declares its field order; the kinematic law reads the
# slots both records share.
BACKSTEPPING_GAIN = index_table("BacksteppingGain", BacksteppingGains.names())
PID_GAIN = index_table("PIDGain", PIDGains.names())
KINEMATIC_GAIN = index_table("KinematicGain", ("k1", "k2", "k3"))
for _record in (BacksteppingGains, PIDGains):
    if _record.names()[: len(KINEMATIC_GAIN)] != KINEMATIC_GAIN._fields:
        raise ImportError(f"{_record.__name__} must start with the kinematic gains k1, k2, k3")
MAX_GAINS = max(len(BACKSTEPPING_GAIN), len(PID_GAIN))

POSTURE_NAMES = ("x", "y", "theta")  # m, m, rad
VELOCITY_NAMES = ("v", "omega")  # m/s, rad/s
STATE_NAMES = (*POSTURE_NAMES, *VELOCITY_NAMES)
STATE = index_table("StateSlot", STATE_NAMES)
POSTURE = slice(STATE.x, STATE.theta + 1)  # the state row's posture part
POSITION = slice(STATE.x, STATE.y + 1)
VELOCITY = slice(STATE.v, STATE.omega + 1)
WHEEL = index_table("Wheel", ("right", "left"))  # slots of a (tau_R, tau_L) row
MEMORY = index_table(
    "MemorySlot", ("integral_z1", "integral_z2", "previous_z1", "previous_z2")
)  # the PID's integrals and previous errors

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
    *STATE_NAMES,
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
COLUMN = index_table("Column", TRAJECTORY_COLUMNS)
N_COLUMNS = len(COLUMN)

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
METRIC = index_table("Metric", METRIC_NAMES)
N_METRICS = len(METRIC)

# Running accumulators of the metrics, one row per member: sums, the last unsettled sample, the
# latest errors (the trapezoid rule's previous sample, and the final errors at the end).
ACC = index_table(
    "Accumulator",
    (
        "iae_position",
        "itae_position",
        "iae_heading",
        "itae_heading",
        "energy",
        "peak_torque",
        "last_unsettled",
        "position_error",
        "heading_error",
        "samples",
        "diverged",
    ),
)
N_ACCUMULATORS = len(ACC)
Z_WINDOW = index_table("ZWindow", ("z1", "z2"))  # |z1|, |z2| at every sample

Members = namedtuple(
    "Members",
    (
        "controller",
        "gains",
        "plant",
        "nominal",
        "ref_kind",
        "ref",
        "torque_limit",
    ),
)
Members.__doc__ = """Per-member inputs: ``controller`` (int kind, shared), ``gains`` (B, MAX_GAINS),
``plant`` and ``nominal`` (B, len(COEF)) coefficients, ``ref_kind`` (B,) int64, ``ref`` (B,
N_REFERENCE_PARAMS), ``torque_limit`` (B,) [N m per wheel]."""

Imperfections = namedtuple("Imperfections", ("realism", "noise_seed"))
Imperfections.__doc__ = """The members' realism options: ``realism`` (B, len(REALISM)) rows of
:class:`~wmr_gym.realism.Realism` and ``noise_seed`` (B,) uint64 keys of their noise draws.

Every batch call takes it as its last argument, or None for a batch of ideal robots: numba
compiles the two cases apart and prunes the realism code from the ideal one, which therefore runs
exactly the ideal model's instructions at its speed."""

MemberState = namedtuple(
    "MemberState",
    ("state", "memory", "acc", "zbuf", "ext_tau", "k0", "k1", "disturbance", "delayed"),
)
MemberState.__doc__ = """Persistent per-member arrays: ``state`` (B, len(STATE)), ``memory`` (B,
len(MEMORY)), ``acc`` (B, N_ACCUMULATORS), ``zbuf`` (B, n_steps + 1, len(Z_WINDOW)), ``ext_tau``
(B, 2) wheel torques used by TORQUE [N m], ``k0``/``k1`` (B,) int64 sample windows,
``disturbance`` (B, 2) the noise disturbance's last value [N m] and ``delayed`` (B, D, 2) the
commanded torques in flight of an actuator delay of up to D samples [N m]."""

Horizon = namedtuple("Horizon", ("n_steps", "dt", "substeps"))
Horizon.__doc__ = """What a batch shares: ``n_steps`` samples of ``dt`` seconds (the control
period), each integrated in ``substeps`` RK4 steps of dt / substeps under the held torques."""

RolloutOutput = namedtuple("RolloutOutput", ("metrics", "samples", "traj"))
RolloutOutput.__doc__ = """Whole-horizon outputs: ``metrics`` (B, N_METRICS), ``samples`` (B,)
int64 rows processed, ``traj`` (B, n_steps + 1, N_COLUMNS) to record rows or (0, 0, N_COLUMNS)
to record none."""


@jit
def new_accumulators(batch):
    """Fresh (batch, N_ACCUMULATORS) accumulators: zero sums, no unsettled sample yet."""
    acc = np.zeros((batch, N_ACCUMULATORS))
    acc[:, ACC.last_unsettled] = -1.0
    return acc


# The most members one batch may have (a rollout holds about 1.5 kB of inputs and outputs per
# member, 15 GB at this cap), and the most memory one batch's MemberState may take: its |z| window
# keeps every sample of every member (16 B per sample: 320 kB per env over a 20 s horizon at 1 ms),
# because the settling times are only known once the run has ended.
MAX_MEMBERS = 10_000_000
MAX_STATE_BYTES = 4 * 2**30


def check_state_size(size: int, n_steps: int, max_delay: int) -> None:
    """ValueError if :func:`new_member_state` of ``size`` members would take more than
    ``MAX_STATE_BYTES``."""
    need = 8 * size * ((n_steps + 1) * len(Z_WINDOW) + 2 * max(max_delay, 1) + 64)
    if need > MAX_STATE_BYTES:
        raise ValueError(
            f"{size} robots over {n_steps} steps need {need / 2**30:.1f} GiB of kernel state "
            f"(each keeps |z1|, |z2| of every sample); at most {MAX_STATE_BYTES / 2**30:.0f} GiB: "
            "fewer robots, a larger dt or a shorter duration"
        )


@jit
def new_member_state(state0, n_steps, max_delay):
    """Fresh :class:`MemberState` of ``state0`` (B, len(STATE)) members: zero controller memory
    and torques, empty windows, an unwritten |z| window, room for ``max_delay`` samples of
    actuator delay (:func:`check_state_size` tells beforehand whether a batch fits)."""
    size = state0.shape[0]
    return MemberState(
        state0.copy(),
        np.zeros((size, len(MEMORY))),
        new_accumulators(size),
        np.empty((size, n_steps + 1, len(Z_WINDOW))),  # each sample writes its row first
        np.zeros((size, 2)),
        np.zeros(size, dtype=np.int64),
        np.zeros(size, dtype=np.int64),
        np.zeros((size, 2)),
        np.zeros((size, max(max_delay, 1), 2)),
    )


@jit
def kinematic_command(g, nominal, error, v, omega, ref):
    """The kinematic law (:func:`~wmr_gym.controllers.kinematic.velocity_command`) with a
    member's gain row ``g`` and nominal coefficients: ``error`` = (e1, e2, cos e3, sin e3),
    ``ref`` = (v_r, omega_r, v_r_dot, omega_r_dot); returns (v_c, omega_c, v_c_dot, omega_c_dot)."""
    e1, e2, c3, s3 = error
    v_r, w_r, v_r_dot, w_r_dot = ref
    return velocity_command(
        g[KINEMATIC_GAIN.k1],
        g[KINEMATIC_GAIN.k2],
        g[KINEMATIC_GAIN.k3],
        e1,
        e2,
        c3,
        s3,
        v,
        omega,
        v_r,
        w_r,
        v_r_dot,
        w_r_dot,
        nominal[COEF.com_offset],
    )


@jit
def _errors(frame, s):
    """Tracking errors of the state tuple ``s`` = (x, y, cos theta, sin theta, ...) against the
    reference ``frame`` (:func:`~wmr_gym.references.reference_frame` at the sample's time) and
    the reference velocities: (e1, e2, cos e3, sin e3, e3, v_r, omega_r, v_r_dot,
    omega_r_dot)."""
    x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = frame
    e1, e2, c3, s3 = frame_error(x_r - s[0], y_r - s[1], s[2], s[3], c_r, s_r)
    return e1, e2, c3, s3, angle_of(s3, c3), v_r, w_r, v_r_dot, w_r_dot


@jit
def measure(s, rz, seed, k):
    """What the sensors report at sample k of the state tuple ``s`` = (x, y, theta, v, omega):
    each entry plus its Gaussian noise (:mod:`wmr_gym.realism`, parameter row ``rz``, noise key
    ``seed``)."""
    x, y, th, v, w = s
    key = sample_key(seed, k)
    return (
        x + rz[REALISM.noise_x] * standard_normal(key, STREAM.x),
        y + rz[REALISM.noise_y] * standard_normal(key, STREAM.y),
        th + rz[REALISM.noise_theta] * standard_normal(key, STREAM.theta),
        v + rz[REALISM.noise_v] * standard_normal(key, STREAM.v),
        w + rz[REALISM.noise_omega] * standard_normal(key, STREAM.omega),
    )


@jit
def noisy(rz):
    """Whether a realism row ``rz`` adds sensor noise."""
    return (
        rz[REALISM.noise_x] > 0.0
        or rz[REALISM.noise_y] > 0.0
        or rz[REALISM.noise_theta] > 0.0
        or rz[REALISM.noise_v] > 0.0
        or rz[REALISM.noise_omega] > 0.0
    )


@jit
def _actuate(tau, velocity, rz, plant, delayed, k):
    """The torques that reach the wheels over sample k of the (clipped) command ``tau``: delayed
    by ``rz``'s whole samples through the ring ``delayed`` (zero until the first command
    arrives), then reduced by the back-EMF of the wheel speeds of ``velocity`` = (v, omega)."""
    tau_r, tau_l = tau
    d = int(rz[REALISM.delay])
    if d > 0:
        slot = k % d
        command = (tau_r, tau_l)
        tau_r, tau_l = (delayed[slot, 0], delayed[slot, 1]) if k >= d else (0.0, 0.0)
        delayed[slot, 0], delayed[slot, 1] = command
    limit = rz[REALISM.speed_limit]
    if limit < math.inf:
        w_r, w_l = wheel_speeds(
            velocity[0], velocity[1], plant[COEF.wheel_radius], 0.5 * plant[COEF.track_width]
        )
        tau_r, tau_l = back_emf(tau_r, w_r, limit), back_emf(tau_l, w_l, limit)
    return tau_r, tau_l


@jit
def disturbance_filter(rz, dt):
    """(alpha, sqrt(1 - alpha^2)) of the noise disturbance's first-order filter at the cutoff
    of the realism row ``rz`` and the control period ``dt`` [s]: once per member, not per
    sample."""
    alpha = math.exp(-2.0 * math.pi * rz[REALISM.cutoff] * dt)
    return alpha, math.sqrt(1.0 - alpha * alpha)


@jit
def disturbance_torques(rz, seed, k, dt, last, ar):
    """(tau_d,R, tau_d,L) [N m] held over sample k (:mod:`wmr_gym.realism`); the noise kind
    updates its last value ``last`` in place, with the filter ``ar`` of
    :func:`disturbance_filter`."""
    kind = rz[REALISM.disturbance_kind]
    d_r, d_l = rz[REALISM.disturbance_r], rz[REALISM.disturbance_l]
    if kind == CONSTANT:
        return d_r, d_l
    if kind == STEP:
        return (d_r, d_l) if k * dt >= rz[REALISM.step_time] else (0.0, 0.0)
    if kind == NOISE:
        key = sample_key(seed, k)
        n_r, n_l = standard_normal(key, STREAM.tau_d_r), standard_normal(key, STREAM.tau_d_l)
        if k == 0:  # the stationary law
            last[0], last[1] = d_r * n_r, d_l * n_l
        else:
            alpha, gain = ar
            last[0] = alpha * last[0] + d_r * gain * n_r
            last[1] = alpha * last[1] + d_l * gain * n_l
        return last[0], last[1]
    return 0.0, 0.0


@jit
def controller_output(member, s, t, memory, ext_tau, dt, first):
    """:func:`controller_output_at` the reference frame of ``member`` at time t [s]."""
    frame = reference_frame(member[3], member[4], t)
    return controller_output_at(member, s, frame, memory, ext_tau, dt, first)


@jit
def controller_output_at(member, s, frame, memory, ext_tau, dt, first):
    """Controller output at one sample of the state tuple ``s`` = (x, y, cos theta, sin theta,
    v, omega) for ``member`` = (controller kind, gains, nominal coefficients, reference kind,
    reference parameters) against its reference ``frame`` at the sample's time
    (:func:`~wmr_gym.references.reference_frame`); updates the PID memory row ``memory``.

    Returns (tau_R, tau_L, e1, e2, e3, z1, z2, v_c, omega_c), the torques before saturation
    (:func:`saturate`). For TORQUE the torques are the external ones and z is measured against
    the reference velocities (v_r, omega_r); an unknown controller kind gives NaN torques, which
    the caller reports as divergence. ``dt`` is the control period [s] of the PID's integral and
    difference; ``first`` marks the first sample after a reset (no previous error yet).
    """
    ctrl, g, nominal = member[0], member[1], member[2]
    x, y, cos_th, sin_th, v, omega = s
    e1, e2, c3, s3, e3, v_r, w_r, v_r_dot, w_r_dot = _errors(frame, s)
    if ctrl == TORQUE:
        return ext_tau[0], ext_tau[1], e1, e2, e3, v_r - v, w_r - omega, v_r, w_r
    v_c, w_c, v_c_dot, w_c_dot = kinematic_command(
        g, nominal, (e1, e2, c3, s3), v, omega, (v_r, w_r, v_r_dot, w_r_dot)
    )
    z1 = v_c - v  # eq. (19)
    z2 = w_c - omega  # eq. (24)
    if ctrl == BACKSTEPPING:
        tau_r, tau_l = backstepping_torques(
            g[BACKSTEPPING_GAIN.k4],
            g[BACKSTEPPING_GAIN.k5],
            z1,
            z2,
            v,
            omega,
            v_c_dot,
            w_c_dot,
            nominal,
        )
    elif ctrl == PID:
        u1 = pid_output(
            g[PID_GAIN.kp1],
            g[PID_GAIN.ki1],
            g[PID_GAIN.kd1],
            z1,
            memory[MEMORY.integral_z1],
            memory[MEMORY.previous_z1],
            dt,
            first,
        )
        u2 = pid_output(
            g[PID_GAIN.kp2],
            g[PID_GAIN.ki2],
            g[PID_GAIN.kd2],
            z2,
            memory[MEMORY.integral_z2],
            memory[MEMORY.previous_z2],
            dt,
            first,
        )
        memory[MEMORY.integral_z1] += z1 * dt
        memory[MEMORY.integral_z2] += z2 * dt
        memory[MEMORY.previous_z1] = z1
        memory[MEMORY.previous_z2] = z2
        tau_r, tau_l = wheel_torques(u1, u2)
    else:
        tau_r, tau_l = math.nan, math.nan
    return tau_r, tau_l, e1, e2, e3, z1, z2, v_c, w_c


@jit
def saturate(tau_r, tau_l, limit):
    """The commanded torques clipped to +-``limit`` [N m per wheel] (inf: no limit)."""
    return min(max(tau_r, -limit), limit), min(max(tau_l, -limit), limit)


@jit
def sample_torques(member, memory, sample, dt, first, limit):
    """The saturated torques (tau_R, tau_L) [N m] of one controller sample, for a caller's own
    loop (:class:`~wmr_gym.control_loop.Controller`): ``member`` = (controller kind, gains,
    nominal coefficients, reference kind, reference parameters) as in :class:`Members`,
    ``sample`` = (t [s], x [m], y [m], theta [rad], v [m/s], omega [rad/s]); the PID memory row
    ``memory`` is updated in place. The same functions as :func:`advance_member`."""
    t, x, y, th, v, w = sample
    s = (x, y, math.cos(th), math.sin(th), v, w)
    no_tau = (0.0, 0.0)
    out = controller_output(member, s, t, memory, no_tau, dt, first)
    return saturate(out[0], out[1], limit)


@jit
def _wheel_torques_at(v, w, tau, load, coef):
    """The torques the wheels receive at speeds (v, w): the held ``tau`` = (tau_R, tau_L), plus
    the disturbance and minus the friction of ``load`` = (on, tau_d,R, tau_d,L, b, c, omega_s)
    (:mod:`wmr_gym.realism`); exactly ``tau`` when ``load`` is None (an ideal batch) or ``on``
    is False."""
    if load is None:  # an ideal batch: compiled out
        return tau
    on, d_r, d_l, viscous, coulomb, smoothing = load
    if not on:
        return tau
    w_r, w_l = wheel_speeds(v, w, coef[COEF.wheel_radius], 0.5 * coef[COEF.track_width])
    return (
        tau[0] + d_r - friction_torque(w_r, viscous, coulomb, smoothing),
        tau[1] + d_l - friction_torque(w_l, viscous, coulomb, smoothing),
    )


@jit
def _rk4(s, cos_th, sin_th, tau, load, coef, dt):
    """One classical Runge-Kutta step of the plant state tuple ``s`` = (x, y, theta, v, omega)
    under the held torques ``tau`` and the wheel ``load`` (:func:`_wheel_torques_at`, evaluated
    at every stage); the first stage reuses the sample's cos(theta), sin(theta)."""
    x, y, th, v, w = s
    h = 0.5 * dt
    a1, b1, c1 = posture_rate(cos_th, sin_th, v, w, coef[COEF.com_offset])
    tr, tl = _wheel_torques_at(v, w, tau, load, coef)
    d1, f1 = velocity_rate(v, w, tr, tl, coef)
    x2, y2, th2, v2, w2 = x + h * a1, y + h * b1, th + h * c1, v + h * d1, w + h * f1
    tr, tl = _wheel_torques_at(v2, w2, tau, load, coef)
    a2, b2, c2, d2, f2 = state_rate(x2, y2, th2, v2, w2, tr, tl, coef)
    x3, y3, th3, v3, w3 = x + h * a2, y + h * b2, th + h * c2, v + h * d2, w + h * f2
    tr, tl = _wheel_torques_at(v3, w3, tau, load, coef)
    a3, b3, c3, d3, f3 = state_rate(x3, y3, th3, v3, w3, tr, tl, coef)
    x4, y4, th4, v4, w4 = x + dt * a3, y + dt * b3, th + dt * c3, v + dt * d3, w + dt * f3
    tr, tl = _wheel_torques_at(v4, w4, tau, load, coef)
    a4, b4, c4, d4, f4 = state_rate(x4, y4, th4, v4, w4, tr, tl, coef)
    q = dt / 6.0
    return (
        x + q * (a1 + 2.0 * (a2 + a3) + a4),
        y + q * (b1 + 2.0 * (b2 + b3) + b4),
        th + q * (c1 + 2.0 * (c2 + c3) + c4),
        v + q * (d1 + 2.0 * (d2 + d3) + d4),
        w + q * (f1 + 2.0 * (f2 + f3) + f4),
    )


@jit
def _within_bounds(s):
    # written so that NaN fails every comparison
    x, y, th, v, w = s
    return (
        abs(x) <= MAX_DISTANCE
        and abs(y) <= MAX_DISTANCE
        and abs(th) < math.inf
        and abs(v) <= MAX_SPEED
        and abs(w) <= MAX_YAW_RATE
    )


@jit
def _hold(s, cos_th, sin_th, tau, load, coef, horizon):
    """The plant state tuple after one sample period under the held torques ``tau``: ``substeps``
    RK4 steps of dt / substeps. Returns (state, within bounds); integration stops at the first
    step that leaves the bounds."""
    h = horizon.dt / horizon.substeps
    nxt = _rk4(s, cos_th, sin_th, tau, load, coef, h)
    ok = _within_bounds(nxt)
    for _ in range(1, horizon.substeps):
        if not ok:
            break
        nxt = _rk4(nxt, math.cos(nxt[2]), math.sin(nxt[2]), tau, load, coef, h)
        ok = _within_bounds(nxt)
    return nxt, ok


@jit
def record_sample(acc, zrow, k, t, sample, horizon):
    """Fold sample k at time t [s] into the running metrics (the one definition of every integral
    metric); ``sample`` = (e1, e2, e3, z1, z2, tau_R, tau_L), ``zrow`` the member's |z| window.

    Integrals of errors use the trapezoid rule over samples; energy and peak torque cover the
    held torques of the intervals [t_k, t_k + dt) inside the horizon (k < n_steps); |z1|, |z2| go
    to ``zrow`` for the 2% settling time, whose threshold is known only at the end.
    """
    e1, e2, e3, z1, z2, tau_r, tau_l = sample
    dt = horizon.dt
    ep = math.sqrt(e1 * e1 + e2 * e2)
    eh = abs(e3)
    if k > 0:
        t_prev = t - dt
        ep_prev = acc[ACC.position_error]
        eh_prev = acc[ACC.heading_error]
        acc[ACC.iae_position] += 0.5 * dt * (ep_prev + ep)
        acc[ACC.itae_position] += 0.5 * dt * (t_prev * ep_prev + t * ep)
        acc[ACC.iae_heading] += 0.5 * dt * (eh_prev + eh)
        acc[ACC.itae_heading] += 0.5 * dt * (t_prev * eh_prev + t * eh)
    if k < horizon.n_steps:  # the last sample's torque is never applied inside the horizon
        acc[ACC.energy] += dt * (tau_r * tau_r + tau_l * tau_l)
        peak = max(abs(tau_r), abs(tau_l))
        if peak > acc[ACC.peak_torque]:
            acc[ACC.peak_torque] = peak
    if ep > TRACKING_TOLERANCE_POSITION or eh > TRACKING_TOLERANCE_HEADING:
        acc[ACC.last_unsettled] = k
    acc[ACC.position_error] = ep
    acc[ACC.heading_error] = eh
    acc[ACC.samples] = k + 1
    zrow[k, Z_WINDOW.z1] = abs(z1)
    zrow[k, Z_WINDOW.z2] = abs(z2)


@jit
def finalize_metrics(acc, zrow, horizon, out):
    """Write the METRIC_NAMES values of one member (accumulators ``acc``, |z| window ``zrow``)
    into ``out``."""
    dt = horizon.dt
    duration = horizon.n_steps * dt
    n = int(acc[ACC.samples])
    diverged = acc[ACC.diverged] != 0.0
    if diverged:
        st_velocity = duration
        st_tracking = duration
    else:
        st_tracking = min((acc[ACC.last_unsettled] + 1.0) * dt, duration)
        m1 = 0.0
        m2 = 0.0
        for k in range(n):
            m1 = max(m1, zrow[k, Z_WINDOW.z1])
            m2 = max(m2, zrow[k, Z_WINDOW.z2])
        tol1 = VELOCITY_SETTLING_FRACTION * m1
        tol2 = VELOCITY_SETTLING_FRACTION * m2
        last = -1
        for k in range(n - 1, -1, -1):
            if zrow[k, Z_WINDOW.z1] > tol1 or zrow[k, Z_WINDOW.z2] > tol2:
                last = k
                break
        st_velocity = min((last + 1.0) * dt, duration)
    out[METRIC.settling_time_velocity] = st_velocity
    out[METRIC.settling_time_tracking] = st_tracking
    out[METRIC.peak_torque] = acc[ACC.peak_torque]
    out[METRIC.itae_position] = acc[ACC.itae_position]
    out[METRIC.iae_position] = acc[ACC.iae_position]
    out[METRIC.itae_heading] = acc[ACC.itae_heading]
    out[METRIC.iae_heading] = acc[ACC.iae_heading]
    out[METRIC.energy] = acc[ACC.energy]
    out[METRIC.final_position_error] = acc[ACC.position_error]
    out[METRIC.final_heading_error] = acc[ACC.heading_error]
    out[METRIC.diverged] = 1.0 if diverged else 0.0


@jit
def load_state(row):
    """The state tuple (x, y, theta, v, omega) of a state row."""
    return row[STATE.x], row[STATE.y], row[STATE.theta], row[STATE.v], row[STATE.omega]


@jit
def advance_member(m, i, ms, j, horizon, traj, imp):
    """Process samples ms.k0[j]..ms.k1[j]-1 of member ``i`` of ``m`` (its state in row ``j`` of
    ``ms``), integrating after each sample with k < n_steps.

    ``traj`` is (n_steps + 1, N_COLUMNS) to record rows, or has zero rows to record none. ``imp``
    is the batch's :class:`Imperfections` or None (every ``imp is not None`` block below is then
    compiled out). The state row is updated in place; a diverged member is left untouched.
    """
    acc = ms.acc[j]
    if acc[ACC.diverged] != 0.0:
        return
    memory = ms.memory[j]
    ext_tau = (ms.ext_tau[j, WHEEL.right], ms.ext_tau[j, WHEEL.left])
    zrow = ms.zbuf[j]
    state = ms.state[j]
    member = (m.controller, m.gains[i], m.nominal[i], m.ref_kind[i], m.ref[i])
    limit = m.torque_limit[i]
    plant = m.plant[i]
    if imp is None:
        load = None  # nothing added to the wheels, and that branch compiled out
    else:
        load = (False, 0.0, 0.0, 0.0, 0.0, 1.0)
    if imp is not None:
        rz = imp.realism[i]
        seed = imp.noise_seed[i]
        realistic = rz[REALISM.active] != 0.0
        noisy_sensors = realistic and noisy(rz)
        loaded = realistic and (
            rz[REALISM.viscous] > 0.0
            or rz[REALISM.coulomb] > 0.0
            or rz[REALISM.disturbance_kind] > 0
        )
        friction = (rz[REALISM.viscous], rz[REALISM.coulomb], rz[REALISM.smoothing])
    dt = horizon.dt
    if imp is not None:
        ar = disturbance_filter(rz, dt)
    n_steps = horizon.n_steps
    x, y, th, v, w = load_state(state)
    record = traj.shape[0] > 0
    for k in range(ms.k0[j], ms.k1[j]):
        t = k * dt
        cos_th = math.cos(th)
        sin_th = math.sin(th)
        true = (x, y, cos_th, sin_th, v, w)
        seen = true
        if imp is not None:
            if noisy_sensors:  # the controller sees measurements (docs/library.md)
                xm, ym, thm, vm, wm = measure((x, y, th, v, w), rz, seed, k)
                seen = (xm, ym, math.cos(thm), math.sin(thm), vm, wm)
        frame = reference_frame(member[3], member[4], t)  # once: the controller's and the metrics'
        tau_r, tau_l, e1, e2, e3, z1, z2, v_c, w_c = controller_output_at(
            member, seen, frame, memory, ext_tau, dt, k == 0
        )
        if imp is not None:
            if noisy_sensors:  # the metrics measure the true errors
                e1, e2, _, _, e3, _, _, _, _ = _errors(frame, true)
                z1, z2 = v_c - v, w_c - w
        tau_r, tau_l = saturate(tau_r, tau_l, limit)
        if imp is not None:
            if realistic:
                tau_r, tau_l = _actuate((tau_r, tau_l), (v, w), rz, plant, ms.delayed[j], k)
                if loaded:
                    d_r, d_l = disturbance_torques(rz, seed, k, dt, ms.disturbance[j], ar)
                    load = (True, d_r, d_l, friction[0], friction[1], friction[2])
        if not (abs(tau_r) < math.inf and abs(tau_l) < math.inf) or not (
            tau_r * tau_r + tau_l * tau_l < math.inf  # the energy integral stays finite
        ):
            acc[ACC.diverged] = 1.0
            break
        sample = (e1, e2, e3, z1, z2, tau_r, tau_l)
        record_sample(acc, zrow, k, t, sample, horizon)
        if record:  # one row in TRAJECTORY_COLUMNS order
            row = traj[k]
            row[COLUMN.t] = t
            row[COLUMN.x], row[COLUMN.y], row[COLUMN.theta] = x, y, th
            row[COLUMN.v], row[COLUMN.omega] = v, w
            row[COLUMN.tau_r], row[COLUMN.tau_l] = tau_r, tau_l
            row[COLUMN.e1], row[COLUMN.e2], row[COLUMN.e3] = e1, e2, e3
            row[COLUMN.z1], row[COLUMN.z2] = z1, z2
            row[COLUMN.v_c], row[COLUMN.omega_c] = v_c, w_c
        if k < n_steps:
            if horizon.substeps == 1:  # the paper's setting: one RK4 step per sample
                nxt = _rk4((x, y, th, v, w), cos_th, sin_th, (tau_r, tau_l), load, plant, dt)
                ok = _within_bounds(nxt)
            else:
                nxt, ok = _hold(
                    (x, y, th, v, w), cos_th, sin_th, (tau_r, tau_l), load, plant, horizon
                )
            if not ok:
                acc[ACC.diverged] = 1.0
                break
            x, y, th, v, w = nxt
    state[STATE.x], state[STATE.y], state[STATE.theta] = x, y, th
    state[STATE.v], state[STATE.omega] = v, w


@jit
def _finish_member(ms, horizon, out, i):
    """Metrics and row count of the one-member state ``ms`` into row ``i`` of ``out``.

    A function of its own: numba's parfor lowering (seen in 0.68) drops a direct
    ``out.samples[i] = ...`` store of a ``prange`` body when ``out`` is a namedtuple.
    """
    finalize_metrics(ms.acc[0], ms.zbuf[0], horizon, out.metrics[i])
    out.samples[i] = int(ms.acc[0, ACC.samples])


def _advance_all(m, ms, horizon, imp):
    """Advance every member i from sample ms.k0[i] to ms.k1[i] (the envs' path)."""
    no_traj = np.empty((0, N_COLUMNS))
    for i in prange(ms.state.shape[0]):
        member = np.int64(i)  # numba's parfor types the index unsigned in one of its passes,
        advance_member(m, member, ms, member, horizon, no_traj, imp)  # (callees compiled twice)


def _rollout_all(m, state0, horizon, out, imp):
    """Whole horizons of every member from ``state0`` into the :class:`RolloutOutput` ``out``
    (the tuner's and simulate's path); each member's scratch state is its own."""
    record = out.traj.shape[0] > 0
    no_traj = np.empty((0, N_COLUMNS))
    for i in prange(state0.shape[0]):
        member = np.int64(i)  # one callee signature (see _advance_all)
        delay = 0
        if imp is not None:
            delay = int(imp.realism[member, REALISM.delay])
        ms = new_member_state(state0[member : member + 1], horizon.n_steps, delay)
        ms.k1[0] = horizon.n_steps + 1
        traj = out.traj[member] if record else no_traj
        advance_member(m, member, ms, 0, horizon, traj, imp)
        _finish_member(ms, horizon, out, member)


advance_batch, advance_batch_serial = twin_builds(_advance_all)
rollout_batch, rollout_batch_serial = twin_builds(_rollout_all)


@jit
def replay_member(m, state0, horizon, torques, out, imp):
    """Member 0 of ``m`` from ``state0`` (1, len(STATE)) driven by the TORQUE controller with
    ``torques`` (n_steps, 2): row k's (tau_R, tau_L) [N m] is held over [t_k, t_k + dt), through
    the same per-sample step as every other path (saturation, RK4, metrics). Writes row 0 of the
    :class:`RolloutOutput` ``out`` (its trajectory if ``out.traj`` has rows)."""
    delay = 0
    if imp is not None:
        delay = int(imp.realism[0, REALISM.delay])
    ms = new_member_state(state0, horizon.n_steps, delay)
    traj = out.traj[0] if out.traj.shape[0] > 0 else np.empty((0, N_COLUMNS))
    member = np.int64(0)
    for k in range(horizon.n_steps + 1):
        if k < horizon.n_steps:  # the last sample's torque is never applied
            ms.ext_tau[0, WHEEL.right] = torques[k, WHEEL.right]
            ms.ext_tau[0, WHEEL.left] = torques[k, WHEEL.left]
        else:
            ms.ext_tau[0, WHEEL.right] = 0.0
            ms.ext_tau[0, WHEEL.left] = 0.0
        ms.k0[0] = k
        ms.k1[0] = k + 1
        advance_member(m, member, ms, member, horizon, traj, imp)
    _finish_member(ms, horizon, out, member)


@jit
def metrics_from_rows(rows, horizon, diverged, out):
    """The metrics of a recorded trajectory (rows in TRAJECTORY_COLUMNS order), through the same
    accumulators as the kernel."""
    acc = new_accumulators(1)[0]
    zrow = np.empty((max(rows.shape[0], 1), len(Z_WINDOW)))
    for k in range(rows.shape[0]):
        r = rows[k]
        sample = (
            r[COLUMN.e1],
            r[COLUMN.e2],
            r[COLUMN.e3],
            r[COLUMN.z1],
            r[COLUMN.z2],
            r[COLUMN.tau_r],
            r[COLUMN.tau_l],
        )
        record_sample(acc, zrow, k, r[COLUMN.t], sample, horizon)
    acc[ACC.diverged] = 1.0 if diverged else 0.0
    finalize_metrics(acc, zrow, horizon, out)
