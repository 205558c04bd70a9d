"""Native vector environment: N robots in one batch through the parallel compiled kernel."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import logger, spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import kernel
from ..cost import CostWeights
from ..kernel import POSITION, POSTURE
from ..metrics import metrics_to_dict
from ..params import COEF, RobotParams
from ..robot_file import Robot
from ..scenario_sets import ScenarioSet
from ..scenarios import Scenario
from ..validation import SEED_MAX, integer, seed_value
from .core import (
    DEFAULT_MAX_POSITION_ERROR,
    RobotBatch,
    check_render_mode,
    check_reset_options,
    check_robot_set,
    draw_variant,
    make_config,
    resolve_scenario_set,
    resolve_scenarios,
    start_posture,
)
from .observation import observation_names, observation_space

# From this many envs on, the threaded kernel beats the single-threaded one (thread start-up).
PARALLEL_MIN_ENVS = 16


def reset_seeds(seed: Any, num_envs: int) -> int | list[int] | None:
    """A vector reset's ``seed``: None, one seed (the members take seed, seed + 1, ...) or one per
    member, each in [0, SEED_MAX], as Python ints (gymnasium raises its own Error for a negative
    seed and refuses numpy integers); ValueError naming the bad one."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        return seed_value("seed", seed)
    if (
        isinstance(seed, (str, bytes))
        or not isinstance(seed, (Sequence, np.ndarray))
        or (isinstance(seed, np.ndarray) and seed.ndim != 1)
        or len(seed) != num_envs
    ):
        raise ValueError(
            f"seed must be an integer in [0, {SEED_MAX}] or a sequence of {num_envs} of them "
            f"(one per environment), got {seed!r}"
        )
    return [seed_value(f"seed[{i}]", s) for i, s in enumerate(seed)]


class WMRVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~wmr_gym.envs.WMREnv` stepped as one batch.

    Spaces, reward, episode end and arguments are those of :class:`~wmr_gym.envs.WMREnv`, with the
    batch axis first: observations (num_envs, 8 or 10) float32, actions (num_envs, k), rewards
    float64, terminations and truncations bool. All robots advance in one call of the compiled
    kernel, threaded over members.

    Differences from the single env:

    * ``scenario`` may also be a sequence of ``num_envs`` scenarios sharing one duration.
    * ``max_episode_steps`` (set by ``gymnasium.make_vec`` from the registration) truncates
      episodes after that many steps, like ``TimeLimit`` on the single env.
    * Autoreset (Gymnasium's default ``AutoresetMode.NEXT_STEP``): the step after a member's
      episode ends returns its reset observation with reward 0, terminated and truncated False and
      ignores its action. ``reset(seed=s)`` seeds member i with s + i (or takes a list of seeds),
      so member i follows ``WMREnv.reset(seed=s + i)`` and later unseeded resets exactly.
    * ``reset`` options apply to every member: ``scenario`` (one or a sequence), and
      ``initial_posture`` of shape (3,) or (num_envs, 3) for this episode.
    * ``info`` follows Gymnasium's vector convention: ``info["diverged"]``, ``info["gains"][name]``
      and, for members whose episode ended on this step, ``info["metrics"][name]``, each a
      (num_envs,) array with its ``"_name"`` mask.
    * ``render_mode="rgb_array"``: ``render()`` returns a tuple of one frame per member.
    * ``parallel``: advance the members in threads (``kernel.advance_batch``) or in one
      (``kernel.advance_batch_serial``); default threads from ``PARALLEL_MIN_ENVS`` envs on.
      Both give identical results.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        controller: str = "torque",
        scenario: str | Scenario | Sequence[str | Scenario] = "paper-origin",
        *,
        torque_limit: float | None | str = "default",
        control_period: float | None = None,
        decision_period: float | None = None,
        dt: float = 1e-3,
        max_position_error: float = DEFAULT_MAX_POSITION_ERROR,
        initial_posture_noise: Sequence[float] | None = None,
        cost_weights: CostWeights | None = None,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        parallel: bool | None = None,
        scenario_set: str | ScenarioSet | None = None,
        robot: str | os.PathLike[str] | RobotParams | Robot | None = None,
    ):
        integer("num_envs", num_envs, 1, kernel.MAX_MEMBERS)
        if max_episode_steps is not None:
            integer("max_episode_steps", max_episode_steps, 1)
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.config = make_config(
            controller,
            torque_limit,
            control_period,
            decision_period,
            dt,
            max_position_error,
            initial_posture_noise,
            cost_weights,
            robot,
        )
        self.num_envs = int(num_envs)
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config.period))}
        self.scenarios = resolve_scenarios(scenario, self.num_envs)
        k = self.config.action_size
        self.single_action_space = spaces.Box(-1.0, 1.0, (k,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = observation_space(self.config.gains_mode)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.observation_names = observation_names(self.config.gains_mode)
        if parallel is None:
            parallel = self.num_envs >= PARALLEL_MIN_ENVS
        self.parallel = bool(parallel)
        self.scenario_set = resolve_scenario_set(scenario_set)
        check_robot_set(self.config.robot, self.scenario_set)
        self._robots = RobotBatch(
            self.config,
            self.scenarios,
            parallel=self.parallel,
            max_steps=self.max_episode_steps,
            max_delay=0 if self.scenario_set is None else self.scenario_set.max_delay,
            imperfect=self.scenario_set is not None,
        )
        self.scenarios = self._robots.scenarios  # with the robot's plant
        self._rngs: list[np.random.Generator] | None = None
        self._action_shape = (self.num_envs, k)
        self._prev_done = np.zeros(self.num_envs, dtype=np.bool_)  # members to restart
        self._restart_pending = False  # whether _prev_done holds a True
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._started = False
        self._renderer = None
        self._paths: dict[int, np.ndarray] = {}
        self._trail = np.zeros((self.num_envs, 0, 2))
        self._trail_len = np.zeros(self.num_envs, dtype=np.int64)

    @property
    def states(self) -> np.ndarray:
        """A copy of the (num_envs, 5) true states (x, y, theta, v, omega)."""
        return self._robots.state.copy()

    @property
    def times(self) -> np.ndarray:
        """Time [s] of each member's current observation, (num_envs,) float64 (``WMREnv.time``)."""
        r = self._robots
        return np.minimum(r.member_state.k1, r.n_steps) * self.config.dt

    def _seed(self, seed: int | Sequence[int] | None) -> None:
        if seed is None:
            if self._rngs is None:
                self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
            return
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"{len(seeds)} seeds given for {self.num_envs} environments")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]

    def _info(self, diverged: np.ndarray) -> dict[str, Any]:
        info: dict[str, Any] = {"diverged": diverged, "_diverged": self._all.copy()}
        if self.config.gains_mode:
            g = self._robots.gains
            gains: dict[str, Any] = {}
            for j, name in enumerate(self.config.gains_class.names()):
                gains[name] = g[:, j].copy()
                gains[f"_{name}"] = self._all.copy()
            info["gains"] = gains
            info["_gains"] = self._all.copy()
        return info

    def reset(
        self,
        *,
        seed: int | Sequence[int] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = reset_seeds(seed, self.num_envs)  # before anything changes
        options = check_reset_options(options)
        if "scenario_set" in options:
            self.scenario_set = resolve_scenario_set(options["scenario_set"])
            check_robot_set(self.config.robot, self.scenario_set)
        if "scenario" in options:
            self.scenario_set = None  # explicit scenarios replace the set
            scenarios = resolve_scenarios(options["scenario"], self.num_envs)
        else:
            scenarios = self.scenarios
        override = options.get("initial_posture")
        if override is not None:
            override = np.asarray(override, dtype=float)
            if override.ndim == 1:
                override = np.broadcast_to(override, (self.num_envs, override.shape[0]))
            if override.shape != (self.num_envs, 3):
                raise ValueError(
                    "options['initial_posture'] must have shape (3,) or "
                    f"({self.num_envs}, 3), got {np.shape(options['initial_posture'])}"
                )
        self._seed(seed)
        if self.scenario_set is not None:  # each member draws its variant from its generator
            scenarios = [draw_variant(self.scenario_set, rng) for rng in self._rngs]
        noise = self.config.posture_noise
        postures = np.array(
            [
                start_posture(sc, rng, noise, None if override is None else override[i])
                for i, (sc, rng) in enumerate(zip(scenarios, self._rngs, strict=True))
            ]
        )
        r = self._robots
        if scenarios is not self.scenarios:
            r.set_scenarios(scenarios)
            self.scenarios = r.scenarios
            self._paths = {}
        r.reset_members(slice(None), postures)
        r.observe()
        self._prev_done[:] = False
        self._restart_pending = False
        self._started = True
        if self.render_mode is not None:
            self._trail = np.zeros((self.num_envs, r.n_decisions + 1, 2))
            self._trail[:, 0] = r.state[:, POSITION]
            self._trail_len[:] = 1
        return r.obs.copy(), self._info(np.zeros(self.num_envs, dtype=np.bool_))

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        shape = self._action_shape
        if np.shape(actions) != shape:
            raise ValueError(f"actions must have shape {shape}, got {np.shape(actions)}")
        r = self._robots
        if self._restart_pending:
            restart = self._prev_done
            active = ~restart
            r.check_actions(actions, active)  # before any restart draws from the generators
            self._restart(np.flatnonzero(restart))
            ended = r.step(actions, active)
        else:  # every member acts
            ended = r.step(actions)
        self._close_step()
        terminated = r.flag("terminated").copy()
        truncated = r.flag("truncated").copy()
        info = self._info(terminated.copy())
        if ended:
            done = terminated | r.flag("at_horizon")
            rows = r.episodes.metrics
            metrics: dict[str, Any] = {}
            for name, values in metrics_to_dict(rows).items():
                metrics[name] = values
                metrics[f"_{name}"] = done.copy()
            info["metrics"] = metrics
            info["_metrics"] = done
        return r.obs.copy(), r.value("reward").copy(), terminated, truncated, info

    def step_all(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One decision of every member under same-step autoreset, with SB3's results: the lean
        step of :class:`wmr_gym.sb3.WMRVecEnv`. No member may be waiting for its restart (call
        :meth:`restart_ended` after a step that ended an episode), and no info is built.

        ``actions`` is a (num_envs, k) array. Returns fresh arrays: observations
        (num_envs, n_obs) float32, rewards float32 and dones (terminated or truncated); when
        :attr:`restart_pending`, :meth:`ended_flags` and :meth:`ended_metrics` tell the rest.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._restart_pending:
            raise RuntimeError("members wait for their restart; call restart_ended() first")
        if actions.shape != self._action_shape:
            raise ValueError(f"actions must have shape {self._action_shape}, got {actions.shape}")
        r = self._robots
        r.step(actions)
        self._close_step()
        ep = r.episodes
        return ep.obs.copy(), ep.reward32.copy(), ep.done.copy()

    def compiled_decision(self) -> Callable[[], Any]:
        """The one compiled call that a step makes (every member's decision: kernel,
        observations, rewards), bound to this env's arrays, for measuring what any Python
        around it costs (``python -m tune perf``); calling it steps the members without any
        bookkeeping."""
        return self._robots._step

    def _close_step(self) -> None:
        """After a step: which members restart next (terminated or truncated), and the render
        trail."""
        r = self._robots
        pending = r.done_count > 0
        if pending or self._restart_pending:  # else _prev_done is already all False
            self._prev_done = r.episodes.done.copy()
        self._restart_pending = pending
        if self.render_mode is not None:
            rows_index = np.arange(self.num_envs)
            self._trail[rows_index, self._trail_len] = r.state[:, POSITION]
            self._trail_len += 1

    def ended_flags(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the last step's (terminated, truncated) flags, (num_envs,) bool each."""
        r = self._robots
        return r.flag("terminated").copy(), r.flag("truncated").copy()

    def ended_metrics(self) -> dict[int, dict[str, float | bool]]:
        """``{member: metrics}`` of the episodes that ended (terminated or at the horizon) on the
        last step, each as ``WMREnv``'s ``info["metrics"]``; read it before
        :meth:`restart_ended`."""
        r = self._robots
        ended = r.flag("terminated") | r.flag("at_horizon")
        rows = r.episodes.metrics
        return {int(i): metrics_to_dict(rows[i]) for i in np.flatnonzero(ended)}

    def _restart(self, members: np.ndarray) -> None:
        """New episodes for ``members`` (indices), drawing from their generators as the single
        env's unseeded ``reset`` does: a scenario set's variant, then the posture noise."""
        r = self._robots
        if self.scenario_set is not None:
            for i in members:
                r.set_member(i, draw_variant(self.scenario_set, self._rngs[i]))
            self.scenarios = r.scenarios
            self._paths = {}
        noise = self.config.posture_noise
        if np.any(noise > 0):
            postures = np.array(
                [start_posture(self.scenarios[i], self._rngs[i], noise) for i in members]
            )
        else:  # no draw: the scenarios' postures
            postures = r.batch.state0[members, POSTURE]
        r.reset_members(members, postures)
        if self.render_mode is not None:
            self._trail_len[members] = 0

    def restart_ended(self) -> np.ndarray:
        """Same-step autoreset (SB3's convention, used by :class:`wmr_gym.sb3.WMRVecEnv`):
        restart now the members whose episode ended on the last step and return their indices;
        the observation of the next step's caller is then their reset observation, and the next
        ``step`` acts on every member. The ended members' last observations must be read before.
        """
        members = np.flatnonzero(self._prev_done)
        if members.size:
            self._restart(members)
            r = self._robots
            r.observe()  # the others' observations are recomputed unchanged
            self._prev_done[:] = False
            self._restart_pending = False
            if self.render_mode is not None:
                self._trail[members, 0] = r.state[members, POSITION]
                self._trail_len[members] = 1
        return members

    @property
    def restart_pending(self) -> bool:
        """Whether an episode ended on the last step (its member restarts on the next ``step``,
        or now by :meth:`restart_ended`)."""
        return self._restart_pending

    @property
    def episode_steps(self) -> int:
        """Steps from reset to the horizon of the members' scenarios (they share one duration)."""
        return self._robots.n_decisions

    @property
    def gains_in_force(self) -> np.ndarray:
        """A copy of the (num_envs, k) gains in force (gains mode), in the Gains record's order."""
        k = self.config.action_size if self.config.gains_mode else 0
        return self._robots.gains[:, :k].copy()

    @property
    def observations(self) -> np.ndarray:
        """A copy of the (num_envs, n_obs) float32 observations of the members' current step."""
        return self._robots.obs.copy()

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            logger.warn("render() called without a render_mode; set render_mode='rgb_array'")
            return None
        from .render import SceneRenderer, reference_path

        if self._renderer is None:
            self._renderer = SceneRenderer(self.render_mode, self.metadata["render_fps"])
        r = self._robots
        frames = []
        for i, sc in enumerate(self.scenarios):
            key = id(sc)
            if key not in self._paths:
                self._paths[key] = reference_path(sc)
            t = min(int(r.member_state.k1[i]), r.n_steps) * self.config.dt
            target = sc.reference(t)[:2]
            plant = r.members.plant[i]
            frames.append(
                self._renderer.draw(
                    self._paths[key],
                    self._trail[i, : self._trail_len[i]],
                    r.state[i],
                    (float(target[0]), float(target[1])),
                    float(plant[COEF.com_offset]),
                    float(plant[COEF.track_width]),
                    f"{sc.name} [{i}], t = {t:.2f} s",
                )
            )
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
