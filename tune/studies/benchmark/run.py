"""The benchmark's run: every row's controller (:mod:`.rows`), scored on every column
(:mod:`.scoring`), into ``OUT/benchmark.md``, ``OUT/benchmark.csv`` (:mod:`.tables`) and
``OUT/figures/benchmark/*.png`` (:mod:`.figures`)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym.controllers import CONTROLLERS, gains_class

from ...files.writers import write_text
from ...search.executors import open_executor
from ...search.settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT
from ..robustness import mismatch_and_noise_sweeps
from . import figures, plan, rows, scoring, tables

FIGURES = Path("figures") / "benchmark"
SEARCHES = Path("benchmark")  # the searches' records, SEARCHES/cells/*.json (--resume)


def run_benchmark(
    out: Path,
    *,
    quick: bool = False,
    resume: bool = False,
    executor: str = "local",
    progress: bool = True,
    command: str = "python -m tune benchmark",
    aggregate: str = "mean",
) -> tuple[Path, float]:
    """Regenerate the benchmark into ``out`` (the quick sizes with ``quick``; with ``resume``
    the searches already recorded in ``out/benchmark/cells/`` are taken, not rerun); the
    searches run on ``executor`` (``--executor``'s text). ``command`` is what the report says
    generated it. ``aggregate`` is how the optimiser rows' searches aggregate the two paper
    scenarios' costs (:func:`wmr_gym.cost.aggregate_cost`). Returns the report's path and the wall time [s] of the searches and the
    scoring. (The command line probes and locks ``out``.)"""
    (out / FIGURES).mkdir(parents=True, exist_ok=True)
    sizes = plan.sizes(quick)
    t0 = time.perf_counter()
    with open_executor(executor) as engine:
        runner = rows.sweep_runner(engine, out / SEARCHES, resume=resume, progress=progress)
        table_rows = rows.paper_rows() + rows.search_rows(sizes, runner, aggregate)
        table_rows += rows.origin_rows(sizes, runner)
        table_rows += rows.knee_rows(sizes, engine, progress)
        robust, nominal = rows.robust_rows(sizes, runner)
        table_rows += robust
    return _report(out, sizes, table_rows, robust, nominal, t0, quick, resume, command)


def columns_of(row: rows.Row) -> tuple[plan.Column, ...]:
    return (*plan.LIMITED, *plan.UNLIMITED) if row.unlimited else plan.LIMITED


def median_seed(row: rows.Row, scores: dict) -> int:
    """The seed whose mean cost over the paper scenarios (0.3 N m) is the median one (the lower
    middle one for an even count)."""
    paper = [c for c in plan.LIMITED if c.scenario in PAPER_SCENARIOS]
    mean = np.mean([scores[c].per_seed_cost for c in paper], axis=0)
    return int(np.argsort(mean, kind="stable")[(len(mean) - 1) // 2])


def trajectories(row: rows.Row, seed: int) -> dict:
    """``{scenario: Trajectory}`` of one gains row's seed on the figure scenarios at 0.3 N m."""
    return {
        s: wmr_gym.simulate(s, row.controller, row.gains[seed], torque_limit=PAPER_TORQUE_LIMIT)
        for s in plan.TRAJECTORY_SCENARIOS
    }


def pareto_inputs(table_rows: Sequence[rows.Row], scores: dict) -> tuple[dict, dict]:
    """Every NSGA-II candidate's paper-origin metrics, and the other rows' designs as
    (label, settling time, energy) per controller."""
    origin = plan.LIMITED[0]
    candidates, designs = {}, {}
    for row in table_rows:
        if row.kind != "gains":
            continue
        if "archive" in row.extra:
            candidates[row.controller] = wmr_gym.rollout(
                origin.scenario,
                row.controller,
                row.extra["archive"]["gains"],
                torque_limit=origin.torque_limit,
            )
        s = scores[row.key][origin]
        settle, energy = s.metrics.get("settling_time_tracking"), s.metrics.get("energy")
        if settle is not None and energy is not None and not s.metrics["diverged"]:
            designs.setdefault(row.controller, []).append((row.label, settle, energy))
    return candidates, designs


def findings(table_rows: Sequence[rows.Row], scores: dict) -> list[str]:
    """A few sentences read off the scores (no figure in them is typed in by hand)."""
    origin = plan.LIMITED[0]
    notes = []
    for controller in CONTROLLERS:
        mine = [r for r in table_rows if r.controller == controller and r.key in scores]
        ranked = sorted(
            (scores[r.key][origin].cost, r.label) for r in mine if scores[r.key][origin].cost
        )
        if ranked:
            best = next(r for r in mine if r.label == ranked[0][1])
            ratio = scores[best.key][origin].cost_ratio
            against = "" if ratio is None else f", {ratio:.2f}x the bound (the goal: 1.5x)"
            notes.append(
                f"{controller}: the lowest paper-origin cost at 0.3 N m is {ranked[0][0]:.4g} "
                f"({ranked[0][1]}{against}); the paper's gains cost "
                f"{scores[f'{controller}-paper'][origin].cost:.4g}."
            )
    diverging = [
        f"{r.label} on {', '.join(c.label for c, s in scores[r.key].items() if s.metrics['diverged'])}"
        for r in table_rows
        if r.key in scores and any(s.metrics["diverged"] for s in scores[r.key].values())
    ]
    notes.append(
        "Rows that diverge somewhere: " + ("; ".join(diverging) if diverging else "none") + "."
    )
    return notes


def _report(
    out, sizes, table_rows, robust, nominal, t0, quick, resume, command
) -> tuple[Path, float]:
    scores = {
        row.key: scoring.score_gains_row(row, columns_of(row), sizes.held_out)
        for row in table_rows
        if row.kind == "gains"
    }
    policies, notes = rows.policy_rows()
    for row in policies:
        table_rows.append(row)
        scores[row.key] = scoring.score_policy_row(row, sizes.held_out)
    bound, bound_notes = rows.bound_row()
    notes += bound_notes
    if bound is not None:
        table_rows.append(bound)
        scores[bound.key] = scoring.score_bound_row(bound)
        for mine in scores.values():
            scoring.with_ratios(mine, scores[bound.key])
    runs = {}
    for row in table_rows:
        if row.kind == "gains":
            seed = median_seed(row, scores[row.key])
            runs[row.key] = trajectories(row, seed)
        elif row.kind == "policy":
            replayed = scoring.policy_trajectories(row)
            if replayed is not None:
                runs[row.key] = replayed
    sweeps = {
        c: figures_sweeps(c, nominal[c], next(r for r in robust if r.controller == c), sizes)
        for c in CONTROLLERS
    }
    wall = time.perf_counter() - t0
    fig_dir = out / FIGURES
    for scenario in plan.TRAJECTORY_SCENARIOS:
        shown = [(row, runs[row.key][scenario]) for row in table_rows if row.key in runs]
        figures.plot_paths(fig_dir / f"{scenario}_path.png", scenario, shown)
        for quantity in figures.QUANTITIES:
            figures.plot_series(fig_dir / f"{scenario}_{quantity}.png", scenario, quantity, shown)
    candidates, designs = pareto_inputs(table_rows, scores)
    origin = scores.get("bound", {}).get(plan.LIMITED[0])
    bound_time = None if origin is None else origin.metrics["settling_time_tracking"]
    figures.plot_pareto(fig_dir / "pareto.png", candidates, designs, bound_time)
    figures.plot_convergence(fig_dir / "convergence.png", table_rows)
    figures.plot_mismatch(fig_dir / "mismatch.png", sweeps, robust[0].extra["config"].limit_text())
    tables.write_benchmark_csv(out / "benchmark.csv", table_rows, scores)
    text = tables.markdown(
        table_rows,
        scores,
        sizes=sizes,
        wall=wall,
        quick=quick,
        command=command,
        notes=[*findings(table_rows, scores), *notes],
        resumed=resume,
    )
    path = out / "benchmark.md"
    write_text(path, text)
    return path, wall


def figures_sweeps(controller: str, nominal: dict, robust: rows.Row, sizes: plan.Sizes) -> dict:
    gains = {
        "robust": robust.gains[0],
        "nominal": nominal,
        "paper": gains_class(controller).paper().to_dict(),
    }
    return mismatch_and_noise_sweeps(controller, gains, sizes.sweep, robust.extra["config"])
