"""What the single and the vector environment share: their configuration, the persistent kernel
arrays of a batch of robots, one decision step through the compiled kernel and the episode's cost.

Timing: the physics and the control laws run at ``dt`` (1 ms); the agent decides every
``period`` = n_sub dt, so decision j covers the samples [j n_sub, (j + 1) n_sub) and the last one
also records the final sample t_N (the kernel evaluates it without integrating past it). With a
constant action an episode therefore processes exactly the samples of ``simulate``.

Cost: ``CostWeights.running`` of the kernel's accumulated ITAE and energy, capped at
``CostWeights.cap``, is the cost so far; each step's reward is minus its increase, and a step that
ends the episode by divergence or loss brings the return to ``-CostWeights.diverged_penalty``. So
an episode's undiscounted return is ``-cost_from_metrics(info["metrics"])``.

Robot: ``robot`` (a robot file's path, a :class:`~wmr_gym.params.RobotParams` or a
:class:`~wmr_gym.robot_file.Robot`) replaces the plant of every scenario the batch runs (named,
given, or drawn from a scenario set); a robot file's torque limit replaces the mode's default,
and its realism options become each scenario's (:func:`with_robot`).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import kernel
from ..catalog import PAPER_TORQUE_LIMIT
from ..controllers import Gains, gains_class
from ..cost import CostWeights
from ..jit import bind
from ..params import RobotParams
from ..realism import Realism
from ..robot_file import Robot, load_robot
from ..scenario_sets import ScenarioSet
from ..scenarios import Scenario, check_posture, get_scenario
from ..simulation import build_batch
from ..validation import (
    finite_vector,
    one_of,
    positive,
    validate_dt,
    validate_torque_limit,
    whole_steps,
)
from .ids import DEFAULT_CONTROL_PERIOD, DEFAULT_DECISION_PERIOD
from .observation import (
    FLAG,
    VALUE,
    DecisionSettings,
    Episodes,
    decide,
    decide_serial,
    first_bad_action,
    observation_names,
    observe,
)

MODES = ("torque", "backstepping", "pid")
# N m per wheel, torque mode: the paper's 0.3 N m (its PID torque peak), the limit the tuner,
# the bounds and the learned baselines are scored at, so that an env scores the same robot.
DEFAULT_TORQUE_LIMIT = PAPER_TORQUE_LIMIT
DEFAULT_MAX_POSITION_ERROR = 50.0  # m


@dataclass(frozen=True)
class EnvConfig:
    """Validated constructor arguments of an environment (see :class:`~wmr_gym.envs.WMREnv`)."""

    controller: str
    torque_limit: float | None
    period: float
    dt: float
    n_sub: int
    max_position_error: float
    posture_noise: np.ndarray
    weights: CostWeights
    robot: Robot | None = None

    @property
    def gains_mode(self) -> bool:
        return self.controller != "torque"

    @property
    def gains_class(self) -> type[Gains] | None:
        return gains_class(self.controller) if self.gains_mode else None

    @property
    def action_size(self) -> int:
        return len(self.gains_class.names()) if self.gains_mode else 2


def check_render_mode(render_mode: str | None, allowed: Sequence[str]) -> None:
    """ValueError unless ``render_mode`` is None or one of ``allowed``."""
    if render_mode is not None and render_mode not in allowed:
        raise ValueError(f"render_mode must be None or one of {list(allowed)}, got {render_mode!r}")


def make_config(
    controller: str,
    torque_limit: float | None | str,
    control_period: float | None,
    decision_period: float | None,
    dt: float,
    max_position_error: float,
    initial_posture_noise: Sequence[float] | None,
    cost_weights: CostWeights | None,
    robot: Any = None,
) -> EnvConfig:
    """Check the constructor arguments, naming the bad one; fill in the mode's defaults (a
    robot file's torque limit, if it gives one, before the mode's)."""
    one_of("controller", controller, MODES)
    gains_mode = controller != "torque"
    dt = validate_dt(dt)
    robot = resolve_robot(robot)
    from_robot = robot is not None and robot.torque_limit_given and _is_default(torque_limit)
    if from_robot:
        torque_limit = robot.torque_limit
    if gains_mode:
        if control_period is not None:
            raise ValueError("control_period is for controller='torque'; use decision_period")
        name = "decision_period"
        period = DEFAULT_DECISION_PERIOD if decision_period is None else decision_period
        limit = None if _is_default(torque_limit) else torque_limit
    else:
        if decision_period is not None:
            raise ValueError("decision_period is for the gains mode; use control_period")
        name = "control_period"
        period = DEFAULT_CONTROL_PERIOD if control_period is None else control_period
        limit = DEFAULT_TORQUE_LIMIT if _is_default(torque_limit) else torque_limit
        if limit is None:
            why = (
                f' ({robot.source or "the robot"} sets torque_limit = "none"; pass one)'
                if from_robot
                else ""
            )
            raise ValueError(f"torque mode needs a finite torque_limit (it scales the action){why}")
    validate_torque_limit(limit)
    period = positive(name, period, "s")
    n_sub = whole_steps(name, period, dt)
    noise = np.zeros(3)
    if initial_posture_noise is not None:
        what = "half-widths >= 0 (x [m], y [m], theta [rad])"
        noise = finite_vector("initial_posture_noise", initial_posture_noise, 3, what)
        if np.any(noise < 0) or np.any(noise[:2] > kernel.MAX_DISTANCE):
            what += f", the position ones <= {kernel.MAX_DISTANCE:g} m"
            raise ValueError(
                f"initial_posture_noise must be 3 finite {what}, got {initial_posture_noise!r}"
            )
    weights = CostWeights() if cost_weights is None else cost_weights
    if not isinstance(weights, CostWeights):
        raise ValueError(f"cost_weights must be a CostWeights, got {cost_weights!r}")
    return EnvConfig(
        controller=controller,
        torque_limit=None if limit is None else float(limit),
        period=period,
        dt=dt,
        n_sub=n_sub,
        max_position_error=positive("max_position_error", max_position_error, "m"),
        posture_noise=noise,
        weights=weights,
        robot=robot,
    )


def _is_default(torque_limit: Any) -> bool:
    return isinstance(torque_limit, str) and torque_limit == "default"


def resolve_robot(value: Any) -> Robot | None:
    """None, a :class:`Robot` record, a RobotParams (a record with no torque limit and no
    realism options), a robot file's path (:func:`~wmr_gym.robot_file.load_robot`) or a
    :meth:`Robot.to_dict` record."""
    if value is None or isinstance(value, Robot):
        return value
    if isinstance(value, RobotParams):
        return Robot(value)
    if isinstance(value, (str, os.PathLike)):
        return load_robot(value)
    if isinstance(value, Mapping):  # a Robot's record, as a trained policy's env_kwargs hold it
        return Robot.from_dict(dict(value))
    raise ValueError(
        f"robot must be a robot file's path, a RobotParams, a Robot, a Robot's record (dict) or "
        f"None, got {value!r}"
    )


def with_robot(scenario: Scenario, robot: Robot | None) -> Scenario:
    """``scenario`` with ``robot``'s parameters as its plant (a mismatch then scales those) and,
    if the robot has realism options, those as its realism, keyed by the scenario's noise seed
    when it has one (a scenario set's variant: each its own draws), else the robot's.

    ValueError if both have realism options: a scenario set that draws imperfections (or a
    scenario with its own) and a robot file with a ``[realism]`` table exclude each other.
    """
    if robot is None:
        return scenario
    if not robot.has_realism:
        return scenario.with_options(plant=robot.params)
    own = scenario.realism
    if own == dataclasses.replace(robot.realism, seed=own.seed):  # applied already
        return scenario.with_options(plant=robot.params)
    if own != Realism(seed=own.seed):
        raise ValueError(
            f"scenario {scenario.name!r} has realism options of its own and robot "
            f"{robot.source or 'record'} has [realism] options; give one of the two"
        )
    realism = dataclasses.replace(robot.realism, seed=own.seed or robot.realism.seed)
    return scenario.with_options(plant=robot.params, realism=realism)


def check_robot_set(robot: Robot | None, scenario_set: ScenarioSet | None) -> None:
    """ValueError now, not at a later reset, if the set's variants cannot take ``robot``
    (:func:`with_robot`); every variant of a set has the same kind of imperfections."""
    if robot is not None and scenario_set is not None:
        with_robot(scenario_set.variant(0), robot)


def start_posture(
    scenario: Scenario, rng: np.random.Generator, noise: np.ndarray, override: Any = None
) -> np.ndarray:
    """The initial posture (x, y, theta) of an episode: ``override`` if given (checked), else the
    scenario's, perturbed by a uniform draw in [-noise, noise] from ``rng`` when noise is set
    (``rng`` is not drawn from otherwise)."""
    if override is not None:
        return check_posture("options['initial_posture']", override)
    posture = np.asarray(scenario.initial_posture, dtype=float)
    if np.any(noise > 0):
        posture = posture + rng.uniform(-noise, noise)
    return posture


RESET_OPTIONS = ("scenario", "scenario_set", "initial_posture")


def check_reset_options(options: Any) -> dict[str, Any]:
    """``reset``'s options as a dict; ValueError for anything but a mapping of known options,
    or for a scenario and a scenario set at once."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(
            f"options must be a dict of reset options ({', '.join(RESET_OPTIONS)}), got {options!r}"
        )
    unknown = sorted(str(k) for k in set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(unknown)}; allowed: {', '.join(RESET_OPTIONS)}"
        )
    if "scenario" in options and "scenario_set" in options:
        raise ValueError("options 'scenario' and 'scenario_set' exclude each other; give one")
    return dict(options)


def resolve_scenario_set(value: Any) -> ScenarioSet | None:
    """None, a ScenarioSet, or a set name (its training split, seed 0)."""
    if value is None or isinstance(value, ScenarioSet):
        return value
    if isinstance(value, str):
        return ScenarioSet(value, "train")
    raise ValueError(f"scenario_set must be a set name, a ScenarioSet or None, got {value!r}")


def draw_variant(scenario_set: ScenarioSet, rng: np.random.Generator) -> Scenario:
    """An episode's variant of ``scenario_set``, chosen by one draw from ``rng``."""
    return scenario_set.variant(int(rng.integers(0, 2**63 - 1)))


def resolve_scenarios(scenario: Any, count: int) -> list[Scenario]:
    """``count`` scenarios from one name/Scenario or a sequence of ``count`` of them."""
    if isinstance(scenario, (str, Scenario)):
        return [get_scenario(scenario)] * count
    items = list(scenario)
    if len(items) != count:
        raise ValueError(f"{len(items)} scenarios given for {count} environments")
    return [get_scenario(s) for s in items]


def _require_real(actions: Any) -> None:
    if np.iscomplexobj(actions):
        raise ValueError(f"actions must be real numbers, got {actions!r}")


class RobotBatch:
    """B robots of one configuration: the kernel's member record (from ``build_batch``), the
    persistent member state, the episodes' bookkeeping and the decision settings, batch axis
    first. One decision of every robot is one compiled call (:func:`observation.decide`)."""

    def __init__(
        self,
        config: EnvConfig,
        scenarios: list[Scenario],
        *,
        parallel: bool,
        max_steps: int | None = None,
        max_delay: int = 0,
        imperfect: bool = False,
    ):
        self.config = config
        self.max_steps = max_steps
        self.max_delay = max_delay
        self.imperfect = imperfect  # keep realism arrays even for ideal scenarios
        self._decide = decide if parallel else decide_serial
        cls = config.gains_class
        self.centre_gains = None if cls is None else cls.denormalize(np.zeros(config.action_size))
        self.set_scenarios(scenarios)

    def set_scenarios(self, scenarios: list[Scenario]) -> None:
        """Rebuild the kernel inputs for these scenarios (one per member, one duration); every
        member must be reset afterwards. Episodes are truncated after ``max_steps`` decisions
        (None: at the horizon). The config's robot, if any, is applied to each
        (:func:`with_robot`); :attr:`scenarios` holds the results."""
        cfg = self.config
        scenarios = [with_robot(s, cfg.robot) for s in scenarios]
        size = len(scenarios)
        if cfg.gains_mode:
            gains = np.tile(self.centre_gains, (size, 1))
        else:
            gains = np.zeros((size, 0))
        b = build_batch(
            scenarios,
            cfg.controller,
            gains,
            torque_limit=cfg.torque_limit,
            dt=cfg.dt,
            imperfect=self.imperfect,
        )
        self.scenarios = list(scenarios)
        self.batch = b
        self.size = size
        self.n_steps = b.n_steps
        self.n_decisions = -(-b.n_steps // cfg.n_sub)
        self.members = b.members  # actions write the gains in force into members.gains in place
        self.gains = b.members.gains
        self.imperfections = b.imperfections
        delays = [s.realism.delay for s in scenarios]
        max_delay = max(self.max_delay, *delays)
        kernel.check_state_size(size, b.n_steps, max_delay)
        self.member_state = kernel.new_member_state(b.state0, b.n_steps, max_delay)
        self.state = self.member_state.state
        self.n_obs = len(observation_names(cfg.gains_mode))
        self.episodes = Episodes(
            decision=np.zeros(size, dtype=np.int64),
            flags=np.zeros((size, len(FLAG)), dtype=np.bool_),
            values=np.zeros((size, len(VALUE))),
            obs=np.zeros((size, self.n_obs), dtype=np.float32),
            metrics=np.zeros((size, kernel.N_METRICS)),
            done=np.zeros(size, dtype=np.bool_),
            reward32=np.zeros(size, dtype=np.float32),
        )
        self.episodes.flags[:, FLAG.active] = True
        self.obs = self.episodes.obs
        self._partly_active = False  # whether the active flags may hold a False
        self.done_count = 0  # members done (terminated or truncated) on the last step
        self.actions = np.zeros((size, cfg.action_size))
        w = cfg.weights
        self.settings = DecisionSettings(
            n_sub=cfg.n_sub,
            n_decisions=self.n_decisions,
            max_steps=self.n_decisions if self.max_steps is None else int(self.max_steps),
            max_position_error=cfg.max_position_error,
            torque_scale=0.0 if cfg.torque_limit is None else cfg.torque_limit,
            weight_position=w.position,
            weight_heading=w.heading,
            weight_energy=w.energy,
            cost_cap=w.cap,
            diverged_penalty=w.diverged_penalty,
        )
        self._bind_step()

    def _bind_step(self) -> None:
        """The compiled decision of every member, bound to this batch's arrays."""
        self._step = bind(
            self._decide,
            self.members,
            self.member_state,
            self.episodes,
            self.batch.horizon,
            self.settings,
            self.actions,
            self.imperfections,
        )

    def __getstate__(self) -> dict:
        # the bound entry point is compiled code, which pickle cannot carry: it is bound again to
        # the unpickled arrays, so that a pickled env continues exactly where it was
        state = self.__dict__.copy()
        del state["_step"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_step()

    def set_member(self, i: int, scenario: Scenario) -> None:
        """Give member ``i`` another scenario of the same horizon (a scenario set's variant),
        in place; the member must be reset afterwards."""
        cfg = self.config
        scenario = with_robot(scenario, cfg.robot)
        one = build_batch(
            [scenario],
            cfg.controller,
            np.zeros((1, 0)),
            torque_limit=cfg.torque_limit,
            dt=cfg.dt,
            imperfect=True,
        )
        if one.n_steps != self.n_steps:
            raise ValueError(
                f"scenario {scenario.name!r} lasts {scenario.duration} s; the batch's horizon is "
                f"{self.n_steps * cfg.dt} s"
            )
        if scenario.realism.delay > self.member_state.delayed.shape[1]:
            raise ValueError(
                f"scenario {scenario.name!r} has an actuator delay of {scenario.realism.delay} "
                f"samples; this batch has room for {self.member_state.delayed.shape[1]}"
            )
        if self.imperfections is None and scenario.realism.active:
            raise ValueError(
                f"scenario {scenario.name!r} has realism options; this batch was built for ideal "
                "robots (give the env a scenario_set to draw imperfect variants)"
            )
        for name in kernel.Members._fields:
            if name not in ("controller", "gains"):
                getattr(self.members, name)[i] = getattr(one.members, name)[0]
        if self.imperfections is not None:
            for name in kernel.Imperfections._fields:
                getattr(self.imperfections, name)[i] = getattr(one.imperfections, name)[0]
        self.batch.state0[i] = one.state0[0]
        self.scenarios[i] = scenario

    def reset_members(self, members: Any, postures: np.ndarray) -> None:
        """Start new episodes for ``members`` (an index array or slice) at ``postures`` (m, 3)
        with the scenarios' initial velocities; the gains in force become the box centre."""
        ms = self.member_state
        ms.state[members, kernel.POSTURE] = postures
        ms.state[members, kernel.VELOCITY] = self.batch.state0[members, kernel.VELOCITY]
        ms.memory[members] = 0.0
        ms.acc[members] = kernel.new_accumulators(1)
        ms.k0[members] = 0
        ms.k1[members] = 0
        ms.disturbance[members] = 0.0
        ms.delayed[members] = 0.0
        self.episodes.values[members, VALUE.capped_cost] = 0.0
        self.episodes.decision[members] = 0
        if self.centre_gains is not None:
            self.gains[members, : self.centre_gains.size] = self.centre_gains

    def observe(self) -> None:
        """Refresh the observation and position error of every member."""
        observe(
            self.members, self.member_state, self.episodes, self.batch.horizon, self.imperfections
        )

    def step(self, actions: Any, active: np.ndarray | None = None) -> int:
        """One decision of every member with the (B, k) ``actions`` of the active members (all
        by default): held torques or gains, the kernel's advance, observation, end flags,
        rewards and the metrics of the episodes that end; returns how many ended (and keeps in
        :attr:`done_count` how many members are done).

        ValueError, with nothing changed, for an action that is not a finite real number.
        """
        if not (isinstance(actions, np.ndarray) and actions.dtype.kind == "f"):
            _require_real(actions)  # the common float array skips the slower check
        ep = self.episodes
        if active is not None:
            ep.flags[:, FLAG.active] = active
        elif self._partly_active:
            ep.flags[:, FLAG.active] = True
        self._partly_active = active is not None
        self.actions[:] = actions
        if self.centre_gains is not None:
            self._load_gains()
        bad, ended, self.done_count = self._step()
        if bad >= 0:
            raise self._action_error(self.actions, bad)
        return ended

    def flag(self, name: str) -> np.ndarray:
        """(B,) view of one of the episodes' FLAG columns, e.g. ``"terminated"``."""
        return self.episodes.flags[:, getattr(FLAG, name)]

    def value(self, name: str) -> np.ndarray:
        """(B,) view of one of the episodes' VALUE columns, e.g. ``"reward"``."""
        return self.episodes.values[:, getattr(VALUE, name)]

    def check_actions(self, actions: Any, active: np.ndarray) -> None:
        """ValueError naming the first action of an active member that is not a finite real
        number; nothing changes."""
        _require_real(actions)
        a = np.asarray(actions, dtype=np.float64).reshape(self.actions.shape)
        flags = np.zeros((self.size, len(FLAG)), dtype=np.bool_)
        flags[:, FLAG.active] = active
        bad = first_bad_action(a, flags)
        if bad >= 0:
            raise self._action_error(a, bad)

    def _action_error(self, actions: np.ndarray, bad: int) -> ValueError:
        member, column = divmod(bad, actions.shape[1])
        return ValueError(
            f"action must be finite; got {actions[member, column]} at index {column}"
            + (f" of environment {member}" if self.size > 1 else "")
        )

    def _load_gains(self) -> None:
        """Gains mode: the active members' actions become the gains in force (log-uniform
        within the Gains record's bounds); nothing changes if an action is not finite."""
        ep = self.episodes
        if first_bad_action(self.actions, ep.flags) >= 0:
            return  # the compiled step reports it
        g = self.config.gains_class.denormalize(self.actions)
        k = self.centre_gains.size
        active = ep.flags[:, FLAG.active]
        if active.all():
            self.gains[:, :k] = g
        else:
            self.gains[active, :k] = g[active]

    def gains_dict(self, member: int) -> dict[str, float]:
        names = self.config.gains_class.names()
        return dict(zip(names, self.gains[member, : len(names)].tolist(), strict=True))
