"""The Gymnasium environment of the wheeled mobile robot: direct torque control or gain scheduling."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import logger, spaces

from ..cost import CostWeights
from ..kernel import POSITION
from ..metrics import metrics_to_dict
from ..params import COEF, RobotParams
from ..robot_file import Robot
from ..scenario_sets import ScenarioSet
from ..scenarios import Scenario, get_scenario
from ..validation import seed_value
from .core import (
    DEFAULT_MAX_POSITION_ERROR,
    RobotBatch,
    check_render_mode,
    check_reset_options,
    check_robot_set,
    draw_variant,
    make_config,
    resolve_scenario_set,
    start_posture,
)
from .observation import FLAG, VALUE, observation_names, observation_space


class WMREnv(gym.Env):
    """Tracking a reference trajectory with the differential-drive robot of the paper.

    ## Description

    The robot (docs/model.md: state x, y, theta of the tracked point a = 0.03 m ahead of the
    wheel axle, linear speed v, yaw rate omega; wheel torques tau_R, tau_L) must follow a
    scenario's analytic reference q_r(t) with v_r(t), omega_r(t). The physics (RK4) and, in the
    gains mode, the kinematic law and the torque controller run at ``dt`` = 1 ms in the package's
    compiled kernel (the same code as ``wmr_gym.simulate``); the agent acts every ``period``.

    Two action modes, chosen by ``controller``:

    * ``"torque"`` (id ``wmr_gym/WMRTorque-v0``): the agent is the controller. It sets the two
      wheel torques every ``control_period`` (default 10 ms), held over the 10 physics steps
      underneath.
    * ``"backstepping"`` or ``"pid"`` (id ``wmr_gym/WMRGains-v0``): the agent schedules the gains
      of that controller every ``decision_period`` (default 0.1 s), held while the control laws
      run at 1 ms. A constant action is a fixed-gain controller, and an episode with it reproduces
      ``wmr_gym.simulate(scenario, controller, gains)`` sample for sample.

    ## Action Space

    ``Box(-1, 1, (k,), float32)``. Values outside [-1, 1] are clipped to it; a non-finite value
    raises ``ValueError``.

    Torque mode, k = 2:

    | Num | Action                        | Mapping                      | Unit |
    |-----|-------------------------------|------------------------------|------|
    | 0   | right wheel torque tau_R      | ``torque_limit * clip(a0)``  | N m  |
    | 1   | left wheel torque tau_L       | ``torque_limit * clip(a1)``  | N m  |

    Gains mode: k = 5 for backstepping (k1, k2, k3, k4, k5) and 9 for PID (k1, k2, k3, kp1, ki1,
    kd1, kp2, ki2, kd2), in the order of the controller's Gains record. Each coordinate maps
    log-uniformly onto the bounds the record declares (``Gains.denormalize``): -1 gives the low
    bound, +1 the high one, 0 their geometric mean.

    ## Observation Space

    ``Box(float32)`` of 8 entries (torque mode) or 10 (gains mode), at the state and time reached
    after the step; the errors are in the robot frame, e = R(theta)^T (q_r - q):

    | Num | Observation                                  | Min  | Max | Unit  |
    |-----|----------------------------------------------|------|-----|-------|
    | 0   | e1, along-track error                        | -Inf | Inf | m     |
    | 1   | e2, cross-track error                        | -Inf | Inf | m     |
    | 2   | sin e3 (heading error theta_r - theta)       | -1   | 1   |       |
    | 3   | cos e3                                       | -1   | 1   |       |
    | 4   | v, linear speed                              | -Inf | Inf | m/s   |
    | 5   | omega, yaw rate                              | -Inf | Inf | rad/s |
    | 6   | v_r, reference speed                         | -Inf | Inf | m/s   |
    | 7   | omega_r, reference yaw rate                  | -Inf | Inf | rad/s |
    | 8   | z1 = v_c - v (gains mode only)               | -Inf | Inf | m/s   |
    | 9   | z2 = omega_c - omega (gains mode only)       | -Inf | Inf | rad/s |

    v_c, omega_c are the kinematic law's command with the gains in force (the last action's; at
    reset the box centre's, the gains of action 0).

    ## Rewards

    Minus the increase over the step of the tuner's cost (``wmr_gym.CostWeights``, argument
    ``cost_weights``): position * ITAE_position + heading * ITAE_heading + energy * energy, with
    ITAE = integral of t |e| dt and energy = integral of (tau_R^2 + tau_L^2) dt, accumulated by
    the kernel at 1 ms (the torque effort term is the energy term, in both modes). The cost so far
    is capped at ``CostWeights.cap`` (later steps earn 0), and the step that terminates an
    episode earns minus what brings the return to ``-CostWeights.diverged_penalty``. Hence the
    undiscounted return of an episode is ``-wmr_gym.cost_from_metrics(info["metrics"])``, and in
    gains mode with a constant action it equals minus the tuner's default cost of those gains on
    the scenario.

    ## Starting State

    The scenario's initial posture and velocity at t = 0 (default: deterministic). With
    ``initial_posture_noise`` = (dx, dy, dtheta) the posture is perturbed by a uniform draw in
    [-dx, dx] x [-dy, dy] x [-dtheta, dtheta] from ``self.np_random`` on every reset;
    ``options["initial_posture"]`` sets it exactly instead.

    ## Episode End

    * Termination: the robot is lost, its position error sqrt(e1^2 + e2^2) after a step exceeds
      ``max_position_error`` (default 50 m; paper-offset starts 18 m away), or the kernel
      flagged divergence (non-finite torque or state, or state beyond its bounds; the state is
      kept at its last finite value). ``info["diverged"]`` is True in both cases.
    * Truncation: the scenario's horizon is reached (20 s: 2000 torque-mode or 200 gains-mode
      steps with the default periods). The registered ids carry this as ``max_episode_steps``;
      pass ``max_episode_steps`` to ``gymnasium.make`` as well when a scenario or period changes
      it. The environment truncates at the horizon itself, since the kernel stops there; a
      shorter ``TimeLimit`` may cut an episode earlier.
    * Stepping an ended episode without ``reset`` raises ``RuntimeError``.

    ## Information

    ``info["diverged"]`` (bool) on every step; ``info["gains"]`` (dict by name, gains mode) on
    every step and at reset; on the step that ends an episode (terminated, or truncated at the
    horizon) ``info["metrics"]``: the kernel's metrics of the episode (``wmr_gym.rollout``'s
    names; a lost robot counts as diverged).

    ## Arguments

    ```python
    import gymnasium as gym
    import wmr_gym

    env = gym.make("wmr_gym/WMRTorque-v0", scenario="circle", torque_limit=0.5)
    env = gym.make("wmr_gym/WMRGains-v0", controller="pid", decision_period=0.2,
                   max_episode_steps=100)
    ```

    * ``controller``: ``"torque"`` (the agent sets torques) or ``"backstepping"`` / ``"pid"``
      (the agent sets that controller's gains).
    * ``scenario``: a name in ``wmr_gym.SCENARIOS`` or a ``wmr_gym.Scenario``
      (default ``"paper-origin"``).
    * ``torque_limit``: per-wheel saturation [N m]. Torque mode: the action's scale, default
      0.3 N m (``DEFAULT_TORQUE_LIMIT``: the paper's PID torque peak, the limit the tuner and
      the learned baselines are scored at). Gains mode: default None, no saturation, as in
      ``simulate``. Either mode: a robot file's ``torque_limit``, if it has one, replaces the
      default (an explicit argument wins).
    * ``robot``: the robot, default None (each scenario's own plant, the paper's robot for the
      built-in ones): a TOML robot file's path (``wmr_gym.robot_file.load_robot``), a
      ``wmr_gym.RobotParams`` or a ``wmr_gym.robot_file.Robot``. Its parameters become the plant
      (the controllers' model and, up to a scenario set's mismatch, the simulated robot) of every
      scenario and scenario-set variant; a file's ``[realism]`` options become their realism
      (which excludes a set that draws imperfections: only ``"nominal"`` takes them).
    * ``control_period``: torque mode's decision period [s], default 0.01.
    * ``decision_period``: gains mode's decision period [s], default 0.1.
    * ``dt``: physics and control-law step [s], default 1e-3; the periods and the scenario's
      duration must be whole numbers of it (a last decision shorter than the period covers the
      rest of the horizon).
    * ``max_position_error``: the lost bound [m], default 50.
    * ``initial_posture_noise``: half-widths (x [m], y [m], theta [rad]) of the uniform start
      perturbation, default none.
    * ``cost_weights``: the reward's ``CostWeights``, default the tuner's.
    * ``render_mode``: None, ``"rgb_array"`` ((480, 480, 3) uint8 frames) or ``"human"`` (a
      matplotlib window): the reference path, the robot's trail, body and heading.

    ``reset(seed=..., options={"scenario": ..., "initial_posture": (x, y, theta)})``: the scenario
    option replaces the scenario for this and later episodes, the posture applies to this episode.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        controller: str = "torque",
        scenario: str | Scenario = "paper-origin",
        *,
        torque_limit: float | None | str = "default",
        control_period: float | None = None,
        decision_period: float | None = None,
        dt: float = 1e-3,
        max_position_error: float = DEFAULT_MAX_POSITION_ERROR,
        initial_posture_noise: Sequence[float] | None = None,
        cost_weights: CostWeights | None = None,
        render_mode: str | None = None,
        scenario_set: str | ScenarioSet | None = None,
        robot: str | os.PathLike[str] | RobotParams | Robot | None = None,
    ):
        check_render_mode(render_mode, self.metadata["render_modes"])
        self.scenario_set = resolve_scenario_set(scenario_set)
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
        check_robot_set(self.config.robot, self.scenario_set)
        self.scenario = get_scenario(scenario)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.config.period))}
        k = self.config.action_size
        self.action_space = spaces.Box(-1.0, 1.0, (k,), dtype=np.float32)
        self.observation_space = observation_space(self.config.gains_mode)
        self.observation_names = observation_names(self.config.gains_mode)
        max_delay = 0 if self.scenario_set is None else self.scenario_set.max_delay
        self._robots = RobotBatch(
            self.config,
            [self.scenario],
            parallel=False,
            max_delay=max_delay,
            imperfect=self.scenario_set is not None,
        )
        self.scenario = self._robots.scenarios[0]  # with the robot's plant
        self._action_shape = (k,)
        self._ended = True
        self._renderer = None
        self._path = None
        self._trail = np.zeros((0, 2))
        self._trail_len = 0

    @property
    def state(self) -> np.ndarray:
        """A copy of the true state (x [m], y [m], theta [rad], v [m/s], omega [rad/s])."""
        return self._robots.state[0].copy()

    @property
    def time(self) -> float:
        """Time [s] of the current observation."""
        r = self._robots
        return min(int(r.member_state.k1[0]), r.n_steps) * self.config.dt

    @property
    def episode_steps(self) -> int:
        """Steps from reset to the horizon of the current scenario."""
        return self._robots.n_decisions

    @property
    def gains(self) -> dict[str, float] | None:
        """The gains in force by name (gains mode), else None."""
        return self._robots.gains_dict(0) if self.config.gains_mode else None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        # gymnasium raises its own Error for a negative seed and refuses numpy integers; the
        # package's one seed range (0 to SEED_MAX) is checked here, as a ValueError naming it.
        super().reset(seed=None if seed is None else seed_value("seed", seed))
        options = check_reset_options(options)
        if "scenario_set" in options:
            self.scenario_set = resolve_scenario_set(options["scenario_set"])
            check_robot_set(self.config.robot, self.scenario_set)
        if "scenario" in options:
            self.scenario_set = None  # an explicit scenario replaces the set
            scenario = get_scenario(options["scenario"])
        elif self.scenario_set is not None:
            scenario = draw_variant(self.scenario_set, self.np_random)
        else:
            scenario = self.scenario
        posture = start_posture(
            scenario, self.np_random, self.config.posture_noise, options.get("initial_posture")
        )
        r = self._robots
        if scenario is not self.scenario:
            r.set_scenarios([scenario])
            self.scenario = r.scenarios[0]
            self._path = None
        r.reset_members(0, posture)
        r.observe()
        self._ended = False
        info: dict[str, Any] = {"diverged": False}
        if self.config.gains_mode:
            info["gains"] = r.gains_dict(0)
        if self.render_mode is not None:
            self._trail = np.zeros((r.n_decisions + 1, 2))
            self._trail[0] = r.state[0, POSITION]
            self._trail_len = 1
            if self.render_mode == "human":
                self.render()
        return r.obs[0].copy(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._ended:
            raise RuntimeError("the episode has ended (or never started); call reset()")
        if getattr(action, "shape", None) != self._action_shape:
            if np.shape(action) != self._action_shape:
                raise ValueError(
                    f"action must have shape {self._action_shape}, got {np.shape(action)}"
                )
        r = self._robots
        ended = r.step(action)
        ep = r.episodes
        terminated = bool(ep.flags[0, FLAG.terminated])
        info: dict[str, Any] = {"diverged": terminated}
        if self.config.gains_mode:
            info["gains"] = r.gains_dict(0)
        if ended:
            info["metrics"] = metrics_to_dict(ep.metrics[0])
            self._ended = True
        if self.render_mode is not None:
            self._trail[self._trail_len] = r.state[0, POSITION]
            self._trail_len += 1
            if self.render_mode == "human":
                self.render()
        reward = float(ep.values[0, VALUE.reward])
        return r.obs[0].copy(), reward, terminated, bool(ep.flags[0, FLAG.truncated]), info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            logger.warn(
                "You are calling render method without specifying any render mode. "
                'Set render_mode at initialization, e.g. gym.make(id, render_mode="rgb_array")'
            )
            return None
        from .render import SceneRenderer, reference_path

        if self._renderer is None:
            self._renderer = SceneRenderer(self.render_mode, self.metadata["render_fps"])
        if self._path is None:
            self._path = reference_path(self.scenario)
        t = self.time
        target = self.scenario.reference(t)[:2]
        plant = self._robots.members.plant[0]
        return self._renderer.draw(
            self._path,
            self._trail[: self._trail_len],
            self._robots.state[0],
            (float(target[0]), float(target[1])),
            float(plant[COEF.com_offset]),
            float(plant[COEF.track_width]),
            f"{self.scenario.name}, t = {t:.2f} s",
        )

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
