"""``python -m tune aggregate``: the front between the two paper scenarios' cost ratios, and where
each ``--aggregate`` lands on it (:mod:`tune.studies.aggregate`), into ``results/aggregate.md``,
``results/aggregate.json`` and ``results/figures/aggregate.png``."""

from __future__ import annotations

import argparse
import shlex
import time
from pathlib import Path

from ..defaults import Budgets
from ..errors import InputError
from ..files.lock import folder_lock
from ..files.probe import probe_folder
from ..files.writers import write_json, write_text
from ..interrupts import INTERRUPTED_STATUS
from .args import int_in

FIGURE = Path("figures") / "aggregate.png"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "aggregate",
        help="the trade-off between the paper scenarios' cost ratios (results/aggregate.md)",
    )
    p.add_argument("--out", default="results", help="output folder (default results)")
    p.add_argument(
        "--budget",
        type=int_in("--budget", 10, 100_000),
        default=None,
        help=f"evaluations per two-scenario search (default {Budgets().main}, the main job's; "
        "the paper-origin search gets three quarters of it)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.out == "":
        raise InputError("--out must not be empty")
    out = Path(args.out)
    budgets = Budgets() if args.budget is None else Budgets(args.budget, args.budget * 3 // 4)
    command = "python -m tune aggregate"
    command += "" if args.budget is None else f" --budget {args.budget}"
    command += "" if args.out == "results" else f" --out {shlex.quote(args.out)}"
    probe_folder("--out", out / FIGURE.parent, shown=str(out))
    from ..studies.aggregate import document, markdown, plot, run_study

    with folder_lock(out):
        t0 = time.perf_counter()
        fronts = run_study(budgets, progress=not args.no_progress)
        if fronts is None:
            return INTERRUPTED_STATUS
        wall = time.perf_counter() - t0
        write_json(out / "aggregate.json", document(fronts))
        plot(out / FIGURE, fronts)
        write_text(out / "aggregate.md", markdown(fronts, command, wall, budgets.main))
    print(
        f"wrote {out / 'aggregate.md'}, {out / 'aggregate.json'} and {out / FIGURE} in {wall:.0f} s"
    )
    return 0
