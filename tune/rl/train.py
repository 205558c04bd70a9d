"""Training a learned baseline on the compiled batch (imports stable-baselines3 and torch).

The stack: :class:`wmr_gym.sb3.WMRVecEnv` over the fair configuration (:mod:`tune.rl.config`),
then, in torque mode, :class:`~tune.rl.reward.TrackingReward`, and
:class:`~tune.rl.wrappers.ExtendedObservations` (the observation of :mod:`tune.rl.features`),
:class:`~tune.rl.wrappers.MappedActions` (the action map), SB3's ``VecMonitor`` (episode
returns) and ``VecNormalize`` (observations and rewards, the zoo's ``normalize: true``), built
by :func:`training_stack`. :class:`~tune.rl.callbacks.TrainLog` records every ended episode's
return and the kernel's metrics and drives the progress bar; a gains policy may first be cloned
from an error schedule (:func:`clone_schedule`, :mod:`tune.rl.warm_start`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from wmr_gym.controllers import Gains
from wmr_gym.envs.observation_names import GAINS_NAMES, OBS
from wmr_gym.params import RobotParams
from wmr_gym.robot_file import Robot
from wmr_gym.sb3 import WMRVecEnv
from wmr_gym.scenario_sets import ScenarioSet

from . import config
from .algos import make_model
from .callbacks import BestOnValidation, TrainLog, normalization_of
from .features import ReferenceRates
from .outputs import VALIDATION_COLUMNS
from .policy import CubicTorques, GainsMap
from .reward import TrackingReward, reward_weights
from .schedule import ErrorSchedule, check_fits
from .wrappers import ExtendedObservations, MappedActions


def zero_action_head(model: Any) -> None:
    """PPO: the policy's mean-action layer starts at zero weights and bias, so that its initial
    deterministic action is 0 for every observation (gains mode: the centre's gains)."""
    head = model.policy.action_net
    torch.nn.init.zeros_(head.weight)
    torch.nn.init.zeros_(head.bias)


@dataclass(frozen=True)
class Stack:
    """The training env stack: its outer ``VecNormalize``, the action map inside it and the
    observation features (None: the env's observation alone)."""

    normalized: VecNormalize
    action_map: GainsMap | CubicTorques
    rates: ReferenceRates | None

    def error_columns(self) -> tuple[int, int]:
        """Where e1 and e2 [m] are in the policy's observation (the kept env entries lead)."""
        n_obs = len(GAINS_NAMES)
        kept = list(range(n_obs)) if self.rates is None else self.rates.kept(n_obs)
        return kept.index(OBS.e1), kept.index(OBS.e2)


def training_stack(
    env: str, kwargs: dict, n_envs: int, seed: int, gamma: float, centre: Gains | None
) -> Stack:
    """The stack of the module docstring over ``n_envs`` robots of ``WMRVecEnv(**kwargs)``
    (:func:`tune.rl.config.env_kwargs`), seeded by ``seed``, discounting by ``gamma``; in gains
    mode the schedule is around ``centre``."""
    venv = WMRVecEnv(n_envs, **kwargs)
    venv.seed(seed)
    if env == "torque":
        action_map = CubicTorques()
        wrapped = TrackingReward(venv, config.TRAIN_LOST_BOUND, gamma)
    else:
        action_map = GainsMap(type(centre).normalize(centre.to_array()), config.GAINS_SCALE)
        wrapped = venv
    rates = None
    observed = config.OBSERVATION[env]
    if observed is not None:
        rates = observed.rates(n_envs, venv.get_attr("config", indices=0)[0].period)
        wrapped = ExtendedObservations(wrapped, rates)
    wrapped = MappedActions(wrapped, action_map)
    normalized = VecNormalize(VecMonitor(wrapped), norm_obs=True, norm_reward=True, gamma=gamma)
    return Stack(normalized, action_map, rates)


def clone_schedule(
    model: Any, stack: Stack, schedule: ErrorSchedule, gamma: float, seed: int
) -> dict[str, Any]:
    """Clone ``schedule`` into the PPO ``model`` on its decisions in the training ``stack``
    (:mod:`tune.rl.warm_start`); what ``policy.json`` records of it."""
    from . import warm_start

    begin = time.perf_counter()
    demos = warm_start.collect(
        stack.normalized,
        schedule,
        stack.action_map,
        stack.error_columns(),
        warm_start.DECISIONS,
        gamma,
    )
    fit = warm_start.clone(model, demos, seed)
    return {
        "schedule": schedule.to_dict(),
        "decisions": int(len(demos.actions)),
        "epochs": warm_start.EPOCHS,
        "batch_size": warm_start.BATCH,
        "learning_rate": warm_start.LEARNING_RATE,
        **fit,
        "seconds": time.perf_counter() - begin,
    }


@dataclass
class TrainResult:
    """A finished training run: the model (the best on validation when that ran), what
    ``policy.json`` holds, the episode log, the validation log and the wall time [s]."""

    model: Any
    policy_doc: dict[str, Any]
    rows: list[tuple] = field(default_factory=list)
    wall_time_s: float = 0.0
    validation_rows: list[tuple] = field(default_factory=list)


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
    eval_every: int | None = None,
    validation_variants: int = config.VALIDATION_VARIANTS,
    warm_start: ErrorSchedule | None = None,
    robot: Robot | None = None,
) -> TrainResult:
    """Train ``algo`` for ``timesteps`` env-steps on ``n_envs`` robots of the fair configuration
    of ``env`` ("torque" or "gains"; ``controller`` and the schedule's ``centre`` gains in gains
    mode) on the training split of ``scenario_set``, seeded by ``seed``; ``overrides`` replace
    hyperparameters of :data:`tune.rl.config.HYPERPARAMETERS` (the smoke tests shorten the
    warm-up). Every ``eval_every`` steps (default :data:`tune.rl.config.EVAL_EVERY` of the
    mode; 0: never) the policy is scored on ``validation_variants`` validation variants
    (:class:`BestOnValidation`) and the best checkpoint is the one returned. ``warm_start``
    (PPO in gains mode): an error schedule the policy is first cloned from
    (:mod:`tune.rl.warm_start`), its decisions not counted in ``timesteps``. ``robot``: train
    (and validate) on that robot instead of the paper's; the policy's env_kwargs record it."""
    if warm_start is not None and (algo, env) != ("ppo", "gains"):
        raise ValueError(f"warm_start is for PPO in gains mode, not {algo} in {env} mode")
    torch.set_num_threads(1)  # a small MLP: threads only contend with the kernel and others
    kwargs = config.env_kwargs(env, controller=controller, scenario_set=scenario_set, robot=robot)
    changes = dict(overrides or {})
    zero_head = env == "gains" and algo == "ppo"  # SAC and TD3 initialise their own way
    if zero_head:
        gains_changes = config.GAINS_MODE_CHANGES
        changes = {**{k: v for k, v in gains_changes.items() if k != "policy_kwargs"}, **changes}
        changes["policy_kwargs"] = {
            **config.HYPERPARAMETERS[algo]["policy_kwargs"],
            **gains_changes["policy_kwargs"],
            **changes.get("policy_kwargs", {}),
        }
    gamma = {**config.HYPERPARAMETERS[algo], **changes}.get("gamma", 0.99)
    stack = training_stack(env, kwargs, n_envs, seed, gamma, centre)
    normalized, action_map = stack.normalized, stack.action_map
    features = None if stack.rates is None else stack.rates.to_dict()
    model = make_model(algo, normalized, seed, changes)
    if zero_head:
        zero_action_head(model)
    start = time.perf_counter()
    cloned: dict[str, Any] | None = None
    if warm_start is not None:
        check_fits(warm_start, kwargs["controller"], action_map.centre, action_map.scale)
        cloned = clone_schedule(model, stack, warm_start, gamma, seed)
    callbacks: list[BaseCallback] = [TrainLog(timesteps, progress)]
    every = config.EVAL_EVERY[env] if eval_every is None else eval_every
    eval_kwargs = config.eval_kwargs(kwargs)
    if every > 0:
        plant = RobotParams.paper() if robot is None else robot.params
        variants = ScenarioSet(scenario_set, "train", config.VALIDATION_SET_SEED, plant=plant).draw(
            validation_variants
        )
        callbacks.append(
            BestOnValidation(
                every,
                variants,
                kwargs["controller"],
                eval_kwargs,
                normalized,
                action_map,
                config.VALIDATION_METRIC[env],
                features,
            )
        )
    try:
        model.learn(total_timesteps=timesteps, callback=callbacks)
    finally:
        callbacks[0].close()
    wall = time.perf_counter() - start
    norm = normalization_of(normalized)
    selection: dict[str, Any] | None = None
    validation_rows: list[tuple] = []
    if every > 0:
        chooser = callbacks[1]
        best_timesteps, norm = chooser.restore_best()
        validation_rows = chooser.rows
        metric = chooser.metric
        column = VALIDATION_COLUMNS.index(f"median_{metric}")
        selection = {
            "criterion": f"lowest median {metric} on the validation variants",
            "metric": metric,
            "split": "train",
            "set_seed": config.VALIDATION_SET_SEED,
            "variants": validation_variants,
            "eval_every": every,
            "best_timesteps": best_timesteps,
            f"best_median_{metric}": chooser.best[0][1],
            f"initial_median_{metric}": chooser.rows[0][column],
        }
    doc = {
        "algo": algo,
        "env": env,
        "controller": kwargs["controller"],
        "scenario_set": scenario_set,
        "timesteps": timesteps,
        "seed": seed,
        "n_envs": n_envs,
        "env_kwargs": kwargs,
        "eval_kwargs": eval_kwargs,
        "zoo_entry": config.ZOO_ENTRY[algo],
        "overrides": changes,
        "zero_action_head": zero_head,
        "warm_start": cloned,
        "selection": selection,
        "wall_time_s": wall,
        "normalization": norm.to_dict(),
        "action_map": action_map.to_dict(),
        "features": features,
        "reward": reward_weights() if env == "torque" else "env",
        "centre_gains": None if centre is None else centre.to_dict(),
    }
    normalized.close()
    return TrainResult(model, doc, callbacks[0].rows, wall, validation_rows)
