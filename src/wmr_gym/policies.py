"""One evaluation path for every controller: anything with SB3's ``predict`` (an SB3 model, a
scheduled-gains policy, or :class:`FixedGains`, a fixed-gain controller as the constant
gains-mode action) is rolled through the environment by :func:`run_policy`, which returns the
metrics of ``wmr_gym.rollout`` (the env's ``info["metrics"]``).

A predictor follows stable-baselines3's ``evaluate_policy`` convention:
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .controllers import Gains
from .envs import WMREnv
from .scenarios import Scenario


class Predictor(Protocol):
    """SB3's policy interface: an action for an observation (and a recurrent state, unused)."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


class FixedGains:
    """A fixed-gain controller as a predictor of the gains-mode env: the constant action whose
    log-uniform map (``Gains.denormalize``) gives ``gains``, so that an episode of it reproduces
    ``wmr_gym.simulate(scenario, gains.controller, gains)`` sample for sample.

    ValueError for gains that are not positive or lie outside the box of their record (the env
    would clip the action).
    """

    def __init__(self, gains: Gains):
        values = gains.to_array()
        if np.any(values <= 0):  # the log-uniform map has no zero (a PID without its D term)
            zero = [n for n, v in zip(gains.names(), values, strict=True) if v <= 0]
            raise ValueError(
                f"gains {', '.join(zero)} are not positive; a gains-mode action cannot express them"
            )
        action = type(gains).normalize(values)
        outside = [n for n, a in zip(gains.names(), action, strict=True) if not -1 <= a <= 1]
        if outside:
            raise ValueError(
                f"gains {', '.join(outside)} lie outside the {gains.controller} bounds "
                f"{type(gains).bounds().tolist()}; a gains-mode action cannot express them"
            )
        self.gains = gains
        self.controller = gains.controller
        self.action = action  # float64: the gains in force are `gains` to rounding

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation)
        if obs.ndim == 2:  # a batch of observations: one action each
            return np.tile(self.action, (obs.shape[0], 1)), state
        return self.action.copy(), state


@dataclass(frozen=True)
class PolicyRun:
    """One deterministic episode of a predictor: the episode's ``metrics`` (``wmr_gym.rollout``'s
    names, SI units), its undiscounted ``episode_return``, and with ``record=True`` one
    ``trajectory`` row per decision in ``columns`` order (time [s], true state, the action the
    predictor gave for the observation at that time, the step's reward)."""

    metrics: dict[str, Any]
    episode_return: float
    columns: tuple[str, ...]
    trajectory: np.ndarray | None


def run_policy(
    predictor: Predictor,
    scenario: str | Scenario,
    controller: str,
    *,
    record: bool = False,
    observe: Callable[[np.ndarray], np.ndarray] | None = None,
    **env_kwargs: Any,
) -> PolicyRun:
    """Roll ``predictor`` deterministically through ``WMREnv(controller, scenario,
    **env_kwargs)`` from the scenario's start to its horizon (or divergence) and return the
    episode's metrics from ``info["metrics"]``.

    ``observe`` maps the env's observation to the predictor's input (e.g. the observation
    normalisation a policy was trained with); default the identity.
    """
    env = WMREnv(controller, scenario, **env_kwargs)
    obs, _ = env.reset(seed=0)
    columns = (
        ("t", "x", "y", "theta", "v", "omega")
        + tuple(f"action_{j}" for j in range(env.action_space.shape[0]))
        + ("reward",)
    )
    rows: list[list[float]] = []
    state = None
    start = np.ones(1, dtype=bool)
    total = 0.0
    while True:
        seen = obs if observe is None else observe(obs)
        action, state = predictor.predict(
            seen, state=state, episode_start=start, deterministic=True
        )
        start = np.zeros(1, dtype=bool)
        action = np.asarray(action, dtype=np.float64).reshape(env.action_space.shape)
        time, true_state = env.time, env.state
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        if record:
            rows.append([time, *true_state.tolist(), *action.tolist(), reward])
        if terminated or truncated:
            break
    env.close()
    return PolicyRun(
        metrics=info["metrics"],
        episode_return=total,
        columns=columns,
        trajectory=np.array(rows) if record else None,
    )
