"""The main job, ``python -m tune`` with no arguments: tune both controllers on the paper's
scenarios under the paper's 0.3 N m torque peak and compare with the hand-tuned gains.

Searches (CMA-ES, seed 0, torque limit 0.3 N m per wheel, dt = 1 ms):

- ``<controller>/``: the main result, tuned on the mean cost over paper-origin and paper-offset
  (``MAIN_BUDGET`` evaluations);
- ``<controller>-paper-origin/``: tuned on paper-origin alone (``ORIGIN_BUDGET`` evaluations), the
  run the paper-origin settling-time targets are measured on. paper-offset's cost is hundreds of
  times paper-origin's, so the two-scenario mean all but ignores how fast paper-origin settles;
  this run shows what that costs.

Every gain set is scored on both paper scenarios in one table, printed and written to
``results/latest/table.md`` with the searches' folders beside it.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from wmr_gym.atomic import write_atomic_text
from wmr_gym.controllers import gains_class

from . import bound, report
from .cli import INTERRUPTED_STATUS
from .objective import Objective
from .optimizers import default_popsize
from .paths import probe_folder
from .search import run_search
from .settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT, SearchConfig

OUT = Path("results") / "latest"
CONTROLLERS = ("backstepping", "pid")
MAIN_BUDGET = 2000  # evaluations, each one candidate on both paper scenarios
ORIGIN_BUDGET = 1500  # evaluations on paper-origin alone
SEED = 0


def _config(controller: str, scenarios: tuple[str, ...], budget: int) -> SearchConfig:
    cls = gains_class(controller)
    return SearchConfig(
        controller=controller,
        optimizer="cmaes",
        scenarios=scenarios,
        torque_limit=PAPER_TORQUE_LIMIT,
        budget=budget,
        popsize=default_popsize("cmaes", len(cls.names())),
        seed=SEED,
        start=cls.paper().to_dict(),
    )


def run_main_job(out: Path = OUT, progress: bool = True) -> int:
    """Run the four searches, print the comparison table and write everything under ``out``;
    status 130 if interrupted (SIGINT)."""
    try:
        return _run(out, progress)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS


def _run(out: Path, progress: bool) -> int:
    probe_folder("the main job's output folder", out)
    t0 = time.perf_counter()
    bounds = {name: bound.cached(name, PAPER_TORQUE_LIMIT) for name in PAPER_SCENARIOS}
    sections = []
    for controller in CONTROLLERS:
        runs = [
            ("tuned", _config(controller, PAPER_SCENARIOS, MAIN_BUDGET), out / controller),
            (
                "tuned on paper-origin",
                _config(controller, ("paper-origin",), ORIGIN_BUDGET),
                out / f"{controller}-paper-origin",
            ),
        ]
        gains = [("hand-tuned", gains_class(controller).paper().to_dict())]
        for label, config, folder in runs:
            result = run_search(config, folder, progress=progress)
            if result.status == "interrupted":
                print(
                    f"interrupted; {folder}/ holds the best so far and a checkpoint",
                    file=sys.stderr,
                )
                return INTERRUPTED_STATUS
            gains.append((label, result.best_gains))
        scoring = Objective(controller, PAPER_SCENARIOS, torque_limit=PAPER_TORQUE_LIMIT)
        cls = gains_class(controller)
        rows, costs = [], []
        for label, g in gains:
            ev = scoring.evaluate_gains(cls.from_dict(g).to_array()[None, :])
            for name, m in ev.scenario_metrics(0, PAPER_SCENARIOS).items():
                rows.append((label, name, {**m, **_ratios(m, bounds[name])}))
            costs.append(f"{label} {ev.cost[0]:.4g}")
        metrics = (
            report.metrics_table(rows, RATIO_COLUMNS)
            + f"\nmean cost over {' and '.join(PAPER_SCENARIOS)}: {', '.join(costs)}\n"
            + _bound_lines(bounds)
        )
        sections.append((controller, report.gains_table(gains), metrics))
    wall = time.perf_counter() - t0
    text = _format(sections, wall)
    print(text)
    write_atomic_text(out / "table.md", lambda f: f.write(_markdown(sections, wall)))
    print(f"written to {out}/")
    return 0


# Each controller's settling time and cost over the optimal open-loop bound (1.0 is the limit).
RATIO_COLUMNS = (
    ("track_ratio", "track / bound", "{:.3g}"),
    ("cost_ratio", "cost / bound", "{:.3g}"),
)


def _ratios(metrics: dict, doc: dict | None) -> dict:
    if doc is None:
        return {}
    settle = metrics.get("settling_time_tracking")
    return {
        "track_ratio": None if settle is None else settle / doc["minimum_time_band"],
        "cost_ratio": metrics["cost"] / doc["minimum_cost"],
    }


def _bound_lines(bounds: dict) -> str:
    """One line per scenario: its cached bounds (``python -m tune bound``), or how to get them."""
    lines = []
    for name, doc in bounds.items():
        if doc is None:
            lines.append(f"{name}: " + bound.UNAVAILABLE.format(scenario=name))
        else:
            lines.append(
                f"{name} bounds (results/bounds/, python -m tune bound): minimum time to the "
                f"band {doc['minimum_time_band']:.4g} s, onto the reference "
                f"{doc['minimum_time_exact']:.4g} s, minimum cost {doc['minimum_cost']:.4g} "
                f"over {doc['window']:g} s"
            )
    return "\n".join(lines)


def _heading(wall: float) -> str:
    return (
        f"CMA-ES, seed {SEED}, per-wheel torque limit {PAPER_TORQUE_LIMIT} N m, dt = 1 ms; "
        f"'tuned': {MAIN_BUDGET} evaluations on {' + '.join(PAPER_SCENARIOS)} (mean cost), "
        f"'tuned on paper-origin': {ORIGIN_BUDGET} evaluations on paper-origin. "
        f"Every gain set scored on both scenarios. Wall time {wall:.1f} s."
    )


def _format(sections: list, wall: float) -> str:
    parts = [_heading(wall)]
    for controller, gains, metrics in sections:
        parts += ["", f"== {controller} ==", gains, "", metrics]
    return "\n".join(parts)


def _markdown(sections: list, wall: float) -> str:
    parts = ["# Tuned vs hand-tuned gains (`python -m tune`)", "", _heading(wall)]
    for controller, gains, metrics in sections:
        parts += ["", f"## {controller}", "", "```", gains, "", metrics, "```"]
    return "\n".join(parts) + "\n"
