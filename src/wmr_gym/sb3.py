"""stable-baselines3's ``VecEnv`` over the compiled batch: SB3 trains on one kernel call per step
instead of N Python envs. Needs the ``rl`` extra (``pip install "wmr-gym[rl]"``); ``import
wmr_gym`` does not import this module.

``WMRVecEnv(n, ...)`` steps exactly as ``DummyVecEnv([lambda: gym.make(id, ...)] * n)`` over the
single env, seeded the same way (``seed(s)``: member i follows ``WMREnv.reset(seed=s + i)``):
SB3's same-step autoreset (the observation returned for a member whose episode ended is the next
episode's first, its last one is ``info["terminal_observation"]``), ``done = terminated or
truncated``, ``info["TimeLimit.truncated"] = truncated and not terminated``, float32 rewards.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from .envs.vector_env import WMRVectorEnv

PER_MEMBER_ATTRIBUTES = ("scenario",)  # get_attr answers these member by member


class WMRVecEnv(VecEnv):
    """``num_envs`` robots of :class:`~wmr_gym.envs.WMREnv` as one SB3 ``VecEnv``.

    :param num_envs: number of robots (>= 1).
    :param controller: ``"torque"`` (the policy sets wheel torques) or ``"backstepping"`` /
        ``"pid"`` (the policy schedules that controller's gains).
    :param env_kwargs: the keyword arguments of :class:`~wmr_gym.envs.WMREnv` (``scenario``,
        ``torque_limit`` [N m], ``control_period`` [s], ``decision_period`` [s], ``dt`` [s],
        ``max_position_error`` [m], ``initial_posture_noise``, ``cost_weights``,
        ``scenario_set``, ``render_mode="rgb_array"``), plus :class:`WMRVectorEnv`'s
        ``max_episode_steps`` and ``parallel``.

    Infos are one dict per member: ``diverged``, ``gains`` (gains mode), ``metrics`` on the step
    an episode ends (the kernel's metrics, as ``WMREnv``'s ``info["metrics"]``),
    ``TimeLimit.truncated`` and, when done, ``terminal_observation``. The members share one
    configuration: ``set_attr`` and ``env_method`` act on the batch, so they take every index
    or none; ``get_attr`` answers ``scenario`` per member and any other attribute of the batch
    (``config``, ``observation_names``, ...) once per index.
    """

    def __init__(self, num_envs: int, controller: str = "torque", **env_kwargs: Any):
        self.venv = WMRVectorEnv(num_envs, controller, **env_kwargs)
        super().__init__(
            self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space
        )
        self.actions = np.zeros(self.venv.action_space.shape, dtype=np.float32)
        self._gains_names = (
            self.venv.config.gains_class.names() if self.venv.config.gains_mode else ()
        )
        self._quiet_infos = [{"diverged": False, "TimeLimit.truncated": False}] * self.num_envs

    # --- SB3's VecEnv interface ---------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        seeds = self._seeds
        seed: list[int] | None = None
        if any(s is not None for s in seeds):
            if any(s is None for s in seeds):
                raise ValueError(f"seed every member or none, got seeds {seeds}")
            seed = [int(s) for s in seeds]
        options = self._options
        option = options[0] if options[0] else None
        if any(o != options[0] for o in options):
            raise ValueError("WMRVecEnv applies one set of reset options to every member")
        obs, info = self.venv.reset(seed=seed, options=option)
        self.reset_infos = self._reset_infos()
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self.actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        venv = self.venv
        actions = self.actions
        if not isinstance(actions, np.ndarray):
            actions = np.asarray(actions)
        obs, rewards, dones = venv.step_all(actions)
        if not venv.restart_pending:  # the common step: no episode ended, so none diverged
            infos = list(map(dict.copy, self._quiet_infos))  # fresh dicts: callers may add keys
            self._add_gains(infos)
            return obs, rewards, dones, infos
        terminated, truncated = venv.ended_flags()
        infos = [
            {"diverged": d, "TimeLimit.truncated": cut}
            for d, cut in zip(terminated.tolist(), (truncated & ~terminated).tolist(), strict=True)
        ]
        self._add_gains(infos)
        for i, metrics in venv.ended_metrics().items():
            infos[i]["metrics"] = metrics
        ended = venv.restart_ended()  # same-step autoreset
        for i in ended:
            infos[i]["terminal_observation"] = obs[i]
        obs = venv.observations
        reset_infos = self._reset_infos()
        for i in ended:  # the reset's info, as DummyVecEnv keeps it
            self.reset_infos[i] = reset_infos[i]
        return obs, rewards, dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        members = list(self._get_indices(indices))
        if attr_name in PER_MEMBER_ATTRIBUTES:
            scenarios = self.venv.scenarios
            return [scenarios[i] for i in members]
        value = getattr(self.venv, attr_name)
        return [value for _ in members]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._whole_batch(indices, "set_attr")
        setattr(self.venv, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        self._whole_batch(indices, "env_method")
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result for _ in range(self.num_envs)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # no member is a wrapped gym.Env

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return list(self.venv.render())

    # --- helpers ------------------------------------------------------------------------------

    @property
    def render_mode(self) -> str | None:
        return self.venv.render_mode

    @render_mode.setter
    def render_mode(self, value: str | None) -> None:
        if value != self.venv.render_mode:  # VecEnv.__init__ assigns the members' own mode
            raise ValueError("render_mode is fixed at construction")

    def _whole_batch(self, indices: VecEnvIndices, what: str) -> None:
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"WMRVecEnv.{what} acts on the whole batch (its members share one "
                f"configuration); give indices=None, got {indices!r}"
            )

    def _reset_infos(self) -> list[dict[str, Any]]:
        """One info dict per member, as the single env's ``reset`` gives it."""
        infos: list[dict[str, Any]] = [{"diverged": False} for _ in range(self.num_envs)]
        self._add_gains(infos)
        return infos

    def _add_gains(self, infos: list[dict[str, Any]]) -> None:
        """Gains mode: each member's gains in force by name, into its info."""
        if self._gains_names:
            rows = self.venv.gains_in_force.tolist()
            for out, row in zip(infos, rows, strict=True):
                out["gains"] = dict(zip(self._gains_names, row, strict=True))
