"""What a search writes to its ``--out`` folder and prints.

``best_gains.json`` (a gains file for ``evaluate --gains``), ``history.csv``, ``summary.json``,
``convergence.png`` and, for nsga2, ``pareto.csv`` and ``pareto.png`` (which any other run into
the folder removes, so no front of an earlier search stays beside its results); the checkpoint is
:mod:`tune.checkpoint`'s.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path

from wmr_gym.controllers import Gains

from . import report
from .gains_io import gains_document
from .objective import Evaluation, Objective
from .settings import NSGA2_OBJECTIVES, SearchConfig
from .state import SearchResult, SearchState

PARETO_FILES = ("pareto.csv", "pareto.png")


def summary_document(
    config: SearchConfig,
    state: SearchState,
    status: str,
    best: Gains,
    hand_tuned: Gains,
    hand_tuned_scores: Evaluation,
) -> dict:
    """``summary.json``: the settings, the status, and the best and hand-tuned gains with their
    metrics on every scenario."""
    return {
        "settings": config.settings(),
        "status": status,
        "generations": state.generation,
        "evaluations": state.evaluations,
        "wall_time_s": state.elapsed_s,
        "best": {
            "gains": best.to_dict(),
            "metrics": _metrics_doc(state.best, config.scenarios),
        },
        "hand_tuned": {
            "gains": hand_tuned.to_dict(),
            "metrics": _metrics_doc(hand_tuned_scores, config.scenarios),
        },
    }


def _metrics_doc(ev: Evaluation, scenarios: Sequence[str]) -> dict:
    return {"cost": float(ev.cost[0]), "scenarios": ev.scenario_metrics(0, scenarios)}


def write_outputs(out: Path, result: SearchResult, objective: Objective) -> None:
    """best_gains.json, history.csv, summary.json, convergence.png (and the nsga2 front)."""
    config, state, hand = result.config, result.state, result.hand_tuned
    report.write_json(out / "best_gains.json", gains_document(result.best))
    report.write_csv(
        out / "history.csv",
        report.HISTORY_COLUMNS,
        [[h[c] for c in report.HISTORY_COLUMNS] for h in state.history],
    )
    report.write_json(out / "summary.json", result.summary)
    title = (
        f"{config.controller}, {config.optimizer}, {', '.join(config.scenarios)}, "
        f"torque limit {config.limit_text()}, seed {config.seed}"
    )
    report.plot_convergence(
        out / "convergence.png",
        state.history,
        hand_tuned_cost=float(hand.cost[0]),
        title=title,
    )
    if state.archive is None:
        for stale in PARETO_FILES:  # of an earlier nsga2 run into this folder
            (out / stale).unlink(missing_ok=True)
    else:
        a = state.archive
        front = report.non_dominated(a["objectives"])
        names = objective.cls.names()
        report.write_csv(
            out / "pareto.csv",
            [*names, *NSGA2_OBJECTIVES, "cost"],
            [
                [*map(float, a["gains"][i]), *map(float, a["objectives"][i]), float(a["cost"][i])]
                for i in front
            ],
        )
        report.plot_pareto(
            out / "pareto.png",
            a["objectives"],
            a["objectives"][front],
            hand_tuned=hand.objectives[0],
            title=title,
        )


def print_result(result: SearchResult, out: Path) -> None:
    """The gains and metrics tables of the hand-tuned and the tuned gains, on stdout."""
    s = result.summary
    config = result.config
    head = (
        f"{config.controller} tuned with {config.optimizer} on {', '.join(config.scenarios)} "
        f"(torque limit {config.limit_text()}, seed {config.seed}): "
        f"{s['evaluations']} evaluations in {s['wall_time_s']:.1f} s"
    )
    if result.status == "interrupted":
        head += f", interrupted after generation {s['generations']} of {config.generations}"
    print(head)
    print(
        report.gains_table(
            [("hand-tuned", s["hand_tuned"]["gains"]), ("tuned", s["best"]["gains"])]
        )
    )
    print()
    rows = []
    for label, key in (("hand-tuned", "hand_tuned"), ("tuned", "best")):
        for name, m in s[key]["metrics"]["scenarios"].items():
            rows.append((label, name, m))
    print(report.metrics_table(rows))
    print(
        f"\ncost (mean over scenarios): hand-tuned {s['hand_tuned']['metrics']['cost']:.4g}, "
        f"tuned {s['best']['metrics']['cost']:.4g}"
    )
    print(f"written to {os.fspath(out)}/")
    if result.status == "interrupted":
        print("resume with the same options and --resume", file=sys.stderr)
