"""The main job, ``python -m tune`` with no arguments: tune both controllers on the paper's
scenarios under the paper's 0.3 N m torque peak and compare with the hand-tuned gains.

Searches (CMA-ES, seed 0, torque limit 0.3 N m per wheel, dt = 1 ms):

- ``<controller>/``: the main result, tuned on the mean cost over paper-origin and paper-offset
  (``Budgets.main`` evaluations);
- ``<controller>-paper-origin/``: tuned on paper-origin alone (``Budgets.origin`` evaluations),
  the run the paper-origin settling-time targets are measured on. paper-offset's cost is hundreds
  of times paper-origin's, so the two-scenario mean all but ignores how fast paper-origin
  settles; this run shows what that costs.

Every gain set is scored on both paper scenarios (:class:`MainJob`, the data), and the table of
those scores (:func:`table_text`) is written to ``results/latest/table.md`` with the searches'
folders beside it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from wmr_gym.controllers import CONTROLLERS, gains_class
from wmr_gym.cost import AGGREGATE_LABELS

from ..defaults import Budgets
from ..files import bound_cache
from ..files.writers import write_text
from ..report.tables import gains_table, metrics_table
from ..search.loop import run_searches
from ..search.objective import Objective
from ..search.settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT, SearchConfig

OUT = Path("results") / "latest"
SEED = 0
# Each gain set's settling time and cost over the optimal open-loop bound (1.0 is the limit).
RATIO_COLUMNS = (
    ("track_ratio", "track / bound", "{:.3g}"),
    ("cost_ratio", "cost / bound", "{:.3g}"),
)


@dataclass
class Section:
    """One controller's part of the table.

    Attributes:
        controller: the controller.
        gains: ``(label, {gain: value})`` per gain set: the paper's, then each search's best.
        rows: ``(label, scenario, metrics)`` per gain set and scenario: the metrics of
            :meth:`tune.search.objective.Evaluation.scenario_metrics`, with the ratios to the
            scenario's bound where one is cached (``track_ratio``, ``cost_ratio``).
        mean_costs: ``(label, cost)`` per gain set: the mean cost over both scenarios.
    """

    controller: str
    gains: list[tuple[str, dict]] = field(default_factory=list)
    rows: list[tuple[str, str, dict]] = field(default_factory=list)
    mean_costs: list[tuple[str, float]] = field(default_factory=list)


@dataclass
class MainJob:
    """What the main job found (``status`` ``"complete"``), or where it stopped: the search in
    ``interrupted`` (its folder) holds the best so far and a checkpoint."""

    budgets: Budgets
    bounds: dict
    sections: list[Section]
    wall_s: float
    status: str = "complete"
    interrupted: Path | None = None
    aggregate: str = "mean"


# How the 'tuned' search aggregates the two scenarios' costs by default. Measured by
# ``python -m tune aggregate`` (results/aggregate.md): "normalized" and "worst" trade paper-offset's
# cost ratio (about 1.0x -> 2.1x the bound) for paper-origin's (about 13x -> 2.1x), which is no
# free gain, so the mean stays the default.
DEFAULT_AGGREGATE = "mean"


def search_config(
    controller: str, scenarios: tuple[str, ...], budget: int, aggregate: str = "mean"
) -> SearchConfig:
    """One of the main job's searches."""
    return SearchConfig(
        controller=controller, scenarios=scenarios, budget=budget, seed=SEED, aggregate=aggregate
    )


def run_main_job(
    out: Path = OUT,
    budgets: Budgets = Budgets(),
    progress: bool = True,
    aggregate: str = DEFAULT_AGGREGATE,
) -> MainJob:
    """Run the four searches, score every gain set and write ``out/table.md`` (once all are
    complete); the searches' folders are ``out/<controller>[-paper-origin]``. ``aggregate`` is
    how the two-scenario searches aggregate (:func:`wmr_gym.cost.aggregate_cost`; the
    paper-origin searches have one scenario, and aggregate by the mean). (The command line
    probes ``out`` before calling this.)"""
    t0 = time.perf_counter()
    bounds = {name: bound_cache.cached(name, PAPER_TORQUE_LIMIT) for name in PAPER_SCENARIOS}
    job = MainJob(budgets, bounds, [], 0.0, aggregate=aggregate)
    runs = [  # (controller, label, settings, folder)
        (c, label, config, folder)
        for c in CONTROLLERS
        for label, config, folder in (
            ("tuned", search_config(c, PAPER_SCENARIOS, budgets.main, aggregate), c),
            (
                "tuned on paper-origin",
                search_config(c, ("paper-origin",), budgets.origin),
                f"{c}-paper-origin",
            ),
        )
    ]
    # the four searches in lockstep: one batched rollout per generation of all of them
    results = run_searches([r[2] for r in runs], [out / r[3] for r in runs], progress=progress)
    interrupted = [
        out / r[3] for r, res in zip(runs, results, strict=True) if res.status != "complete"
    ]
    if interrupted:
        job.status, job.interrupted = "interrupted", interrupted[0]
        return job
    for controller in CONTROLLERS:
        section = Section(controller, [("hand-tuned", gains_class(controller).paper().to_dict())])
        for (c, label, _, _), result in zip(runs, results, strict=True):
            if c == controller:
                section.gains.append((label, result.best_gains))
        _score(section, bounds)
        job.sections.append(section)
    job.wall_s = time.perf_counter() - t0
    write_text(out / "table.md", markdown(job))
    return job


def _score(section: Section, bounds: dict) -> None:
    """Every gain set of ``section`` on both paper scenarios, by one batched rollout each."""
    scoring = Objective(section.controller, PAPER_SCENARIOS, torque_limit=PAPER_TORQUE_LIMIT)
    cls = gains_class(section.controller)
    for label, gains in section.gains:
        ev = scoring.evaluate_gains(cls.from_dict(gains).to_array()[None, :])
        for name, m in ev.scenario_metrics(0, PAPER_SCENARIOS).items():
            section.rows.append((label, name, {**m, **ratios(m, bounds[name])}))
        section.mean_costs.append((label, float(ev.cost[0])))


def ratios(metrics: dict, doc: dict | None) -> dict:
    """The tracking settling time and the cost of ``metrics`` over a cached bound ``doc``; a
    ratio is None (shown as ``-``) where the value is missing or the bound is not a positive
    finite number."""
    if doc is None:
        return {}
    return {
        "track_ratio": _ratio(metrics.get("settling_time_tracking"), doc.get("minimum_time_band")),
        "cost_ratio": _ratio(metrics.get("cost"), doc.get("minimum_cost")),
    }


def _ratio(value: object, bound: object) -> float | None:
    """``value / bound``, None unless both are real numbers and the bound is finite and > 0: the
    cache reader refuses other bounds, but a table must not crash (ZeroDivisionError) after
    minutes of searches on one that slipped through."""
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (value, bound)):
        return None
    if not 0 < bound < float("inf"):  # False for NaN too
        return None
    return value / bound


def _bound_lines(bounds: dict) -> str:
    """One line per scenario: its cached bounds (``python -m tune bound``), or how to get them."""
    lines = []
    for name, doc in bounds.items():
        if doc is None:
            lines.append(f"{name}: " + bound_cache.UNAVAILABLE.format(scenario=name))
        else:
            lines.append(
                f"{name} bounds (results/bounds/, python -m tune bound): minimum time to the "
                f"band {doc['minimum_time_band']:.4g} s, onto the reference "
                f"{doc['minimum_time_exact']:.4g} s, minimum cost {doc['minimum_cost']:.4g} "
                f"over {doc['window']:g} s"
            )
    return "\n".join(lines)


def heading(job: MainJob) -> str:
    return (
        f"CMA-ES, seed {SEED}, per-wheel torque limit {PAPER_TORQUE_LIMIT} N m, dt = 1 ms; "
        f"'tuned': {job.budgets.main} evaluations on {' + '.join(PAPER_SCENARIOS)} "
        f"({'mean cost' if job.aggregate == 'mean' else AGGREGATE_LABELS[job.aggregate]}), "
        f"'tuned on paper-origin': {job.budgets.origin} evaluations on paper-origin. "
        f"Every gain set scored on both scenarios. Wall time {job.wall_s:.1f} s."
    )


def section_tables(section: Section, bounds: dict) -> tuple[str, str]:
    """The gains table and the metrics block (metrics table, mean costs, bounds) of a section."""
    costs = ", ".join(f"{label} {cost:.4g}" for label, cost in section.mean_costs)
    metrics = (
        metrics_table(section.rows, RATIO_COLUMNS)
        + f"\nmean cost over {' and '.join(PAPER_SCENARIOS)}: {costs}\n"
        + _bound_lines(bounds)
    )
    return gains_table(section.gains), metrics


def table_text(job: MainJob) -> str:
    """The plain-text table the command prints."""
    parts = [heading(job)]
    for section in job.sections:
        gains, metrics = section_tables(section, job.bounds)
        parts += ["", f"== {section.controller} ==", gains, "", metrics]
    return "\n".join(parts)


def markdown(job: MainJob) -> str:
    """``table.md``: the same tables in Markdown code blocks."""
    parts = ["# Tuned vs hand-tuned gains (`python -m tune`)", "", heading(job)]
    for section in job.sections:
        gains, metrics = section_tables(section, job.bounds)
        parts += ["", f"## {section.controller}", "", "```", gains, "", metrics, "```"]
    return "\n".join(parts) + "\n"
