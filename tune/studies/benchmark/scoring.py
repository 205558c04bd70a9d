"""Every benchmark row on every column: one evaluation path per kind of controller.

Gains rows go through :func:`wmr_gym.rollout_many` (all seeds and scenarios in one batched call
per torque limit); policy rows through the one env-based evaluation of :mod:`wmr_gym.evaluation`
(the path ``python -m tune rl evaluate`` takes); the bound row is the optimal open-loop records of
:mod:`wmr_gym.bounds`. Each (row, column) gets a :class:`Score`:

- the metrics of ``wmr_gym.rollout`` and the tuning cost, the median over the row's seeds;
  ``diverged`` is the fraction of runs that diverged (over seeds, and on the held-out columns over
  seeds and variants);
- on the held-out realistic columns, each seed's median or 95th percentile over the variants
  (the cost over every variant, the metrics over those that did not diverge), then the median
  over seeds;
- the spread of the cost over seeds (min, max);
- the ratios of the tracking settling time and of the cost to the bound of the same scenario and
  torque limit, where one exists (1.0 is the physical limit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

import wmr_gym
from wmr_gym import ScenarioSet, cost_from_metrics
from wmr_gym.controllers import gains_class
from wmr_gym.kernel import METRIC_NAMES

from ...search.held_out import variant_statistics
from . import plan
from .rows import Row

# The metrics a held-out statistic is taken of: every rollout metric but the divergence flag.
STATISTIC_METRICS = tuple(m for m in METRIC_NAMES if m != "diverged")


@dataclass
class Score:
    """One row on one column (see the module docstring); ``metrics`` holds ``METRIC_NAMES``
    (None where a row has no such figure, as the bound has no peak torque of its own)."""

    metrics: dict
    cost: float | None
    cost_spread: tuple[float, float] | None = None
    settling_ratio: float | None = None
    cost_ratio: float | None = None
    per_seed_cost: list = field(default_factory=list)


def _median(values: Sequence[float | None]) -> float | None:
    kept = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(kept)) if kept else None


def _combine(per_seed: Sequence[dict], costs: Sequence[float], diverged: float) -> Score:
    metrics = {m: _median([d.get(m) for d in per_seed]) for m in STATISTIC_METRICS}
    metrics["diverged"] = diverged
    finite = [c for c in costs if np.isfinite(c)]
    return Score(
        metrics=metrics,
        cost=_median(costs),
        cost_spread=(min(finite), max(finite)) if len(finite) > 1 else None,
        per_seed_cost=[float(c) for c in costs],
    )


def held_out_variants(n: int) -> list:
    """The realistic held-out variants every row is scored on (the same tasks for every row)."""
    return ScenarioSet(plan.REALISTIC, "held_out", plan.SET_SEED).draw(n)


def score_gains_row(row: Row, columns: Sequence[plan.Column], held_out: int) -> dict:
    """``{column: Score}`` of a fixed-gains row, every seed at once."""
    cls = gains_class(row.controller)
    gains = np.array([cls.from_dict(g).to_array() for g in row.gains])
    out = {}
    shapes = [c for c in columns if c.held_out_statistic is None]
    for limit in sorted({c.torque_limit for c in shapes}, key=lambda x: (x is None, x)):
        mine = [c for c in shapes if c.torque_limit == limit]
        m = wmr_gym.rollout_many(
            [c.scenario for c in mine], row.controller, gains, torque_limit=limit
        )
        cost = cost_from_metrics(m)
        for j, column in enumerate(mine):
            per_seed = [{k: float(v[i, j]) for k, v in m.items()} for i in range(len(gains))]
            out[column] = _combine(per_seed, cost[:, j], float(np.mean(m["diverged"][:, j])))
    held = [c for c in columns if c.held_out_statistic is not None]
    if held:
        variants = held_out_variants(held_out)
        m = wmr_gym.rollout_many(variants, row.controller, gains, torque_limit=held[0].torque_limit)
        cost = cost_from_metrics(m)
        stats = [
            variant_statistics({k: v[i] for k, v in m.items()}, cost[i], STATISTIC_METRICS)
            for i in range(len(gains))
        ]
        for column in held:
            s = column.held_out_statistic
            out[column] = _combine(
                [st[s] for st in stats],
                [st[s]["cost"] for st in stats],
                float(np.mean(m["diverged"])),
            )
    return out


def with_ratios(scores: Mapping[plan.Column, Score], bounds: Mapping[plan.Column, Score]) -> None:
    """Fill each score's ratios to the bound of its column, in place."""
    for column, score in scores.items():
        bound = bounds.get(column)
        if bound is None:
            continue
        settle, limit = (
            score.metrics.get("settling_time_tracking"),
            bound.metrics.get("settling_time_tracking"),
        )
        if settle is not None and limit:
            score.settling_ratio = settle / limit
        if score.cost is not None and bound.cost:
            score.cost_ratio = score.cost / bound.cost


def score_bound_row(row: Row) -> dict:
    """``{column: Score}`` of the bound row: the minimum time to the tracking band as its
    tracking settling time, the minimum cost over the bound's window as its cost (the cost
    integrands are non-negative, so this bounds every 20 s cost from below); the other metrics
    are no figures of a bound."""
    out = {}
    for column in plan.LIMITED:
        doc = row.source.get(column.scenario) if column.held_out_statistic is None else None
        if doc is None:
            continue
        metrics = {m: None for m in METRIC_NAMES}
        metrics["settling_time_tracking"] = float(doc["minimum_time_band"])
        metrics["diverged"] = 0.0
        out[column] = Score(metrics=metrics, cost=float(doc["minimum_cost"]))
    return out


def score_policy_row(row: Row, held_out: int) -> dict:
    """``{column: Score}`` of a policy row: each column's episodes through
    :func:`wmr_gym.policies.run_policy` (deterministic actions, the env the policy was scored in
    at training: its ``eval_kwargs``), the env's metrics and the tuner's cost of them."""
    from wmr_gym.policies import run_policies

    policy, doc = row.source["policy"], row.source["doc"]
    kwargs = dict(doc.get("eval_kwargs") or {})

    def run(scenarios: list) -> list[dict]:
        runs = run_policies(policy, scenarios, row.controller, **kwargs)
        return [{k: float(v) for k, v in r.metrics.items()} for r in runs]

    out = {}
    named = [column for column in plan.LIMITED if column.held_out_statistic is None]
    for column, m in zip(named, run([column.scenario for column in named]), strict=True):
        out[column] = _combine([m], [float(cost_from_metrics(m))], m["diverged"])
    held = [c for c in plan.LIMITED if c.held_out_statistic is not None]
    runs = run(held_out_variants(held_out))
    metrics = {k: np.array([r[k] for r in runs]) for k in runs[0]}
    cost = np.asarray(cost_from_metrics(metrics), dtype=float)
    stats = variant_statistics(metrics, cost, STATISTIC_METRICS)
    for column in held:
        s = stats[column.held_out_statistic]
        out[column] = _combine([s], [s["cost"]], float(np.mean(metrics["diverged"])))
    return out


def policy_trajectories(row: Row) -> dict | None:
    """``{scenario: Trajectory}`` of a torque-mode policy on the figure scenarios: its episode's
    wheel torques (the env's action times the limit, held over each control period) replayed
    through :func:`wmr_gym.replay_torques`, which gives the kernel's full trajectory of the same
    run (e1-e3, z1-z2 and the torques as applied). None for a gains policy, whose record holds the
    gains it chose, not torques."""
    from wmr_gym.envs.core import DEFAULT_CONTROL_PERIOD
    from wmr_gym.policies import run_policy

    if row.source["mode"] != "torque":
        return None
    policy, doc = row.source["policy"], row.source["doc"]
    kwargs = dict(doc.get("eval_kwargs") or {})
    limit = kwargs["torque_limit"]
    hold = round(kwargs.get("control_period", DEFAULT_CONTROL_PERIOD) / kwargs.get("dt", 1e-3))
    out = {}
    for scenario in plan.TRAJECTORY_SCENARIOS:
        run = run_policy(policy, scenario, "torque", record=True, **kwargs)
        cols = [run.columns.index("action_0"), run.columns.index("action_1")]
        torques = np.repeat(run.trajectory[:, cols] * limit, hold, axis=0)
        out[scenario] = wmr_gym.replay_torques(
            scenario, torques, torque_limit=limit, dt=kwargs.get("dt", 1e-3)
        )
    return out
