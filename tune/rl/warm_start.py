"""A gains policy warm-started from an error schedule (``rl train --warm-start``; imports torch).

Before PPO's first update, the schedule of :mod:`tune.rl.schedule` drives the training stack
itself (the same env, features, action map and ``VecNormalize``, on fresh variants of the
training split) for :data:`DECISIONS` decisions, which also warms up the observation and reward
statistics. Then, by behaviour cloning, the policy's mean action (its deterministic action) is
fitted to the schedule's action in the policy's coordinates, ``(schedule action - centre) /
scale`` (:class:`tune.rl.policy.GainsMap`), and its value to the Monte-Carlo discounted return
of those decisions (the training reward as ``VecNormalize`` scales it, summed to the end of
each episode; a truncated episode's tail is not bootstrapped), by least squares with Adam for
:data:`EPOCHS` passes. The log-std of gSDE's exploration is left as configured. PPO then
trains from there, and checkpoint selection scores the cloned policy first, so training can
only keep or improve on it on validation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .policy import GainsMap
from .schedule import ErrorSchedule

DECISIONS = 102_400  # decisions of the schedule collected: 64 episodes of 16 robots
EPOCHS = 20
BATCH = 256
LEARNING_RATE = 1e-3


@dataclass(frozen=True)
class Demonstrations:
    """Decisions of a schedule: the policy's observations (after ``VecNormalize``, by its final
    statistics), the schedule's actions in the policy's coordinates and the discounted returns
    that follow (normalised reward)."""

    observations: np.ndarray  # (N, n_obs)
    actions: np.ndarray  # (N, k)
    returns: np.ndarray  # (N,)


def collect(
    normalized: Any,
    schedule: ErrorSchedule,
    action_map: GainsMap,
    error_columns: tuple[int, int],
    decisions: int,
    gamma: float,
) -> Demonstrations:
    """Run ``schedule`` in ``normalized`` (the training stack's ``VecNormalize``, whose policy
    observations hold e1 and e2 [m] in ``error_columns``) for at least ``decisions``
    decisions, from a reset; the rows of each member's last, unfinished episode are dropped."""
    n = normalized.num_envs
    steps = math.ceil(decisions / n)
    raw = np.empty((steps, n, normalized.observation_space.shape[0]))
    actions = np.empty((steps, n, action_map.centre.size))
    rewards = np.empty((steps, n))
    dones = np.empty((steps, n), dtype=bool)
    normalized.reset()
    c1, c2 = error_columns
    for t in range(steps):
        obs = normalized.get_original_obs()
        gains_action = schedule.action_at(np.hypot(obs[:, c1], obs[:, c2]))
        raw[t] = obs
        actions[t] = (gains_action - action_map.centre) / action_map.scale
        _, _, done, _ = normalized.step(actions[t].astype(np.float32))
        rewards[t] = normalized.get_original_reward()
        dones[t] = done
    scaled = normalized.normalize_reward(rewards)
    returns = np.zeros_like(scaled)
    following = np.zeros(n)
    for t in range(steps - 1, -1, -1):  # the return of an episode's last decision is its reward
        following = scaled[t] + gamma * following * ~dones[t]
        returns[t] = following
    kept = np.zeros((steps, n), dtype=bool)
    for i in range(n):
        ended = np.flatnonzero(dones[:, i])
        if ended.size:
            kept[: ended[-1] + 1, i] = True
    return Demonstrations(
        normalized.normalize_obs(raw[kept]).astype(np.float32), actions[kept], returns[kept]
    )


def clone(model: Any, demos: Demonstrations, seed: int) -> dict[str, float]:
    """Fit a PPO model's mean action and value to ``demos`` (least squares, Adam, minibatches
    in an order drawn from ``seed``); returns the final mean squared errors of both over all
    the demonstrations."""
    policy = model.policy
    obs = torch.as_tensor(demos.observations)
    target = torch.as_tensor(demos.actions, dtype=torch.float32)
    returns = torch.as_tensor(demos.returns, dtype=torch.float32)
    optimizer = torch.optim.Adam(policy.parameters(), lr=LEARNING_RATE)
    order = torch.Generator().manual_seed(seed)
    policy.set_training_mode(True)
    for _ in range(EPOCHS):
        for rows in torch.randperm(len(obs), generator=order).split(BATCH):
            loss = _losses(policy, obs[rows], target[rows], returns[rows])
            optimizer.zero_grad()
            (loss[0] + loss[1]).backward()
            optimizer.step()
    policy.set_training_mode(False)
    with torch.no_grad():
        action_mse, value_mse = (float(x) for x in _losses(policy, obs, target, returns))
    return {"action_mse": action_mse, "value_mse": value_mse}


def _losses(policy, obs, target, returns) -> tuple[torch.Tensor, torch.Tensor]:
    mean = policy.get_distribution(obs).distribution.mean
    value = policy.predict_values(obs).flatten()
    return torch.mean((mean - target) ** 2), torch.mean((value - returns) ** 2)
