"""Training a learned baseline on the compiled batch (imports stable-baselines3 and torch).

The stack: :class:`wmr_gym.sb3.WMRVecEnv` over the fair configuration (:mod:`tune.rl.config`),
then :class:`~tune.rl.reward.TrackingReward` (torque mode), :class:`MappedActions` (the action map), SB3's ``VecMonitor`` (episode returns) and ``VecNormalize`` (observations and rewards, the
zoo's ``normalize: true``). :class:`TrainLog` records every ended episode's return and the
kernel's metrics and drives the progress bar.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize
from tqdm import tqdm

from wmr_gym.controllers import Gains
from wmr_gym.sb3 import WMRVecEnv

from . import config
from .algos import make_model
from .policy import CubicTorques, GainsMap, ObsNormalization
from .reward import TrackingReward

LOG_COLUMNS = (
    "timesteps",
    "episode",
    "return",
    "length",
    "final_position_error",
    "itae_position",
    "diverged",
)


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


class TrainLog(BaseCallback):
    """Every ended episode as a row of :data:`LOG_COLUMNS` (the return is the training reward's,
    before normalisation; the metrics are the kernel's), and a tqdm progress bar on stderr."""

    def __init__(self, total: int, progress: bool):
        super().__init__()
        self.rows: list[tuple] = []
        self.total = total
        self.progress = progress
        self._bar: tqdm | None = None

    def _on_training_start(self) -> None:
        if self.progress:
            self._bar = tqdm(total=self.total, unit="step", file=sys.stderr, smoothing=0.1)

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            episode = info.get("episode")
            if episode is None:
                continue
            m = info["metrics"]  # an episode ends at the horizon or by divergence: metrics given
            self.rows.append(
                (
                    int(self.num_timesteps),
                    len(self.rows) + 1,
                    float(episode["r"]),
                    int(episode["l"]),
                    float(m["final_position_error"]),
                    float(m["itae_position"]),
                    int(m["diverged"]),
                )
            )
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
            recent = self.rows[-50:]
            if recent:
                error = float(np.median([r[4] for r in recent]))
                self._bar.set_postfix(final_error=f"{error:.3g} m", refresh=False)
        return True

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


@dataclass
class TrainResult:
    """A finished training run: the model, what ``policy.json`` holds, the episode log and the
    wall time [s]."""

    model: Any
    policy_doc: dict[str, Any]
    rows: list[tuple] = field(default_factory=list)
    wall_time_s: float = 0.0


def train(
    algo: str,
    env: str,
    *,
    controller: str,
    scenario_set: str,
    timesteps: int,
    seed: int,
    n_envs: int,
    centre: Gains | None = None,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> TrainResult:
    """Train ``algo`` for ``timesteps`` env-steps on ``n_envs`` robots of the fair configuration
    of ``env`` ("torque" or "gains"; ``controller`` and the schedule's ``centre`` gains in gains
    mode) on the training split of ``scenario_set``, seeded by ``seed``; ``overrides`` replace
    hyperparameters of :data:`tune.rl.config.HYPERPARAMETERS` (the smoke tests shorten the
    warm-up)."""
    torch.set_num_threads(1)  # a small MLP: threads only contend with the kernel and others
    kwargs = config.env_kwargs(env, controller=controller, scenario_set=scenario_set)
    venv = WMRVecEnv(n_envs, **kwargs)
    venv.seed(seed)
    gamma = config.HYPERPARAMETERS[algo].get("gamma", 0.99)
    if env == "torque":
        action_map = CubicTorques()
        reward = TrackingReward(venv, config.TRAIN_LOST_BOUND, gamma)
        wrapped = MappedActions(reward, action_map)
    else:
        action_map = GainsMap(type(centre).normalize(centre.to_array()), config.GAINS_SCALE)
        wrapped = MappedActions(venv, action_map)
    normalized = VecNormalize(VecMonitor(wrapped), norm_obs=True, norm_reward=True, gamma=gamma)
    changes = dict(overrides or {})
    if env == "gains" and algo == "ppo":  # SAC and TD3 initialise their networks their own way
        policy = {
            **config.HYPERPARAMETERS[algo]["policy_kwargs"],
            **changes.get("policy_kwargs", {}),
        }
        changes["policy_kwargs"] = {**policy, **config.GAINS_MODE_CHANGES["policy_kwargs"]}
    model = make_model(algo, normalized, seed, changes)
    log = TrainLog(timesteps, progress)
    start = time.perf_counter()
    try:
        model.learn(total_timesteps=timesteps, callback=log)
    finally:
        log.close()
    wall = time.perf_counter() - start
    rms = normalized.obs_rms
    norm = ObsNormalization(
        rms.mean.astype(np.float64),
        rms.var.astype(np.float64),
        normalized.clip_obs,
        normalized.epsilon,
    )
    doc = {
        "algo": algo,
        "env": env,
        "controller": kwargs["controller"],
        "scenario_set": scenario_set,
        "timesteps": timesteps,
        "seed": seed,
        "n_envs": n_envs,
        "env_kwargs": kwargs,
        "eval_kwargs": config.eval_kwargs(kwargs),
        "zoo_entry": config.ZOO_ENTRY[algo],
        "overrides": changes,
        "wall_time_s": wall,
        "normalization": norm.to_dict(),
        "action_map": action_map.to_dict(),
        "centre_gains": None if centre is None else centre.to_dict(),
    }
    normalized.close()
    return TrainResult(model, doc, log.rows, wall)
