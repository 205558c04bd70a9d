"""The VecEnv wrappers of a policy's training stack (imports stable-baselines3):
:class:`MappedActions` applies the action map and :class:`ExtendedObservations` the observation
features, the same ones the evaluation's :class:`~tune.rl.policy.SB3Policy` applies."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from .features import ReferenceRates


class MappedActions(VecEnvWrapper):
    """The policy's action a becomes the env's action ``action_map(a)`` (:mod:`tune.rl.policy`'s
    maps, which the evaluation's :class:`~tune.rl.policy.SB3Policy` applies too)."""

    def __init__(self, venv, action_map):
        super().__init__(venv)
        self.action_map = action_map

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.action_map(actions))

    def step_wait(self):
        return self.venv.step_wait()


class ExtendedObservations(VecEnvWrapper):
    """A :class:`wmr_gym.sb3.WMRVecEnv` (or a wrapper of it) whose observations are those of
    ``features`` (:class:`~tune.rl.features.ReferenceRates`, which the evaluation's
    :class:`~tune.rl.policy.SB3Policy` applies too): the env's, without the dropped entries,
    with the features appended, terminal observations included.

    :param venv: the vector env.
    :param features: the features, for ``venv.num_envs`` members.
    """

    def __init__(self, venv, features: ReferenceRates):
        self.features = features
        space = extended_space(venv.observation_space, features)
        super().__init__(venv, observation_space=space)

    def reset(self):
        obs = self.venv.reset()
        return self.features(obs, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = np.flatnonzero(dones)
        if ended.size:
            last = np.stack([infos[i]["terminal_observation"] for i in ended])
            for i, row in zip(ended, self.features.peek(last, ended), strict=True):
                infos[i]["terminal_observation"] = row
        return self.features(obs, np.asarray(dones, dtype=bool)), rewards, dones, infos


def extended_space(space: spaces.Box, features: ReferenceRates) -> spaces.Box:
    """The env's observation space without the dropped entries and with the features appended
    (e3 in [-pi, pi], the fine errors in [-1, 1], the others unbounded)."""
    kept = features.kept(space.shape[0])
    bound = {"e3": np.pi, "e1_fine": 1.0, "e2_fine": 1.0}
    high = np.array([bound.get(name, np.inf) for name in features.names], dtype=np.float32)
    return spaces.Box(
        np.concatenate([space.low[kept], -high]),
        np.concatenate([space.high[kept], high]),
        dtype=np.float32,
    )
