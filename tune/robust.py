"""Robust tuning: scoring gain sets on a scenario set's held-out split.

A robust search (``python -m tune tune --scenario-set NAME``) aggregates the cost over the
training variants of a set; :func:`held_out_scores` then scores its best gains on the disjoint
held-out split next to the gains tuned on the same training tasks without the set's
imperfections (the ``nominal`` set, see :mod:`wmr_gym.scenario_sets`) and the paper's gains.

Each gain set's entry: ``{"gains", "variants", "diverged", "median": {...}, "p95": {...}}``. The
median and 95th percentile of ``cost`` run over every variant (a diverged run costs the
divergence penalty); those of the metrics over the variants that did not diverge, since a
diverged run's metrics cover only the samples before it (``diverged`` counts them).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

import wmr_gym
from wmr_gym import ScenarioSet, cost_from_metrics
from wmr_gym.controllers import gains_class

from .settings import SearchConfig

HELD_OUT_METRICS = (
    "itae_position",
    "settling_time_tracking",
    "settling_time_velocity",
    "peak_torque",
    "final_position_error",
    "energy",
)
DEFAULT_HELD_OUT = 100  # variants


def nominal_config(config: SearchConfig) -> SearchConfig:
    """The same search on the same training tasks without the set's imperfections, by mean cost."""
    return dataclasses.replace(config, scenario_set="nominal", risk="mean")


def held_out_scores(
    config: SearchConfig, gains: Mapping[str, dict], n: int = DEFAULT_HELD_OUT
) -> dict:
    """``{label: entry}`` of each ``{name: value}`` gain set on ``n`` held-out variants of the
    search's scenario set (same seed), at its torque limit and dt."""
    variants = ScenarioSet(config.scenario_set, "held_out", config.set_seed).draw(n)
    cls = gains_class(config.controller)
    rows = np.array([cls.from_dict(g).to_array() for g in gains.values()])
    metrics = wmr_gym.rollout_many(
        variants, config.controller, rows, torque_limit=config.torque_limit, dt=config.dt
    )
    cost = cost_from_metrics(metrics, config.weights)
    out = {}
    for i, (label, g) in enumerate(gains.items()):
        row = {name: np.asarray(values[i]) for name, values in metrics.items()}
        out[label] = {"gains": dict(g), **variant_statistics(row, cost[i])}
    return out


def variant_statistics(
    metrics: Mapping[str, np.ndarray], cost: np.ndarray, names: Sequence[str] = HELD_OUT_METRICS
) -> dict:
    """``{"variants", "diverged", "median", "p95"}`` of one controller's runs on n variants
    (``metrics`` and ``cost`` of shape (n,)): the cost's over every variant, the metrics' over
    the variants that did not diverge (those of ``names``)."""
    diverged = np.asarray(metrics["diverged"], dtype=bool)
    kept = ~diverged
    median = {"cost": float(np.median(cost))}
    p95 = {"cost": float(np.percentile(cost, 95))}
    for name in names:
        values = np.asarray(metrics[name])[kept]
        if values.size:
            median[name] = float(np.median(values))
            p95[name] = float(np.percentile(values, 95))
    return {
        "variants": int(diverged.size),
        "diverged": int(diverged.sum()),
        "median": median,
        "p95": p95,
    }


def format_held_out(scores: Mapping[str, dict], set_name: str) -> str:
    """A few lines of text: each gain set's divergences, median and p95 of ITAE and cost."""
    lines = [f"held-out {set_name} variants ({next(iter(scores.values()))['variants']}):"]
    for label, entry in scores.items():
        itae_m = entry["median"].get("itae_position", float("nan"))
        itae_p = entry["p95"].get("itae_position", float("nan"))
        lines.append(
            f"  {label:8s} diverged {entry['diverged']:3d}   ITAE median {itae_m:.4g}  "
            f"p95 {itae_p:.4g}   cost median {entry['median']['cost']:.4g}  "
            f"p95 {entry['p95']['cost']:.4g}"
        )
    return "\n".join(lines)
