"""Held-out statistics: how a controller did over many scenario variants, by the one function
every caller uses (:func:`variant_statistics`), and robust tuning's scoring of gain sets on a
scenario set's held-out split (:func:`held_out_scores`).

A robust search (``python -m tune tune --scenario-set NAME``) aggregates the cost over the
training variants of a set; :func:`held_out_scores` then scores its best gains on the disjoint
held-out split next to the gains tuned on the same training tasks without the set's
imperfections (the ``nominal`` set, see :mod:`wmr_gym.scenario_sets`) and the paper's gains.
Each gain set's entry: ``{"gains", "variants", "diverged", "median": {...}, "p95": {...}}``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym import RobotParams, ScenarioSet, cost_from_metrics
from wmr_gym.controllers import gains_class

from ..defaults import DEFAULT_HELD_OUT
from ..files.writers import write_json
from .checkpoint import CHECKPOINT_NAMES
from .executors import Executor
from .loop import run_search
from .settings import SearchConfig
from .state import SearchResult

HELD_OUT_METRICS = (
    "itae_position",
    "settling_time_tracking",
    "settling_time_velocity",
    "peak_torque",
    "final_position_error",
    "energy",
)
STATISTICS = {
    "median": lambda values: float(np.median(values)),
    "p95": lambda values: float(np.percentile(values, 95)),
    "worst": lambda values: float(np.max(values)),
}


def held_out_scores(
    config: SearchConfig, gains: Mapping[str, dict], n: int = DEFAULT_HELD_OUT
) -> dict:
    """``{label: entry}`` of each ``{name: value}`` gain set on ``n`` held-out variants of the
    search's scenario set (same seed), at its torque limit and dt."""
    plant = RobotParams.paper() if config.robot is None else config.robot
    variants = ScenarioSet(config.scenario_set, "held_out", config.set_seed, plant=plant).draw(n)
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
    metrics: Mapping[str, np.ndarray],
    cost: np.ndarray | None = None,
    names: Sequence[str] = HELD_OUT_METRICS,
    statistics: Sequence[str] = ("median", "p95"),
) -> dict:
    """The held-out statistics of one controller's runs on n variants (``metrics`` and ``cost``
    arrays of shape (n,)): ``{"variants", "diverged", STATISTIC: {...} for each of
    statistics}``, each statistic (``"median"``, ``"p95"``, ``"worst"``: the maximum) of the
    cost and of the metrics ``names``.

    How diverged runs count, for every caller (``tune --scenario-set``, ``rl compare``, the
    benchmark): the cost's statistics run over every variant, a diverged run costing the
    divergence penalty, so a controller that diverges cannot look cheap; the metrics'
    statistics run over the variants that did not diverge, since a diverged run's metrics
    cover only the samples before it and would flatter it (a metric is left out where every
    run diverged); ``diverged`` counts the runs they leave out."""
    diverged = np.asarray(metrics["diverged"], dtype=bool)
    kept = ~diverged
    out: dict = {"variants": int(diverged.size), "diverged": int(diverged.sum())}
    for statistic in statistics:
        out[statistic] = {}
        if cost is not None:
            out[statistic]["cost"] = STATISTICS[statistic](np.asarray(cost, dtype=float))
    for name in names:
        values = np.asarray(metrics[name], dtype=float)[kept]
        if values.size:
            for statistic in statistics:
                out[statistic][name] = STATISTICS[statistic](values)
    return out


def robust_held_out(
    result: SearchResult,
    out: Path,
    n: int = DEFAULT_HELD_OUT,
    *,
    nominal_gains: dict | None = None,
    resume: bool = False,
    progress: bool = True,
    executor: Executor | None = None,
) -> dict | None:
    """Score a finished robust search's best gains on ``n`` held-out variants beside the
    nominal gains (``nominal_gains``, or tuned into ``out/nominal`` by
    :meth:`~tune.search.settings.SearchConfig.nominal`, resumed there with ``resume``) and the
    paper's; the scores go into ``out/summary.json`` too. None if the nominal search was
    interrupted."""
    config = result.config
    if nominal_gains is None:
        folder = out / "nominal"
        nominal = run_search(
            config.nominal(),
            folder,
            # an earlier version's checkpoint too, so that --resume refuses it rather than
            # silently starting the nominal search afresh
            resume=resume and any((folder / n).exists() for n in CHECKPOINT_NAMES),
            progress=progress,
            executor=executor,
        )
        if nominal.status != "complete":
            return None
        nominal_gains = nominal.best_gains
    paper = gains_class(config.controller).paper().to_dict()
    scores = held_out_scores(
        config, {"robust": result.best_gains, "nominal": nominal_gains, "paper": paper}, n
    )
    result.summary["held_out"] = scores
    write_json(out / "summary.json", result.summary)
    return scores
