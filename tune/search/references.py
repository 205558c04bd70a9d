"""The reference cost of each scenario, by which the ``normalized`` and ``worst`` aggregates divide
its cost (:func:`wmr_gym.cost.aggregate_cost`).

For scenario i, ref_i is, in this order:

1. a value the caller gave (``SearchConfig.references``), recorded as ``"given"``;
2. the scenario's cached minimum-cost bound at the search's torque limit (``results/bounds/``,
   :mod:`tune.files.bound_cache`), recorded as ``"bound"``: the lowest cost any controller can
   reach, so cost_i / ref_i >= 1 and 1 is the best possible. It is used only where the search's
   cost is the bound's: a torque limit, the bound's dt and cost weights, and the controller
   sampling every step;
3. otherwise the cost of the start gains on that scenario, recorded as ``"start"``: a ratio then
   says how much the search improved on its start.

A reference that is not a finite number > 0 (a start that diverges there, or a run that costs
nothing) is refused, naming the scenario: a ratio to it means nothing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from wmr_gym import CostWeights, Scenario
from wmr_gym.controllers import Gains
from wmr_gym.cost import check_references

from ..files import bound_cache
from ..files.bound_cache import scenario_name
from .objective import Objective


def bound_applies(
    torque_limit: float | None, dt: float, control_period: float | None, weights: CostWeights
) -> bool:
    """Whether a cached bound's minimum cost is a lower limit of this search's cost: the bound
    is computed under a torque limit, at its own dt and weights, with a torque per step."""
    made = bound_cache.settings()
    return (
        torque_limit is not None
        and dt == made["dt"]
        and control_period in (None, dt)
        and vars(weights) == made["weights"]
    )


def reference_costs(
    tasks: Sequence[str | Scenario],
    controller: str,
    *,
    start: Gains,
    torque_limit: float | None,
    weights: CostWeights,
    dt: float,
    control_period: float | None,
    given: Mapping[str, float] | None = None,
    folder: Path = bound_cache.CACHE,
) -> dict[str, dict]:
    """``{scenario: {"source": "given" | "bound" | "start", "value": ref}}`` in ``tasks``' order.

    Raises:
        ValueError: naming a scenario whose reference is not a finite number > 0, or a given
            reference of a scenario the search does not have.
    """
    names = [scenario_name(t) for t in tasks]
    given = dict(given or {})
    unknown = [n for n in given if n not in names]
    if unknown:
        raise ValueError(
            f"gives a reference for {unknown[0]!r}, which is not a scenario of the search "
            f"({', '.join(names)})"
        )
    found: dict[str, dict] = {}
    use_bound = bound_applies(torque_limit, dt, control_period, weights)
    for task, name in zip(tasks, names, strict=True):
        if name in given:
            found[name] = {"source": "given", "value": given[name]}
        elif use_bound and (doc := bound_cache.cached(task, torque_limit, folder)) is not None:
            found[name] = {"source": "bound", "value": float(doc["minimum_cost"])}
    missing = [t for t, n in zip(tasks, names, strict=True) if n not in found]
    if missing:
        scoring = Objective(
            controller,
            missing,
            torque_limit=torque_limit,
            start=start,
            weights=weights,
            dt=dt,
            control_period=control_period,
        )
        ev = scoring.evaluate_gains(start.to_array()[None, :])
        for j, task in enumerate(missing):
            diverged = bool(np.asarray(ev.metrics["diverged"])[0, j])
            cost = math.nan if diverged else float(ev.scenario_cost[0, j])
            found[scenario_name(task)] = {"source": "start", "value": cost}
    for name in names:
        record = found[name]
        if record["source"] == "start" and not math.isfinite(record["value"]):
            raise ValueError(
                f"the reference cost of scenario {name!r} (start) is not finite: the start gains "
                "diverge there; give other start gains, cache the bound with python -m tune "
                "bound, or aggregate by mean"
            )
    values = check_references([found[n]["value"] for n in names], names)
    for name, value in zip(names, values, strict=True):
        found[name]["value"] = float(value)
    return {name: found[name] for name in names}
