"""``python -m tune bench-optimizers``: every optimiser at the same budget over several seeds
(:mod:`tune.studies.optimizers`), the median best cost reported against random search."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from wmr_gym.catalog import CONTROLLER_NAMES, PAPER_TORQUE_LIMIT, SCENARIO_NAMES

from ..defaults import MAX_SEEDS, OPTIMIZERS, PAPER_SCENARIOS
from ..errors import InputError, SettingError
from ..files.probe import probe_file
from ..files.writers import write_text
from .args import add_executor_option, add_torque_limit_option, int_in, names_option, option_of

if TYPE_CHECKING:
    from ..search.sweep_spec import Cell

DEFAULT_OUT = Path("results") / "optimizer_comparison.md"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench-optimizers",
        help="compare the optimisers at equal budget, median over seeds",
    )
    p.add_argument(
        "--controller",
        action="append",
        choices=CONTROLLER_NAMES,
        help="controller (repeatable; default: both)",
    )
    p.add_argument(
        "--optimizers",
        default="cmaes,ga,random",
        metavar="NAME,...",
        help=f"comma-separated, from {', '.join(OPTIMIZERS)} (default cmaes,ga,random)",
    )
    p.add_argument(
        "--seeds",
        type=int_in("--seeds", 1, MAX_SEEDS),
        default=5,
        help="seeds 0..N-1 per optimiser (default 5)",
    )
    p.add_argument(
        "--budget",
        type=int_in("--budget", 1),
        default=500,
        help="evaluations per run (default 500)",
    )
    p.add_argument(
        "--scenario",
        action="append",
        choices=SCENARIO_NAMES,
        metavar="NAME",
        help=f"scenario (repeatable; default: {' and '.join(PAPER_SCENARIOS)})",
    )
    add_torque_limit_option(p, PAPER_TORQUE_LIMIT)
    p.add_argument("--out", default=os.fspath(DEFAULT_OUT), help="Markdown report to write")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_executor_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..search.executors import check_executor_available, open_executor
    from ..search.settings import SearchConfig
    from ..studies.optimizers import compare, markdown

    controllers = list(dict.fromkeys(args.controller or CONTROLLER_NAMES))
    optimizers = names_option("--optimizers", args.optimizers, OPTIMIZERS)
    scenarios = tuple(dict.fromkeys(args.scenario or PAPER_SCENARIOS))
    for controller in controllers:
        for optimizer in optimizers:  # each search's settings, checked before any work
            try:
                SearchConfig(
                    controller,
                    optimizer,
                    scenarios,
                    torque_limit=args.torque_limit,
                    budget=args.budget,
                )
            except SettingError as exc:
                raise InputError(option_of(exc)) from None
    check_executor_available(args.executor)
    out = probe_file("--out", args.out)
    with open_executor(args.executor) as executor:
        results = compare(
            controllers,
            optimizers,
            args.seeds,
            args.budget,
            scenarios,
            args.torque_limit,
            executor,
            on_record=_print_cell,
        )
    settings = {
        "command": "python -m tune " + shlex.join(sys.argv[1:]),
        "budget": args.budget,
        "seeds": args.seeds,
        "scenarios": list(scenarios),
        "torque_limit": args.torque_limit,
    }
    text = markdown(results, settings)
    write_text(out, text)
    if args.json:
        print(json.dumps({"settings": settings, "results": results}, allow_nan=False))
    else:
        print(text, end="")
        print(f"written to {os.fspath(out)}")
    return 0


def _print_cell(cell: Cell, record: dict) -> None:
    p = cell.params
    print(
        f"{p['controller']} {p['optimizer']} seed {p['seed']}: best cost {record['best_cost']:.4g}",
        file=sys.stderr,
    )
