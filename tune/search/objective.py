"""The tuning objective: a batch of candidates in normalised coordinates -> their costs.

Search space. A candidate is a vector x in [-1, 1]^k_free of normalised log-gain coordinates of the
gains that are not frozen (``Gains.denormalize``: -1 is a gain's low bound, +1 its high bound,
log-uniform in between, the bounds are each Gains record's ``BOUNDS``). Frozen gains keep their
start values exactly, even where a start value lies outside the box (the paper's PID has
kd1 = kd2 = 0, which log coordinates cannot hold). The start point ``x0`` is the start gains'
normalised coordinates clipped into the box; a non-positive start gain starts at -1 (its low bound,
effectively zero for the PID derivative gains).

Cost. The one tuning cost of :func:`wmr_gym.cost_from_metrics` (shared with the gains environment),
aggregated over the scenarios by :func:`wmr_gym.cost.mean_cost`: per run, J = w_p ITAE_position +
w_h ITAE_heading + w_e energy, capped at half of the divergence penalty; the mean over scenarios,
except that a candidate diverging on any scenario costs more than every one that never does. Torque saturation is not a
term: the limit is part of the plant.

All candidates of a population and all scenarios go through one batched
:func:`wmr_gym.rollout_many` call, made by the objective's executor (:mod:`tune.search.executors`): the
function itself in this process by default, or the same batch split into chunks on a Dask or Ray
cluster, with bit-identical results. :meth:`Objective.__call__` is a batch in, costs out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import wmr_gym
from wmr_gym import CostWeights, cost_from_metrics
from wmr_gym.controllers import Gains, gains_class
from wmr_gym.cost import aggregate_cost, check_aggregate, check_references, parse_risk, risk_cost
from wmr_gym.simulation import RolloutRequest

from ..errors import SettingError
from .executors import Executor, LocalExecutor


@dataclass(frozen=True)
class Evaluation:
    """The scores of a batch of P candidates on S scenarios.

    Attributes:
        gains: (P, k) full gain arrays in the Gains record's field order.
        cost: (P,) the scenario aggregate of the per-run costs (:func:`wmr_gym.cost.mean_cost`).
        scenario_cost: (P, S) per-run cost.
        metrics: ``{metric: (P, S) array}`` as returned by :func:`wmr_gym.rollout_many`.
        objectives: (P, 2) the two NSGA-II objectives, mean over scenarios of the per-run tracking
            part (w_p ITAE_position + w_h ITAE_heading) and energy part (w_e energy) of the cost,
            each capped like the cost, and the divergence penalty for a diverged run.
    """

    gains: np.ndarray
    cost: np.ndarray
    scenario_cost: np.ndarray
    metrics: dict
    objectives: np.ndarray

    def row(self, i: int) -> Evaluation:
        """The scores of candidate ``i`` alone, as a batch of one (copies)."""

        def one(values: np.ndarray) -> np.ndarray:
            return values[i : i + 1].copy()

        return Evaluation(
            gains=one(self.gains),
            cost=one(self.cost),
            scenario_cost=one(self.scenario_cost),
            metrics={name: one(values) for name, values in self.metrics.items()},
            objectives=one(self.objectives),
        )

    def scenario_metrics(self, row: int, scenarios: Sequence[str]) -> dict:
        """``{scenario: {metric: value, "cost": value}}`` of one candidate, JSON-ready: a
        non-finite value (from a run beyond what the model represents, flagged diverged) is
        None."""
        out = {}
        for j, name in enumerate(scenarios):
            entry = {}
            for metric, values in self.metrics.items():
                v = values[row, j]
                entry[metric] = bool(v) if metric == "diverged" else _finite_or_none(v)
            entry["cost"] = float(self.scenario_cost[row, j])
            out[name] = entry
        return out


def free_gains(controller: str, freeze: Sequence[str]) -> np.ndarray:
    """The indices of the gains of ``controller`` not in ``freeze``; SettingError if ``freeze``
    names a gain it does not have, or every gain."""
    names = gains_class(controller).names()
    unknown = [n for n in dict.fromkeys(freeze) if n not in names]
    if unknown:
        raise SettingError(
            "freeze",
            f"names unknown {controller} gain(s) {', '.join(map(str, unknown))}; "
            f"allowed: {', '.join(names)}",
        )
    free = np.array([i for i, n in enumerate(names) if n not in set(freeze)], dtype=int)
    if free.size == 0:
        raise SettingError("freeze", f"leaves no {controller} gain to tune")
    return free


# A best gain this close to its box's edge, as a fraction of the box's log width, is reported.
EDGE_FRACTION = 0.01


def _finite_or_none(value: float) -> float | None:
    value = float(value)
    return value if np.isfinite(value) else None


class Objective:
    """Mean-over-scenarios tuning cost of candidates in normalised coordinates of the free gains.

    Args:
        controller: ``"backstepping"`` or ``"pid"``.
        scenarios: scenario names (see ``wmr_gym.SCENARIOS``) or Scenarios (a scenario set's
            variants); the cost aggregates over them.
        torque_limit: per-wheel saturation [N m]; None for none.
        start: the start gains (default: the paper's); frozen gains keep these values.
        freeze: names of the gains held at their start values.
        weights: cost weights (default: ``CostWeights()``, the shared default).
        dt: integration step [s].
        control_period: the controller's sample period [s] (None: ``dt``).
        bounds: ``{name: (low, high)}`` boxes replacing those of the Gains ``BOUNDS``.
        risk: how the per-scenario costs aggregate (:func:`wmr_gym.cost.risk_cost`): ``"mean"``
            or ``"cvar:A"``, the mean of the worst fraction A (over a scenario set's variants).
        aggregate: how the named scenarios' costs aggregate
            (:func:`wmr_gym.cost.aggregate_cost`): ``"mean"``, ``"normalized"`` or ``"worst"``;
            the two ratio aggregates need ``references``, one cost per scenario, and exclude a
            risk other than the mean.
        executor: where the batched rollouts run (default: this process).
    """

    def __init__(
        self,
        controller: str,
        scenarios: Sequence[str],
        *,
        torque_limit: float | None = None,
        start: Gains | None = None,
        freeze: Sequence[str] = (),
        weights: CostWeights | None = None,
        dt: float = 1e-3,
        control_period: float | None = None,
        bounds: dict | None = None,
        risk: str = "mean",
        aggregate: str = "mean",
        references: Sequence[float] | None = None,
        executor: Executor | None = None,
    ) -> None:
        self.executor = executor if executor is not None else LocalExecutor()
        self.cls = gains_class(controller)
        parse_risk(risk)
        self.risk = risk
        self.controller = controller
        self.scenarios = tuple(scenarios)
        if not self.scenarios:
            raise ValueError("at least one scenario is needed")
        for s in self.scenarios:
            wmr_gym.get_scenario(s)
        self.aggregate = check_aggregate(aggregate)
        self.references = None
        if aggregate != "mean":
            if risk != "mean":
                raise ValueError(f"aggregate {aggregate!r} and risk {risk!r} exclude each other")
            names = [s if isinstance(s, str) else s.name for s in self.scenarios]
            if references is None:
                raise ValueError(f"aggregate {aggregate!r} needs one reference cost per scenario")
            self.references = check_references(references, names)
        self.torque_limit = torque_limit
        self.weights = weights or CostWeights()
        self.dt = dt
        self.control_period = control_period
        self.box = self.cls.box(bounds)
        self.start = start if start is not None else self.cls.paper()
        if not isinstance(self.start, self.cls):
            raise ValueError(
                f"start gains are {type(self.start).__name__}, not {self.cls.__name__}"
            )
        names = self.cls.names()
        self.free = free_gains(controller, freeze)
        self.free_names = tuple(names[i] for i in self.free)
        self.frozen_names = tuple(n for n in names if n in set(freeze))
        self._start = self.start.to_array()

    @property
    def n_free(self) -> int:
        """Number of searched coordinates k_free."""
        return int(self.free.size)

    @property
    def x0(self) -> np.ndarray:
        """(k_free,) normalised start of the free gains, clipped into [-1, 1]."""
        low = self.box[:, 0]
        x = self.cls.normalize(np.where(self._start > 0, self._start, low), self.box)
        return np.clip(x[self.free], -1.0, 1.0)

    def gains(self, x: Any) -> np.ndarray:
        """(P, k) full gains of (P, k_free) normalised coordinates (clipped into [-1, 1])."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.ndim != 2 or x.shape[1] != self.n_free:
            raise ValueError(
                f"candidates must have shape (P, {self.n_free}) for the free gains "
                f"{self.free_names}, got {np.shape(x)}"
            )
        coords = np.zeros((x.shape[0], self._start.size))
        coords[:, self.free] = x
        full = np.tile(self._start, (x.shape[0], 1))
        full[:, self.free] = self.cls.denormalize(coords, self.box)[:, self.free]
        return full

    def request(self, gains: Any) -> RolloutRequest:
        """The batched rollout that scores (P, k) full gain arrays on every scenario."""
        return RolloutRequest(
            self.scenarios,
            self.controller,
            np.atleast_2d(np.asarray(gains, dtype=float)),
            torque_limit=self.torque_limit,
            dt=self.dt,
            control_period=self.control_period,
        )

    def evaluate_gains(self, gains: Any) -> Evaluation:
        """Score (P, k) full gain arrays with one batched rollout over every scenario."""
        request = self.request(gains)
        return self.score(request, self.executor.rollout_requests([request])[0])

    def score(self, request: RolloutRequest, metrics: dict) -> Evaluation:
        """The Evaluation of ``request``'s gains from the metrics its rollout gave."""
        g = request.gains
        scenario_cost = cost_from_metrics(metrics, self.weights)
        w = self.weights
        diverged = np.asarray(metrics["diverged"], dtype=bool)
        tracking = w.running(metrics["itae_position"], metrics["itae_heading"], 0.0)
        energy = w.running(0.0, 0.0, metrics["energy"])
        parts = [
            np.where(diverged, w.diverged_penalty, np.minimum(p, w.cap)) for p in (tracking, energy)
        ]
        return Evaluation(
            gains=g,
            cost=(
                risk_cost(metrics, self.weights, self.risk)
                if self.references is None
                else aggregate_cost(metrics, self.weights, self.aggregate, self.references)
            ),
            scenario_cost=scenario_cost,
            metrics=metrics,
            objectives=np.stack([p.mean(axis=1) for p in parts], axis=1),
        )

    def evaluate(self, x: Any) -> Evaluation:
        """Score (P, k_free) candidates in normalised coordinates."""
        return self.evaluate_gains(self.gains(x))

    def __call__(self, x: Any) -> np.ndarray:
        """(P,) mean-over-scenarios costs of (P, k_free) normalised candidates."""
        return self.evaluate(x).cost

    def at_bounds(self, gains_row: np.ndarray) -> list[dict]:
        """The free gains of ``gains_row`` within ``EDGE_FRACTION`` of their box's width from an
        edge, in the log coordinates searched: ``[{"gain", "value", "edge", "bound"}]``, where
        a wider box might do better."""
        x = self.cls.normalize(np.maximum(np.asarray(gains_row, dtype=float), 1e-300), self.box)
        found = []
        for i in self.free:
            name = self.cls.names()[i]
            for edge, side, column in (("low", -1.0, 0), ("high", 1.0, 1)):
                if side * x[i] >= 1.0 - 2.0 * EDGE_FRACTION:
                    found.append(
                        {
                            "gain": name,
                            "value": float(gains_row[i]),
                            "edge": edge,
                            "bound": float(self.box[i, column]),
                        }
                    )
        return found

    def record(self, gains_row: np.ndarray) -> Gains:
        """The Gains record of one full gain row."""
        return self.cls.from_array(gains_row)
