"""``python -m tune benchmark [--quick] [--out DIR]``: regenerate, from seeds, ``DIR/benchmark.md``,
``DIR/benchmark.csv`` and ``DIR/figures/benchmark/*.png`` (``DIR`` is ``results``, or
``results/quick`` for ``--quick``, so that a smoke run never replaces the committed benchmark)."""

from __future__ import annotations

import argparse
import shlex
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym.atomic import write_atomic_text
from wmr_gym.controllers import gains_class

from ..errors import CliError
from ..executors import add_executor_option, check_executor_available, open_executor
from ..lock import folder_lock
from ..paths import probe_folder
from ..settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT
from . import figures, plan, rows, scoring, tables

FIGURES = Path("figures") / "benchmark"
SEARCHES = Path("benchmark")  # the searches' records, SEARCHES/cells/*.json (--resume)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "benchmark",
        help="tuned vs hand-tuned vs learned control vs the bound (results/benchmark.md)",
    )
    p.add_argument(
        "--quick", action="store_true", help="tiny budgets, under 2 minutes: a smoke run"
    )
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default: results, or results/quick with --quick)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="take the searches already finished in OUT/benchmark/cells/ instead of rerunning them",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_option(p)
    p.set_defaults(func=run)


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
    for controller in plan.CONTROLLERS:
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


def run(args: argparse.Namespace) -> int:
    if args.out == "":
        raise CliError("--out must not be empty")
    out = (
        Path(args.out)
        if args.out is not None
        else Path("results") / ("quick" if args.quick else "")
    )
    probe_folder("--out", out / FIGURES, shown=str(out))
    check_executor_available(args.executor)
    sizes = plan.sizes(args.quick)
    progress = not args.no_progress
    t0 = time.perf_counter()
    with folder_lock(out):
        with open_executor(args.executor) as executor:
            runner = rows.sweep_runner(
                executor, out / SEARCHES, resume=args.resume, progress=progress
            )
            table_rows = rows.paper_rows() + rows.search_rows(sizes, runner)
            table_rows += rows.origin_rows(sizes, runner)
            table_rows += rows.knee_rows(sizes, executor, progress)
            robust, nominal = rows.robust_rows(sizes, runner)
            table_rows += robust
        return _report(args, out, sizes, table_rows, robust, nominal, t0)


def _report(args, out, sizes, table_rows, robust, nominal, t0) -> int:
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
        for c in plan.CONTROLLERS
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
    figures.plot_mismatch(fig_dir / "mismatch.png", sweeps)
    tables.write_benchmark_csv(out / "benchmark.csv", table_rows, scores)
    command = "python -m tune benchmark" + (" --quick" if args.quick else "")
    command += " --resume" if args.resume else ""
    command += "" if args.executor == "local" else f" --executor {shlex.quote(args.executor)}"
    if args.out is not None:
        command += f" --out {shlex.quote(args.out)}"
    text = tables.markdown(
        table_rows,
        scores,
        sizes=sizes,
        wall=wall,
        quick=args.quick,
        command=command,
        notes=[*findings(table_rows, scores), *notes],
        resumed=args.resume,
    )
    write_atomic_text(out / "benchmark.md", lambda f: f.write(text))
    print(f"wrote {out / 'benchmark.md'}, {out / 'benchmark.csv'} and {fig_dir}/ in {wall:.0f} s")
    return 0


def figures_sweeps(controller: str, nominal: dict, robust: rows.Row, sizes: plan.Sizes) -> dict:
    from ..robustness import mismatch_and_noise_sweeps

    gains = {
        "robust": robust.gains[0],
        "nominal": nominal,
        "paper": gains_class(controller).paper().to_dict(),
    }
    return mismatch_and_noise_sweeps(controller, gains, sizes.sweep)
