"""``benchmark.csv`` (one line per row, scenario and torque limit) and ``benchmark.md``."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from wmr_gym.kernel import METRIC_NAMES

from ...files.writers import write_csv
from ...report.tables import markdown_table
from . import plan
from .rows import Row
from .scoring import Score

CSV_COLUMNS = (
    "row",
    "controller",
    "scenario",
    "torque_limit",
    *METRIC_NAMES,
    "cost",
    "settling_ratio_to_bound",
    "cost_ratio_to_bound",
    "budget",
    "wall_s",
)

# The per-column table's metrics: (metric, header).
TABLE_METRICS = (
    ("settling_time_velocity", "settle vel [s]"),
    ("settling_time_tracking", "settle track [s]"),
    ("peak_torque", "peak tau [N m]"),
    ("itae_position", "ITAE pos [m s^2]"),
    ("energy", "energy [N^2 m^2 s]"),
    ("final_position_error", "final err [m]"),
)

Scores = Mapping[str, Mapping[plan.Column, Score]]  # row key -> column -> score


def _number(value: float | None) -> str:
    return "" if value is None else repr(float(value))


def csv_rows(rows: Sequence[Row], scores: Scores) -> list[list[str]]:
    out = []
    for row in rows:
        for column, score in scores[row.key].items():
            out.append(
                [
                    row.key,
                    row.controller,
                    column.scenario,
                    "" if column.torque_limit is None else repr(column.torque_limit),
                    *(_number(score.metrics.get(m)) for m in METRIC_NAMES),
                    _number(score.cost),
                    _number(score.settling_ratio),
                    _number(score.cost_ratio),
                    "" if row.budget is None else str(row.budget),
                    _number(row.wall_s),
                ]
            )
    return out


def write_benchmark_csv(path: str | os.PathLike, rows: Sequence[Row], scores: Scores) -> None:
    write_csv(path, CSV_COLUMNS, csv_rows(rows, scores))


def _fmt(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}g}"


def _cost(score: Score | None) -> str:
    if score is None or score.cost is None:
        return "-"
    text = _fmt(score.cost)
    if score.cost_spread is not None:
        text += f" [{_fmt(score.cost_spread[0])}, {_fmt(score.cost_spread[1])}]"
    return text


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.3g}x"


def _diverged(score: Score | None) -> str:
    if score is None:
        return "-"
    d = score.metrics.get("diverged")
    return "-" if d is None else ("no" if d == 0 else f"{100 * d:.0f} %")


def headline(rows: Sequence[Row], scores: Scores) -> str:
    """The rows on the 0.3 N m columns: the cost of each (its ratio to the bound), the
    paper-origin settling time, divergences, budget and wall time."""
    limited = [c for c in plan.LIMITED if c.held_out_statistic in (None, "p95")]
    header = [
        "row",
        "paper-origin settle track [s]",
        *(f"{c.scenario} cost" for c in limited),
        "diverged anywhere",
        "budget",
        "wall [s]",
    ]
    body = []
    for row in rows:
        mine = scores[row.key]
        origin = mine.get(plan.LIMITED[0])
        settle = "-"
        if origin is not None:
            settle = _fmt(origin.metrics.get("settling_time_tracking"))
            if origin.settling_ratio is not None:
                settle += f" ({_ratio(origin.settling_ratio)})"
        costs = []
        for c in limited:
            s = mine.get(c)
            text = _cost(s)
            if s is not None and s.cost_ratio is not None:
                text += f" ({_ratio(s.cost_ratio)})"
            costs.append(text)
        diverged = [c.label for c, s in mine.items() if s.metrics.get("diverged")]
        body.append(
            [
                row.label,
                settle,
                *costs,
                ", ".join(diverged) if diverged else "no",
                "-" if row.budget is None else str(row.budget),
                _fmt(row.wall_s),
            ]
        )
    return markdown_table(header, body)


def column_table(column: plan.Column, rows: Sequence[Row], scores: Scores) -> str:
    header = [
        "row",
        *(h for _, h in TABLE_METRICS),
        "diverged",
        "cost [min, max over seeds]",
        "settle / bound",
        "cost / bound",
    ]
    body = []
    for row in rows:
        s = scores[row.key].get(column)
        if s is None:
            continue
        body.append(
            [
                row.label,
                *(_fmt(s.metrics.get(m)) for m, _ in TABLE_METRICS),
                _diverged(s),
                _cost(s),
                _ratio(s.settling_ratio),
                _ratio(s.cost_ratio),
            ]
        )
    return markdown_table(header, body)


def markdown(
    rows: Sequence[Row],
    scores: Scores,
    *,
    sizes: plan.Sizes,
    wall: float,
    quick: bool,
    command: str,
    notes: Sequence[str],
    resumed: bool = False,
) -> str:
    columns = [*plan.LIMITED, *plan.UNLIMITED]
    parts = [
        "# Benchmark: tuned vs hand-tuned vs learned control vs the optimal bound",
        "",
        f"Generated by `{command}` in {wall:.0f} s on this project's 2-core machine"
        + (" (the quick version: tiny budgets, a smoke run, not results)." if quick else ".")
        + (
            " With `--resume` the searches already finished in `benchmark/cells/` were taken,"
            " not rerun, so this wall time leaves them out; each row's wall column is its own"
            " search's time."
            if resumed
            else ""
        ),
        f"Searches: {sizes.seeds} seeds per optimiser at {sizes.budget} evaluations each (each "
        "evaluation one candidate on paper-origin and paper-offset at 0.3 N m, from the paper's "
        f"gains); NSGA-II {sizes.nsga2_budget} evaluations; robust tuning as "
        "`python -m tune robustness`; held-out columns over "
        f"{sizes.held_out} variants of the realistic set's held-out split. Costs are the tuner's "
        "(ITAE_position + 0.2 ITAE_heading + 0.1 energy over 20 s; 10 s for the held-out "
        "variants), with the median over seeds and [min, max] where a row has several; "
        "'x' figures are ratios to the optimal open-loop bound of the same scenario and limit "
        "(1.00x is the physical limit). `benchmark.csv` holds every figure.",
        "",
        "## Headline (0.3 N m per wheel)",
        "",
        headline(rows, scores),
    ]
    if notes:
        parts += ["", "## Findings", "", *(f"- {n}" for n in notes)]
    for column in columns:
        parts += ["", f"## {column.label}", "", column_table(column, rows, scores)]
    return "\n".join(parts) + "\n"
