"""One evaluation path for every controller: anything with SB3's ``predict`` (an SB3 model, a
scheduled-gains policy, or :class:`FixedGains`, a fixed-gain controller as the constant
gains-mode action) is rolled through the environment by :func:`run_policy` (one scenario) or
:func:`run_policies` (many, as one batch), which return the metrics of ``wmr_gym.rollout`` (the
env's ``info["metrics"]``).

A predictor follows stable-baselines3's ``evaluate_policy`` convention:
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from .controllers import Gains
from .envs import WMRVectorEnv
from .scenarios import Scenario, get_scenario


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
    """Roll ``predictor`` deterministically through the episode of ``WMREnv(controller,
    scenario, **env_kwargs)`` from the scenario's start to its horizon (or divergence) and return
    the episode's metrics, ``info["metrics"]``: :func:`run_policies` of one scenario.

    ``observe`` maps the env's observation to the predictor's input (e.g. the observation
    normalisation a policy was trained with); default the identity.
    """
    return run_policies(
        predictor, [scenario], controller, record=record, observe=observe, **env_kwargs
    )[0]


def run_policies(
    predictor: Predictor,
    scenarios: Sequence[str | Scenario],
    controller: str,
    *,
    record: bool = False,
    observe: Callable[[np.ndarray], np.ndarray] | None = None,
    **env_kwargs: Any,
) -> list[PolicyRun]:
    """One :class:`PolicyRun` per scenario, in order: each scenario's episode as
    :func:`run_policy` describes it, the scenarios of one duration stepped together by a
    :class:`~wmr_gym.envs.WMRVectorEnv` and the predictor given their observations as one batch
    (one row each, ``episode_start`` set on the first). Each member is seeded 0 as the single
    env's ``reset(seed=0)``, so a run is the single env's episode sample for sample whenever the
    predictor acts on each row alone; a member whose episode has ended (by divergence, before
    the others) keeps being stepped by the batch, and what it does then is discarded.
    """
    resolved = [get_scenario(s) for s in scenarios]
    runs: list[PolicyRun | None] = [None] * len(resolved)
    by_duration: dict[float, list[int]] = {}
    for i, scenario in enumerate(resolved):
        by_duration.setdefault(scenario.duration, []).append(i)
    for members in by_duration.values():
        group = [resolved[i] for i in members]
        for i, run in zip(
            members,
            _run_batch(predictor, group, controller, record, observe, env_kwargs),
            strict=True,
        ):
            runs[i] = run
    return runs


def _run_batch(
    predictor: Predictor,
    scenarios: list[Scenario],
    controller: str,
    record: bool,
    observe: Callable[[np.ndarray], np.ndarray] | None,
    env_kwargs: dict[str, Any],
) -> list[PolicyRun]:
    n = len(scenarios)
    env = WMRVectorEnv(n, controller, scenarios, **env_kwargs)
    obs, _ = env.reset(seed=[0] * n)
    k = env.single_action_space.shape[0]
    columns = (
        ("t", "x", "y", "theta", "v", "omega")
        + tuple(f"action_{j}" for j in range(k))
        + ("reward",)
    )
    rows: list[np.ndarray] = []
    metrics: list[dict[str, Any] | None] = [None] * n
    lengths = np.zeros(n, dtype=np.int64)
    totals = np.zeros(n)
    running = np.ones(n, dtype=bool)
    state = None
    start = np.ones(n, dtype=bool)
    steps = 0
    while running.any():
        seen = obs if observe is None else observe(obs)
        action, state = predictor.predict(
            seen, state=state, episode_start=start, deterministic=True
        )
        start = np.zeros(n, dtype=bool)
        action = np.asarray(action, dtype=np.float64).reshape(n, k)
        before = np.column_stack([env.times, env.states, action]) if record else None
        obs, reward, terminated, truncated, _ = env.step(action)
        totals[running] += reward[running]
        steps += 1
        if record:
            rows.append(np.column_stack([before, reward]))
        ended = running & (terminated | truncated)
        if ended.any():
            found = env.ended_metrics()
            for i in np.flatnonzero(ended):
                metrics[i] = found[int(i)]
                lengths[i] = steps
            running &= ~ended
    env.close()
    table = np.stack(rows, axis=1) if record else None
    return [
        PolicyRun(
            metrics=metrics[i],
            episode_return=float(totals[i]),
            columns=columns,
            trajectory=None if table is None else table[i, : lengths[i]],
        )
        for i in range(n)
    ]
