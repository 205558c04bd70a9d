"""The SB3 algorithms and their construction from :data:`tune.rl.config.HYPERPARAMETERS`
(imports stable-baselines3 and torch)."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.vec_env import VecEnv

from .config import HYPERPARAMETERS

ALGO_CLASSES = {"ppo": PPO, "sac": SAC, "td3": TD3}


def algo_class(name: str) -> type[BaseAlgorithm]:
    return ALGO_CLASSES[name]


def constructor_kwargs(
    algo: str, n_actions: int, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The constructor's keyword arguments: the configured ones (updated by ``overrides``) with
    the activation resolved to its torch.nn class and an exploration noise object (TD3)."""
    kwargs = copy.deepcopy({**HYPERPARAMETERS[algo], **(overrides or {})})
    rate = kwargs.get("learning_rate")
    if isinstance(rate, str):  # "linear:X": from X at the start to 0 at the end (the zoo's lin_X)
        kind, _, value = rate.partition(":")
        if kind != "linear":
            raise ValueError(f"unknown learning-rate schedule {rate!r}")
        kwargs["learning_rate"] = LinearRate(float(value))
    policy = kwargs.get("policy_kwargs", {})
    if "activation" in policy:
        policy["activation_fn"] = getattr(torch.nn, policy.pop("activation"))
    if "noise" in kwargs:
        kind, sigma = kwargs.pop("noise")
        noise = OrnsteinUhlenbeckActionNoise if kind == "ornstein-uhlenbeck" else NormalActionNoise
        kwargs["action_noise"] = noise(np.zeros(n_actions), sigma * np.ones(n_actions))
    return kwargs


class LinearRate:
    """SB3's learning-rate schedule falling linearly from ``initial`` to 0 over training (SB3
    passes the remaining fraction of training, 1 to 0)."""

    def __init__(self, initial: float):
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * progress_remaining


def make_model(
    algo: str, env: VecEnv, seed: int, overrides: dict[str, Any] | None = None
) -> BaseAlgorithm:
    """A fresh model of ``algo`` on ``env`` (an MLP policy, CPU, seeded)."""
    kwargs = constructor_kwargs(algo, env.action_space.shape[0], overrides)
    return algo_class(algo)("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
