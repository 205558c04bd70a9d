"""The environments' observation and their decision step, compiled: action checks and sample
windows, the kernel's advance, the observation, episode-end flags, rewards and end-of-episode
metrics, all in one compiled call per step.

Every function works on batch arrays (batch axis first), so the single env (a batch of one) and
the vector env share them. The observation reuses the kernel's reference, frame-error and
kinematic-law functions at the current state and time; there is no second copy of that math.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from gymnasium import spaces
from numba import prange

from ..controllers.kinematic import frame_error
from ..cost import running_cost
from ..jit import jit, twin_builds
from ..kernel import (
    ACC,
    N_COLUMNS,
    TORQUE,
    WHEEL,
    advance_member,
    finalize_metrics,
    kinematic_command,
    load_state,
    measure,
    noisy,
)
from ..layouts import index_table
from ..realism import REALISM
from ..references import reference_frame
from .observation_names import BOUNDED_NAMES, GAINS_NAMES, OBS, TRACKING_NAMES

# Per-member episode flags: ``active`` members step (the others restart this step); the end
# flags of the last step.
FLAG = index_table("EpisodeFlag", ("active", "lost", "terminated", "at_horizon", "truncated"))
# Per-member episode values: position error [m] of the observation, cost so far (capped), the
# last step's reward.
VALUE = index_table("EpisodeValue", ("position_error", "capped_cost", "reward"))

Episodes = namedtuple(
    "Episodes", ("decision", "flags", "values", "obs", "metrics", "done", "reward32")
)
Episodes.__doc__ = """Per-member episode bookkeeping of an env batch: ``decision`` (B,) int64
decisions taken, ``flags`` (B, len(FLAG)) bool, ``values`` (B, len(VALUE)), ``obs`` (B, n_obs)
float32, ``metrics`` (B, N_METRICS) of the episodes that ended on the last step (zero rows
elsewhere), and the last step's results as stable-baselines3 takes them, contiguous so that a
copy is all its VecEnv needs: ``done`` (B,) bool (terminated or truncated) and ``reward32`` (B,)
float32 (the reward of ``values``, rounded)."""

DecisionSettings = namedtuple(
    "DecisionSettings",
    (
        "n_sub",
        "n_decisions",
        "max_steps",
        "max_position_error",
        "torque_scale",
        "weight_position",
        "weight_heading",
        "weight_energy",
        "cost_cap",
        "diverged_penalty",
    ),
)
DecisionSettings.__doc__ = """What an env's decisions share: ``n_sub`` physics steps per
decision, ``n_decisions`` to the horizon, ``max_steps`` decisions before truncation,
``max_position_error`` [m] before the robot counts as lost, ``torque_scale`` [N m] per unit of
torque-mode action, and the cost weights, cap and divergence penalty of the reward."""


def observation_names(gains_mode: bool) -> tuple[str, ...]:
    """Names of the observation entries, in order."""
    return GAINS_NAMES if gains_mode else TRACKING_NAMES


def observation_space(gains_mode: bool) -> spaces.Box:
    """float32 Box of the observation: sin e3 and cos e3 in [-1, 1], everything else unbounded."""
    names = observation_names(gains_mode)
    high = np.array([1.0 if n in BOUNDED_NAMES else np.inf for n in names], dtype=np.float32)
    return spaces.Box(-high, high, dtype=np.float32)


@jit
def first_bad_action(actions, flags):
    """The flat index (member * width + column) of the first non-finite action of an active
    member (``flags`` of :class:`Episodes`), or -1."""
    width = actions.shape[1]
    for i in range(actions.shape[0]):
        if flags[i, FLAG.active]:
            for j in range(width):
                if not abs(actions[i, j]) < math.inf:
                    return i * width + j
    return -1


@jit
def _open_windows(m, ms, ep, horizon, settings, actions):
    """For each active member: clip its action to [-1, 1], load ``torque_scale`` times it as the
    held torques in torque mode, set [k0, k1) to the samples of its next decision (the last one
    ends at n_steps + 1 so that the final sample is recorded) and count the decision; an inactive
    member gets the empty window [0, 0) and decision 0."""
    n_steps = horizon.n_steps
    for i in range(actions.shape[0]):
        if not ep.flags[i, FLAG.active]:
            ms.k0[i] = 0
            ms.k1[i] = 0
            ep.decision[i] = 0
            continue
        if m.controller == TORQUE:
            for wheel in range(len(WHEEL)):  # torque-mode actions are in WHEEL order
                a = min(max(actions[i, wheel], -1.0), 1.0)
                ms.ext_tau[i, wheel] = settings.torque_scale * a
        start = ep.decision[i] * settings.n_sub
        end = start + settings.n_sub
        ms.k0[i] = start if start < n_steps else n_steps + 1
        ms.k1[i] = end if end < n_steps else n_steps + 1
        ep.decision[i] += 1


@jit
def observe(m, ms, ep, horizon, imp):
    """Observation of every member at its current state and sample k = min(k1, n_steps).

    Writes (e1, e2, sin e3, cos e3, v, omega, v_r, omega_r) and, in gains mode, z1 = v_c - v and
    z2 = omega_c - omega of the kinematic law with the member's gains, into ``ep.obs`` (float32),
    and the true position error sqrt(e1^2 + e2^2) [m] into ``ep.values``. With sensor noise the
    observation is of the measured state, the very measurement the kernel's controller sees at
    sample k (:func:`~wmr_gym.kernel.measure`).
    """
    for i in range(ms.state.shape[0]):
        k = min(ms.k1[i], horizon.n_steps)
        t = k * horizon.dt
        true = load_state(ms.state[i])
        x, y, th, v, w = true
        x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = reference_frame(m.ref_kind[i], m.ref[i], t)
        e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, math.cos(th), math.sin(th), c_r, s_r)
        ep.values[i, VALUE.position_error] = math.sqrt(e1 * e1 + e2 * e2)
        if imp is not None:  # compiled out for ideal robots
            rz = imp.realism[i]
            if rz[REALISM.active] != 0.0 and noisy(rz):
                x, y, th, v, w = measure(true, rz, imp.noise_seed[i], k)
                e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, math.cos(th), math.sin(th), c_r, s_r)
        row = ep.obs[i]
        row[OBS.e1] = e1
        row[OBS.e2] = e2
        row[OBS.sin_e3] = s3
        row[OBS.cos_e3] = c3
        row[OBS.v] = v
        row[OBS.omega] = w
        row[OBS.v_r] = v_r
        row[OBS.omega_r] = w_r
        if m.controller != TORQUE:
            v_c, w_c, _, _ = kinematic_command(
                m.gains[i], m.nominal[i], (e1, e2, c3, s3), v, w, (v_r, w_r, v_r_dot, w_r_dot)
            )
            row[OBS.z1] = v_c - v
            row[OBS.z2] = w_c - w


@jit
def _close_decisions(ms, ep, horizon, settings):
    """End flags, rewards and end-of-episode metrics of every member after a decision; returns
    how many episodes ended (terminated or at the horizon) and how many members are done
    (terminated or truncated: they restart before their next decision).

    An active member is ``lost`` when its position error exceeds ``max_position_error`` [m] and
    ``terminated`` when lost or flagged diverged by the kernel (a lost member is then marked
    diverged); it is ``at_horizon`` after its last decision and ``truncated`` there or after
    ``max_steps`` decisions. Its reward is minus its increase of the cost so far
    (:func:`~wmr_gym.cost.running_cost` of its accumulators, capped at ``cost_cap``); a terminated
    member's reward brings its return to ``-diverged_penalty``. Inactive members get no flag and
    a reward of 0.
    """
    ended = 0
    done = 0
    for i in range(ms.acc.shape[0]):
        acc = ms.acc[i]
        flags = ep.flags[i]
        values = ep.values[i]
        ep.metrics[i, :] = 0.0
        if not flags[FLAG.active]:
            flags[FLAG.lost] = False
            flags[FLAG.terminated] = False
            flags[FLAG.at_horizon] = False
            flags[FLAG.truncated] = False
            values[VALUE.reward] = 0.0
            ep.done[i] = False
            ep.reward32[i] = 0.0
            continue
        lost = values[VALUE.position_error] > settings.max_position_error
        terminated = lost or acc[ACC.diverged] != 0.0
        at_horizon = ep.decision[i] >= settings.n_decisions
        flags[FLAG.lost] = lost
        flags[FLAG.terminated] = terminated
        flags[FLAG.at_horizon] = at_horizon
        flags[FLAG.truncated] = at_horizon or ep.decision[i] >= settings.max_steps
        cost = running_cost(
            settings.weight_position,
            settings.weight_heading,
            settings.weight_energy,
            acc[ACC.itae_position],
            acc[ACC.itae_heading],
            acc[ACC.energy],
        )
        capped = min(cost, settings.cost_cap)
        penalty = settings.diverged_penalty
        values[VALUE.reward] = values[VALUE.capped_cost] - (penalty if terminated else capped)
        values[VALUE.capped_cost] = capped
        ep.reward32[i] = values[VALUE.reward]
        finished = terminated or flags[FLAG.truncated]
        ep.done[i] = finished
        done += finished
        if terminated or at_horizon:
            ended += 1
            if lost:
                acc[ACC.diverged] = 1.0
            finalize_metrics(acc, ms.zbuf[i], horizon, ep.metrics[i])
    return ended, done


def _decide(m, ms, ep, horizon, settings, actions, imp):
    """One decision of every member: returns ``(bad, ended, done)``.

    ``bad`` is :func:`first_bad_action` of ``actions`` (B, k) float64; if it is not -1 nothing
    changes. Else the active members' windows open (:func:`_open_windows`), every member advances
    through the kernel, and the observation, end flags, rewards and metrics of ``ep`` are
    refreshed; ``ended`` counts the episodes that ended and ``done`` the members that are done
    (:func:`_close_decisions`). ``imp`` is the batch's :class:`~wmr_gym.kernel.Imperfections`,
    or None for ideal robots (compiled without them).
    """
    bad = first_bad_action(actions, ep.flags)
    if bad >= 0:
        return bad, 0, 0
    _open_windows(m, ms, ep, horizon, settings, actions)
    no_traj = np.empty((0, N_COLUMNS))
    for i in prange(ms.state.shape[0]):
        member = np.int64(i)  # one callee signature (see kernel._advance_all)
        advance_member(m, member, ms, member, horizon, no_traj, imp)
    observe(m, ms, ep, horizon, imp)
    ended, done = _close_decisions(ms, ep, horizon, settings)
    return -1, ended, done


decide, decide_serial = twin_builds(_decide)
