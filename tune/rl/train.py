"""Training a learned baseline on the compiled batch (imports stable-baselines3 and torch).

The stack: :class:`wmr_gym.sb3.WMRVecEnv` over the fair configuration (:mod:`tune.rl.config`),
then, in torque mode, :class:`~tune.rl.reward.TrackingReward`, and :class:`ExtendedObservations`
(the observation of :mod:`tune.rl.features`), :class:`MappedActions` (the action map), SB3's
``VecMonitor`` (episode returns) and ``VecNormalize`` (observations and rewards, the zoo's
``normalize: true``), built by :func:`training_stack`. :class:`TrainLog` records every ended
episode's return and the kernel's metrics and drives the progress bar; a gains policy may first
be cloned from an error schedule (:func:`clone_schedule`, :mod:`tune.rl.warm_start`).
"""

from __future__ import annotations

import copy
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize
from tqdm import tqdm

from wmr_gym.controllers import Gains
from wmr_gym.envs.observation import GAINS_NAMES, OBS
from wmr_gym.policies import run_policies
from wmr_gym.sb3 import WMRVecEnv
from wmr_gym.scenario_sets import ScenarioSet
from wmr_gym.scenarios import Scenario

from . import config
from .algos import make_model
from .features import ReferenceRates, features_from_dict
from .policy import CubicTorques, GainsMap, ObsNormalization, SB3Policy
from .reward import TrackingReward, reward_weights
from .schedule import ErrorSchedule, check_fits

LOG_COLUMNS = (
    "timesteps",
    "episode",
    "return",
    "length",
    "final_position_error",
    "itae_position",
    "diverged",
)
VALIDATION_METRICS = ("itae_position", "final_position_error")  # selection: their medians
VALIDATION_COLUMNS = (
    "timesteps",
    "median_itae_position",
    "median_final_position_error",
    "diverged",
    "best",
    "seconds",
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


def normalization_of(normalized: VecNormalize) -> ObsNormalization:
    """A copy of ``VecNormalize``'s observation map as it stands."""
    rms = normalized.obs_rms
    return ObsNormalization(
        rms.mean.astype(np.float64),
        rms.var.astype(np.float64),
        normalized.clip_obs,
        normalized.epsilon,
    )


def validation_score(policy: SB3Policy, controller: str, eval_kwargs: dict, variants: list):
    """(median ITAE of position [m s^2], median final position error [m], diverged count) of
    ``policy`` over ``variants``, run as one batch by the one evaluation path."""
    runs = [run.metrics for run in run_policies(policy, variants, controller, **eval_kwargs)]
    return (
        float(np.median([m["itae_position"] for m in runs])),
        float(np.median([m["final_position_error"] for m in runs])),
        int(sum(m["diverged"] for m in runs)),
    )


class BestOnValidation(BaseCallback):
    """Every ``every`` steps, and before the first, scores the deterministic policy (with the
    observation features, the normalisation of that moment and the action map) on the
    validation ``variants`` and keeps a copy of the policy's parameters and normalisation at the
    lowest median of ``metric`` (``"itae_position"`` or ``"final_position_error"``; a diverged
    run counts first: fewer divergences always win). ``rows`` holds one
    :data:`VALIDATION_COLUMNS` row per evaluation (``seconds``: the wall time from the start of
    training to the end of that evaluation)."""

    def __init__(
        self,
        every: int,
        variants: list[Scenario],
        controller: str,
        eval_kwargs: dict,
        normalized: VecNormalize,
        action_map: Any,
        metric: str = "itae_position",
        features: dict[str, Any] | None = None,
    ):
        super().__init__()
        if metric not in VALIDATION_METRICS:
            raise ValueError(f"metric must be one of {VALIDATION_METRICS}, got {metric!r}")
        self.metric = metric
        self.features = features
        self.every = every
        self.variants = variants
        self.controller = controller
        self.eval_kwargs = eval_kwargs
        self.normalized = normalized
        self.action_map = action_map
        self.rows: list[tuple] = []
        self.best: tuple[tuple[int, float], int, dict, ObsNormalization] | None = None
        self._next = 0

    def _evaluate(self) -> None:
        norm = normalization_of(self.normalized)
        policy = SB3Policy(self.model, norm, self.action_map, features_from_dict(self.features))
        itae, error, diverged = validation_score(
            policy, self.controller, self.eval_kwargs, self.variants
        )
        key = (diverged, itae if self.metric == "itae_position" else error)
        better = self.best is None or key < self.best[0]
        if better:
            state = copy.deepcopy(self.model.policy.state_dict())
            self.best = (key, int(self.num_timesteps), state, norm)
        seconds = time.perf_counter() - self._start
        self.rows.append((int(self.num_timesteps), itae, error, diverged, int(better), seconds))
        self._next = self.num_timesteps + self.every

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._evaluate()  # the initial policy competes too

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._evaluate()
        return True

    def restore_best(self) -> tuple[int, ObsNormalization]:
        """Load the best parameters into the model; returns their timesteps and normalisation."""
        _, timesteps, state, norm = self.best
        self.model.policy.load_state_dict(state)
        return timesteps, norm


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
) -> TrainResult:
    """Train ``algo`` for ``timesteps`` env-steps on ``n_envs`` robots of the fair configuration
    of ``env`` ("torque" or "gains"; ``controller`` and the schedule's ``centre`` gains in gains
    mode) on the training split of ``scenario_set``, seeded by ``seed``; ``overrides`` replace
    hyperparameters of :data:`tune.rl.config.HYPERPARAMETERS` (the smoke tests shorten the
    warm-up). Every ``eval_every`` steps (default :data:`tune.rl.config.EVAL_EVERY` of the
    mode; 0: never) the policy is scored on ``validation_variants`` validation variants
    (:class:`BestOnValidation`) and the best checkpoint is the one returned. ``warm_start``
    (PPO in gains mode): an error schedule the policy is first cloned from
    (:mod:`tune.rl.warm_start`), its decisions not counted in ``timesteps``."""
    if warm_start is not None and (algo, env) != ("ppo", "gains"):
        raise ValueError(f"warm_start is for PPO in gains mode, not {algo} in {env} mode")
    torch.set_num_threads(1)  # a small MLP: threads only contend with the kernel and others
    kwargs = config.env_kwargs(env, controller=controller, scenario_set=scenario_set)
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
        variants = ScenarioSet(scenario_set, "train", config.VALIDATION_SET_SEED).draw(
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
