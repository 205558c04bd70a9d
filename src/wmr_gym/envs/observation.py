"""The environments' observation and the per-decision bookkeeping around the kernel, compiled:
action checks and sample windows, episode-end flags, end-of-episode metrics.

Every function works on batch arrays (batch axis first), so the single env (a batch of one) and
the vector env share them. The observation reuses the kernel's reference, frame-error and kinematic-law
functions at the current state and time; there is no second copy of that math.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces

from .._jit import jit
from ..controllers.kinematic import frame_error, velocity_command
from ..cost import running_cost
from ..kernel import ACC_DIVERGED, ACC_ENERGY, ACC_ITAE, ACC_ITAE_HEADING, finalize_metrics
from ..params import COM_OFFSET
from ..references import reference_frame

TRACKING_NAMES = ("e1", "e2", "sin_e3", "cos_e3", "v", "omega", "v_r", "omega_r")
GAINS_NAMES = (*TRACKING_NAMES, "z1", "z2")


def observation_names(gains_mode: bool) -> tuple[str, ...]:
    """Names of the observation entries, in order."""
    return GAINS_NAMES if gains_mode else TRACKING_NAMES


def observation_space(gains_mode: bool) -> spaces.Box:
    """float32 Box of the observation: sin e3 and cos e3 in [-1, 1], everything else unbounded."""
    n = len(observation_names(gains_mode))
    high = np.full(n, np.inf, dtype=np.float32)
    high[2:4] = 1.0
    return spaces.Box(-high, high, dtype=np.float32)


@jit
def prepare_decision(
    actions, load_torques, torque_scale, ext_tau, active, decision, n_sub, n_steps, k0, k1
):
    """Check the actions of the active members and set every member's sample window.

    Returns the flat index (member * width + column) of the first non-finite action of an active
    member, or -1; on -1 only, for each active member it clips the action to [-1, 1], writes
    ``torque_scale`` times it to ``ext_tau`` if ``load_torques``, sets [k0, k1) to the samples of
    its next decision (the last one ends at n_steps + 1 so that the final sample is recorded) and
    counts the decision; an inactive member gets the empty window [0, 0) and decision 0.
    """
    width = actions.shape[1]
    for i in range(actions.shape[0]):
        if active[i]:
            for j in range(width):
                if not abs(actions[i, j]) < math.inf:
                    return i * width + j
    for i in range(actions.shape[0]):
        if not active[i]:
            k0[i] = 0
            k1[i] = 0
            decision[i] = 0
            continue
        if load_torques:
            ext_tau[i, 0] = torque_scale * min(max(actions[i, 0], -1.0), 1.0)
            ext_tau[i, 1] = torque_scale * min(max(actions[i, 1], -1.0), 1.0)
        start = decision[i] * n_sub
        end = start + n_sub
        k0[i] = start if start < n_steps else n_steps + 1
        k1[i] = end if end < n_steps else n_steps + 1
        decision[i] += 1
    return -1


@jit
def observe(with_z, gains, nominal, ref_kind, ref, state, k1, n_steps, dt, obs, position_error):
    """Observation of every member at its current state and sample min(k1, n_steps).

    Writes (e1, e2, sin e3, cos e3, v, omega, v_r, omega_r) and, if ``with_z``, z1 = v_c - v and
    z2 = omega_c - omega of the kinematic law with the member's gains, into ``obs`` (float32), and
    the position error sqrt(e1^2 + e2^2) [m] into ``position_error``.
    """
    for i in range(state.shape[0]):
        t = min(k1[i], n_steps) * dt
        x, y, th, v, w = state[i, 0], state[i, 1], state[i, 2], state[i, 3], state[i, 4]
        x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = reference_frame(ref_kind[i], ref[i], t)
        e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, math.cos(th), math.sin(th), c_r, s_r)
        row = obs[i]
        row[0] = e1
        row[1] = e2
        row[2] = s3
        row[3] = c3
        row[4] = v
        row[5] = w
        row[6] = v_r
        row[7] = w_r
        if with_z:
            g = gains[i]
            v_c, w_c, _, _ = velocity_command(
                g[0],
                g[1],
                g[2],
                e1,
                e2,
                c3,
                s3,
                v,
                w,
                v_r,
                w_r,
                v_r_dot,
                w_r_dot,
                nominal[i, COM_OFFSET],
            )
            row[8] = v_c - v
            row[9] = w_c - w
        position_error[i] = math.sqrt(e1 * e1 + e2 * e2)


@jit
def end_flags(
    acc,
    position_error,
    active,
    decision,
    n_decisions,
    max_steps,
    max_position_error,
    lost,
    terminated,
    at_horizon,
    truncated,
):
    """Episode-end flags of every member after a decision; returns how many episodes ended.

    An active member is ``lost`` when its position error exceeds ``max_position_error`` [m] and
    ``terminated`` when lost or flagged diverged by the kernel; it is ``at_horizon`` after its
    last decision and ``truncated`` there or after ``max_steps`` decisions. An episode ends
    (metrics due) when terminated or at the horizon. Inactive members get no flag.
    """
    ended = 0
    for i in range(acc.shape[0]):
        if not active[i]:
            lost[i] = False
            terminated[i] = False
            at_horizon[i] = False
            truncated[i] = False
            continue
        lost[i] = position_error[i] > max_position_error
        terminated[i] = lost[i] or acc[i, ACC_DIVERGED] != 0.0
        at_horizon[i] = decision[i] >= n_decisions
        truncated[i] = at_horizon[i] or decision[i] >= max_steps
        if terminated[i] or at_horizon[i]:
            ended += 1
    return ended


@jit
def step_rewards(acc, terminated, position, heading, energy, cap, penalty, capped_cost, rewards):
    """Rewards of the decision just advanced: minus each member's increase of the cost so far
    (:func:`~wmr_gym.cost.running_cost` of its accumulators with the weights, capped at ``cap``);
    a terminated member's reward brings its return to ``-penalty``. ``capped_cost`` is updated."""
    for i in range(acc.shape[0]):
        cost = running_cost(
            position,
            heading,
            energy,
            acc[i, ACC_ITAE],
            acc[i, ACC_ITAE_HEADING],
            acc[i, ACC_ENERGY],
        )
        capped = min(cost, cap)
        rewards[i] = capped_cost[i] - (penalty if terminated[i] else capped)
        capped_cost[i] = capped


@jit
def episode_metrics(acc, zbuf, done, lost, dt, n_steps, out):
    """Kernel metrics (METRIC_NAMES order) of the members whose episode is ``done`` into their
    rows of ``out``; a ``lost`` member is marked diverged first."""
    for i in range(acc.shape[0]):
        if done[i]:
            if lost[i]:
                acc[i, ACC_DIVERGED] = 1.0
            finalize_metrics(acc[i], zbuf[i], dt, n_steps, out[i])
