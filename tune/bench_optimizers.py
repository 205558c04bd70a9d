"""``python -m tune bench-optimizers``: every optimiser at the same budget over several seeds, the
median best cost reported against random search (the floor every optimiser must beat).

The benchmark is a sweep (:mod:`tune.sweep`) of controllers x optimisers x seeds, so it runs on any
executor; an interrupted search stops the whole benchmark, which then writes no table."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym.atomic import write_atomic_bytes
from wmr_gym.controllers import CONTROLLERS, gains_class

from . import report
from .args import add_torque_limit_option
from .errors import CliError
from .executors import Executor, add_executor_option, check_executor_available, open_executor
from .optimizers import OPTIMIZERS, default_popsize
from .paths import probe_file
from .settings import MAX_BUDGET, PAPER_SCENARIOS, PAPER_TORQUE_LIMIT
from .sweep import run_sweep
from .sweep_spec import Cell, expand

DEFAULT_OUT = Path("results") / "optimizer_comparison.md"
MAX_SEEDS = 100  # runs per optimiser and controller


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench-optimizers",
        help="compare the optimisers at equal budget, median over seeds",
    )
    p.add_argument(
        "--controller",
        action="append",
        choices=sorted(CONTROLLERS),
        help="controller (repeatable; default: both)",
    )
    p.add_argument(
        "--optimizers",
        default="cmaes,ga,random",
        metavar="NAME,...",
        help=f"comma-separated, from {', '.join(OPTIMIZERS)} (default cmaes,ga,random)",
    )
    p.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per optimiser (default 5)")
    p.add_argument("--budget", type=int, default=500, help="evaluations per run (default 500)")
    p.add_argument(
        "--scenario",
        action="append",
        choices=list(wmr_gym.SCENARIOS),
        metavar="NAME",
        help=f"scenario (repeatable; default: {' and '.join(PAPER_SCENARIOS)})",
    )
    add_torque_limit_option(p, PAPER_TORQUE_LIMIT)
    p.add_argument("--out", default=os.fspath(DEFAULT_OUT), help="Markdown report to write")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_executor_option(p)
    p.set_defaults(func=run)


def bench_spec(
    controllers: list[str],
    optimizers: list[str],
    seeds: int,
    budget: int,
    scenarios: tuple[str, ...],
    torque_limit: float | None,
) -> dict:
    """The benchmark as a sweep spec (:mod:`tune.sweep_spec`): controllers x optimizers x seeds
    0..seeds-1, each optimiser at its default population size, from the paper's gains."""
    return {
        "controller": list(controllers),
        "optimizer": list(optimizers),
        "seed": list(range(seeds)),
        "scenarios": "+".join(scenarios),
        "torque_limit": "none" if torque_limit is None else torque_limit,
        "budget": budget,
    }


def compare(
    controllers: list[str],
    optimizers: list[str],
    seeds: int,
    budget: int,
    scenarios: tuple[str, ...],
    torque_limit: float | None,
    executor: Executor | None = None,
) -> dict:
    """``{controller: {optimizer: {"costs": [per seed], "median": ..., "seconds": ...}}}``, plus
    ``{controller: {"hand-tuned": {"cost": ...}}}``: the paper's gains under the same settings.
    ``seconds`` adds up the searches' wall times on their workers."""

    def report_cell(cell: Cell, record: dict) -> None:
        p = cell.params
        print(
            f"{p['controller']} {p['optimizer']} seed {p['seed']}: "
            f"best cost {record['best_cost']:.4g}",
            file=sys.stderr,
        )

    cells = expand(bench_spec(controllers, optimizers, seeds, budget, scenarios, torque_limit))
    records = run_sweep(cells, executor, None, progress=False, on_record=report_cell)
    out: dict = {}
    for cell, record in zip(cells, records, strict=True):
        by_opt = out.setdefault(cell.params["controller"], {})
        entry = by_opt.setdefault(cell.params["optimizer"], {"costs": [], "seconds": 0.0})
        entry["costs"].append(record["best_cost"])
        entry["seconds"] += record["seconds"]
        entry["median"] = float(np.median(entry["costs"]))
    for cell, record in zip(cells, records, strict=True):
        out[cell.params["controller"]]["hand-tuned"] = {"cost": record["hand_tuned_cost"]}
    return out


def markdown(results: dict, settings: dict) -> str:
    lines = [
        "# Optimiser comparison at equal budget",
        "",
        f"Command: `{settings['command']}`",
        "",
        f"Budget {settings['budget']} evaluations per run, seeds 0..{settings['seeds'] - 1}, "
        f"scenarios {', '.join(settings['scenarios'])}, torque limit "
        f"{settings['torque_limit']} N m. Cost: the mean over scenarios of the shared tuning cost "
        "(wmr_gym.cost); lower is better. `vs random` is the median best cost divided by random "
        "search's.",
        "",
    ]
    rows = []
    for controller, by_opt in results.items():
        floor = by_opt.get("random", {}).get("median")
        for name, r in by_opt.items():
            if name == "hand-tuned":
                rows.append([controller, "hand-tuned (paper)", f"{r['cost']:.4g}", "", "", "", ""])
                continue
            ratio = f"{r['median'] / floor:.3g}" if floor else "-"
            rows.append(
                [
                    controller,
                    name,
                    f"{r['median']:.4g}",
                    f"{min(r['costs']):.4g}",
                    f"{max(r['costs']):.4g}",
                    ratio,
                    f"{r['seconds']:.1f}",
                ]
            )
    lines.append(
        report.markdown_table(
            ["controller", "optimizer", "median best cost", "min", "max", "vs random", "time [s]"],
            rows,
        )
    )
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    controllers = list(dict.fromkeys(args.controller or sorted(CONTROLLERS)))
    optimizers = list(dict.fromkeys(n.strip() for n in args.optimizers.split(",") if n.strip()))
    unknown = [n for n in optimizers if n not in OPTIMIZERS]
    if unknown or not optimizers:
        raise CliError(
            f"--optimizers: unknown {', '.join(unknown) or '(none given)'}; "
            f"allowed: {', '.join(OPTIMIZERS)}"
        )
    if not 1 <= args.seeds <= MAX_SEEDS:
        raise CliError(f"--seeds must be in 1..{MAX_SEEDS}, got {args.seeds}")
    if args.budget > MAX_BUDGET:
        raise CliError(f"--budget must be <= {MAX_BUDGET} evaluations, got {args.budget}")
    for controller in controllers:
        n = len(gains_class(controller).names())
        for name in optimizers:
            if args.budget < default_popsize(name, n):
                raise CliError(
                    f"--budget {args.budget} is below one generation of {name} "
                    f"({default_popsize(name, n)} evaluations)"
                )
    check_executor_available(args.executor)
    out = probe_file("--out", args.out)
    scenarios = tuple(dict.fromkeys(args.scenario or PAPER_SCENARIOS))
    with open_executor(args.executor) as executor:
        results = compare(
            controllers, optimizers, args.seeds, args.budget, scenarios, args.torque_limit, executor
        )
    settings = {
        "command": "python -m tune " + shlex.join(sys.argv[1:]),
        "budget": args.budget,
        "seeds": args.seeds,
        "scenarios": list(scenarios),
        "torque_limit": args.torque_limit,
    }
    text = markdown(results, settings)
    write_atomic_bytes(out, text.encode())
    if args.json:
        print(json.dumps({"settings": settings, "results": results}, allow_nan=False))
    else:
        print(text, end="")
        print(f"written to {os.fspath(out)}")
    return 0
