"""The one tuning cost, shared by the tuner and the gains environment's reward."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numba import vectorize

from .catalog import AGGREGATES
from .jit import cached
from .validation import non_negative


def weighted_cost(position, heading, energy_weight, itae_position, itae_heading, energy):
    """The uncapped cost position * ITAE_position + heading * ITAE_heading + energy_weight *
    energy: the one formula, of plain numbers or symbols (the bounds' CasADi expressions), and
    as :data:`running_cost` a ufunc that broadcasts over arrays and compiles into the envs'
    per-decision reward loop."""
    return position * itae_position + heading * itae_heading + energy_weight * energy


running_cost = cached(
    lambda **options: vectorize(
        ["float64(float64, float64, float64, float64, float64, float64)"], **options
    ),
    weighted_cost,
)


@dataclass(frozen=True)
class CostWeights:
    """Weights of the tuning cost

        J = position * ITAE_position + heading * ITAE_heading + energy * energy

    (ITAE in m s^2 and rad s^2, energy = integral of tau_R^2 + tau_L^2 in N^2 m^2 s). A diverged
    run costs ``diverged_penalty``; a non-diverged cost is capped at half of it, so that every
    diverged run costs more than every non-diverged one. Torque saturation is not a term: it is
    the plant's limit.
    """

    position: float = 1.0
    heading: float = 0.2
    energy: float = 0.1
    diverged_penalty: float = 1e4

    def __post_init__(self) -> None:
        for name in ("position", "heading", "energy", "diverged_penalty"):
            non_negative(f"cost weight {name}", getattr(self, name))

    @property
    def cap(self) -> float:
        """The largest cost a non-diverged run can have."""
        return 0.5 * self.diverged_penalty

    def running(self, itae_position, itae_heading, energy):
        """The uncapped cost of accumulated integrals (scalars or arrays)."""
        return running_cost(
            self.position, self.heading, self.energy, itae_position, itae_heading, energy
        )


# The metrics the cost is made of.
COST_METRICS = ("itae_position", "itae_heading", "energy", "diverged")


def check_metrics(metrics: object) -> Mapping[str, np.ndarray]:
    """``metrics`` if it is a mapping holding every metric of :data:`COST_METRICS`; TypeError if
    it is not a mapping (an array of metric rows has no names to take the terms by), ValueError
    naming a missing metric."""
    if not isinstance(metrics, Mapping):
        raise TypeError(
            "metrics must be a mapping of metric name to array (as rollout and simulate return), "
            f"got {type(metrics).__name__}"
        )
    missing = [name for name in COST_METRICS if name not in metrics]
    if missing:
        raise ValueError(
            f"metrics lack {', '.join(missing)}; the cost needs {', '.join(COST_METRICS)}"
        )
    return metrics


def cost_from_metrics(
    metrics: Mapping[str, np.ndarray], weights: CostWeights | None = None
) -> np.ndarray:
    """Per-run cost from a metrics mapping (as returned by ``rollout``); any shape broadcasts."""
    check_metrics(metrics)
    w = weights or CostWeights()
    raw = w.running(
        np.asarray(metrics["itae_position"]),
        np.asarray(metrics["itae_heading"]),
        np.asarray(metrics["energy"]),
    )
    capped = np.minimum(raw, w.cap)
    return np.where(np.asarray(metrics["diverged"], dtype=bool), w.diverged_penalty, capped)


def _scenario_costs(metrics: Mapping[str, np.ndarray], weights: CostWeights) -> np.ndarray:
    """The per-run costs of metrics over scenarios: arrays of at least one axis, since the
    aggregates reduce over the scenario axis."""
    per_run = cost_from_metrics(metrics, weights)
    if per_run.ndim == 0:
        raise ValueError("metrics must be arrays over the scenarios (shape (..., S)), got scalars")
    return per_run


def mean_cost(
    metrics: Mapping[str, np.ndarray], weights: CostWeights | None = None, axis: int = -1
) -> np.ndarray:
    """Cost of candidates scored on several scenarios (``metrics`` arrays of shape (..., S)).

    Without divergence it is the mean of the per-run costs (each at most ``cap``). A candidate
    that diverges on a fraction f > 0 of the scenarios costs ``cap + (penalty - cap) f``: more
    than any candidate that never diverges, whatever S, and the penalty itself when S = 1.
    """
    w = weights or CostWeights()
    per_run = _scenario_costs(metrics, w)
    fraction = np.asarray(metrics["diverged"], dtype=bool).mean(axis=axis)
    return np.where(
        fraction > 0, w.cap + (w.diverged_penalty - w.cap) * fraction, per_run.mean(axis=axis)
    )


def parse_risk(risk: str) -> float:
    """The tail fraction of a risk measure: ``"mean"`` is 1.0, ``"cvar:A"`` is A in (0, 1]."""
    if risk == "mean":
        return 1.0
    if isinstance(risk, str) and risk.startswith("cvar:"):
        try:
            alpha = float(risk[len("cvar:") :])
        except ValueError:
            alpha = math.nan
        if 0.0 < alpha <= 1.0:
            return alpha
    raise ValueError(f"risk must be 'mean' or 'cvar:A' with 0 < A <= 1, got {risk!r}")


def risk_cost(
    metrics: Mapping[str, np.ndarray], weights: CostWeights | None = None, risk: str = "mean"
) -> np.ndarray:
    """Cost of candidates scored on S scenario variants (``metrics`` arrays of shape (P, S)) under
    a risk measure: ``"mean"`` is :func:`mean_cost`; ``"cvar:A"`` is the conditional value at
    risk, the mean of the worst ceil(A S) per-run costs. Divergence orders candidates as in
    :func:`mean_cost`: one that diverges on a fraction f > 0 of the variants costs
    ``cap + (penalty - cap) f``, more than any that never diverges."""
    alpha = parse_risk(risk)
    if alpha == 1.0:
        return mean_cost(metrics, weights)
    w = weights or CostWeights()
    per_run = _scenario_costs(metrics, w)
    worst = max(1, math.ceil(alpha * per_run.shape[-1]))
    tail = np.sort(per_run, axis=-1)[..., -worst:].mean(axis=-1)
    fraction = np.asarray(metrics["diverged"], dtype=bool).mean(axis=-1)
    return np.where(fraction > 0, w.cap + (w.diverged_penalty - w.cap) * fraction, tail)


AGGREGATE_LABELS = {
    "mean": "mean over scenarios",
    "normalized": "mean of cost / reference over scenarios",
    "worst": "largest cost / reference over scenarios",
}


def check_aggregate(aggregate: str) -> str:
    """``aggregate`` if it is one of ``AGGREGATES``, else ValueError naming it."""
    if not (isinstance(aggregate, str) and aggregate in AGGREGATES):
        raise ValueError(f"aggregate must be one of {', '.join(AGGREGATES)}, got {aggregate!r}")
    return aggregate


def check_references(references, scenarios) -> np.ndarray:
    """(S,) reference costs, one per scenario (in ``scenarios``' order), each a finite number
    > 0; ValueError naming the scenario otherwise: a ratio to 0 or to a non-finite cost means
    nothing."""
    references, scenarios = list(references), list(scenarios)
    if len(references) != len(scenarios):
        raise ValueError(
            f"{len(references)} reference costs for {len(scenarios)} scenarios; one per scenario"
        )
    values = []
    for name, ref in zip(scenarios, references, strict=True):
        ok = isinstance(ref, (int, float, np.floating)) and not isinstance(ref, bool)
        if not (ok and math.isfinite(ref) and ref > 0):
            raise ValueError(
                f"the reference cost of scenario {name!r} is {ref!r}; it must be a finite "
                "number > 0"
            )
        values.append(float(ref))
    return np.asarray(values)


def aggregate_cost(
    metrics: Mapping[str, np.ndarray],
    weights: CostWeights | None = None,
    aggregate: str = "mean",
    references=None,
) -> np.ndarray:
    """Cost of candidates scored on S named scenarios (``metrics`` arrays of shape (..., S)).

    - ``"mean"``: :func:`mean_cost`, the mean of the per-run costs.
    - ``"normalized"``: the mean of the ratios cost_i / ref_i.
    - ``"worst"``: the largest ratio cost_i / ref_i (minimax).

    ``references`` are the S reference costs ref_i (finite, > 0), needed by the two ratio
    aggregates: so that a scenario whose costs are thousands of times another's does not decide
    the aggregate alone. Divergence orders candidates as in :func:`mean_cost`, on the ratio
    scale: one that diverges on a fraction f > 0 of the scenarios costs ``C + (P - C) f``,
    where C and P are the cap and the penalty divided by the smallest reference, more than any
    ratio a capped run can reach.
    """
    check_aggregate(aggregate)
    if aggregate == "mean":
        return mean_cost(metrics, weights)
    w = weights or CostWeights()
    per_run = _scenario_costs(metrics, w)
    if references is None:
        raise ValueError(f"aggregate {aggregate!r} needs the scenarios' reference costs")
    scale = 1.0 / check_references(references, [f"#{j}" for j in range(per_run.shape[-1])])
    ratios = per_run * scale
    value = ratios.mean(axis=-1) if aggregate == "normalized" else ratios.max(axis=-1)
    top = scale.max()
    fraction = np.asarray(metrics["diverged"], dtype=bool).mean(axis=-1)
    ceiling, penalty = w.cap * top, w.diverged_penalty * top
    return np.where(fraction > 0, ceiling + (penalty - ceiling) * fraction, value)
