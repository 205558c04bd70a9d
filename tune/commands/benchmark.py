"""``python -m tune benchmark [--quick] [--out DIR]``: regenerate, from seeds, ``DIR/benchmark.md``,
``DIR/benchmark.csv`` and ``DIR/figures/benchmark/*.png`` (:mod:`tune.studies.benchmark`; ``DIR``
is ``results``, or ``results/quick`` for ``--quick``, so that a smoke run never replaces the
committed benchmark)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from wmr_gym.catalog import AGGREGATES

from ..errors import InputError
from ..files.lock import folder_lock
from ..files.probe import probe_folder
from .args import add_executor_option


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
    p.add_argument(
        "--aggregate",
        default="mean",
        choices=AGGREGATES,
        help="how the optimiser rows' searches aggregate the two paper scenarios' costs "
        "(default mean; see tune --aggregate)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..search.executors import check_executor_available
    from ..studies.benchmark.run import FIGURES, run_benchmark

    if args.out == "":
        raise InputError("--out must not be empty")
    out = (
        Path(args.out)
        if args.out is not None
        else Path("results") / ("quick" if args.quick else "")
    )
    probe_folder("--out", out / FIGURES, shown=str(out))
    check_executor_available(args.executor)
    command = "python -m tune benchmark" + (" --quick" if args.quick else "")
    command += " --resume" if args.resume else ""
    command += "" if args.executor == "local" else f" --executor {shlex.quote(args.executor)}"
    if args.aggregate != "mean":
        command += f" --aggregate {args.aggregate}"
    if args.out is not None:
        command += f" --out {shlex.quote(args.out)}"
    with folder_lock(out):
        path, wall = run_benchmark(
            out,
            quick=args.quick,
            resume=args.resume,
            executor=args.executor,
            progress=not args.no_progress,
            command=command,
            aggregate=args.aggregate,
        )
    print(f"wrote {path}, {out / 'benchmark.csv'} and {out / FIGURES}/ in {wall:.0f} s")
    return 0
