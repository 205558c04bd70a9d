"""What a search writes to its ``--out`` folder and prints.

``best_gains.json`` (a gains file for ``evaluate --gains``), ``history.csv``, ``summary.json``,
``convergence.png`` and, for nsga2, ``pareto.csv`` and ``pareto.png`` (which any other run into
the folder removes, so no front of an earlier search stays beside its results); the checkpoint is
:mod:`tune.search.checkpoint`'s.
"""

from __future__ import annotations

from pathlib import Path

from wmr_gym.controllers import Gains

from ..files.gains import gains_document
from ..files.writers import write_csv, write_json
from ..report.figures import plot_convergence, plot_pareto
from .objective import Evaluation, Objective
from .pareto import non_dominated
from .settings import NSGA2_OBJECTIVES, SearchConfig
from .state import HISTORY_COLUMNS, SearchResult, SearchState

PARETO_FILES = ("pareto.csv", "pareto.png")


def summary_document(
    config: SearchConfig,
    state: SearchState,
    status: str,
    best: Gains,
    hand_tuned: Gains,
    hand_tuned_scores: Evaluation,
    at_bounds: list[dict],
) -> dict:
    """``summary.json``: the settings, the status, and the best and hand-tuned gains with their
    metrics on every scenario; ``at_bounds`` lists the best gains that sit at the search box's
    edge (:meth:`~tune.search.objective.Objective.at_bounds`)."""
    return {
        "settings": config.settings(),
        "status": status,
        "generations": state.generation,
        "evaluations": state.evaluations,
        "wall_time_s": state.elapsed_s,
        "best": {
            "gains": best.to_dict(),
            "metrics": _metrics_doc(state.best, config),
        },
        "at_bounds": at_bounds,
        "hand_tuned": {
            "gains": hand_tuned.to_dict(),
            "metrics": _metrics_doc(hand_tuned_scores, config),
        },
    }


def _metrics_doc(ev: Evaluation, config: SearchConfig) -> dict:
    """The aggregate cost and each scenario's metrics; with a ratio aggregate, each scenario's
    ``ratio``, its cost over its reference (``settings.references``)."""
    scenarios = ev.scenario_metrics(0, config.scenario_names)
    if config.reference_records is not None:
        for name, entry in scenarios.items():
            entry["ratio"] = entry["cost"] / config.reference_records[name]["value"]
    return {"cost": float(ev.cost[0]), "scenarios": scenarios}


def write_outputs(out: Path, result: SearchResult, objective: Objective) -> None:
    """best_gains.json, history.csv, summary.json, convergence.png (and the nsga2 front)."""
    config, state, hand = result.config, result.state, result.hand_tuned
    write_json(out / "best_gains.json", gains_document(result.best))
    write_csv(
        out / "history.csv",
        HISTORY_COLUMNS,
        [[h[c] for c in HISTORY_COLUMNS] for h in state.history],
    )
    write_json(out / "summary.json", result.summary)
    title = (
        f"{config.controller}, {config.optimizer}, {', '.join(config.scenario_names)}, "
        f"torque limit {config.limit_text()}, seed {config.seed}"
    )
    plot_convergence(
        out / "convergence.png",
        state.history,
        hand_tuned_cost=float(hand.cost[0]),
        title=title,
        cost_label=f"cost ({config.aggregate_label()})",
    )
    if state.archive is None:
        for stale in PARETO_FILES:  # of an earlier nsga2 run into this folder
            (out / stale).unlink(missing_ok=True)
    else:
        a = state.archive
        front = non_dominated(a["objectives"])
        names = objective.cls.names()
        write_csv(
            out / "pareto.csv",
            [*names, *NSGA2_OBJECTIVES, "cost"],
            [
                [*map(float, a["gains"][i]), *map(float, a["objectives"][i]), float(a["cost"][i])]
                for i in front
            ],
        )
        plot_pareto(
            out / "pareto.png",
            a["objectives"],
            a["objectives"][front],
            hand_tuned=hand.objectives[0],
            title=title,
        )
