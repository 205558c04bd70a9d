"""``python -m tune identification``: the loop from a log to tuned gains, measured
(:mod:`tune.studies.identification`), into ``results/identification.md``,
``results/identification.json`` and ``results/figures/identification.png``."""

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

FIGURE = Path("figures") / "identification.png"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "identification",
        help="excite, log, identify and tune a robot, measured (results/identification.md)",
    )
    p.add_argument("--out", default="results", help="output folder (default results)")
    p.add_argument(
        "--budget",
        type=int_in("--budget", 10, 100_000),
        default=None,
        help=f"evaluations per search (default {Budgets().main}, the main job's)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies.identification import document, markdown, plot, run_study

    if args.out == "":
        raise InputError("--out must not be empty")
    out = Path(args.out)
    budget = args.budget or Budgets().main
    command = "python -m tune identification"
    command += "" if args.budget is None else f" --budget {args.budget}"
    command += "" if args.out == "results" else f" --out {shlex.quote(args.out)}"
    probe_folder("--out", out / FIGURE.parent, shown=str(out))
    with folder_lock(out):
        t0 = time.perf_counter()
        study = run_study(budget, progress=not args.no_progress)
        if study is None:
            return INTERRUPTED_STATUS
        wall = time.perf_counter() - t0
        write_json(out / "identification.json", document(study, command, wall, budget))
        plot(out / FIGURE, study)
        write_text(out / "identification.md", markdown(study, command, wall, budget))
    print(
        f"wrote {out / 'identification.md'}, {out / 'identification.json'} and {out / FIGURE} "
        f"in {wall:.0f} s"
    )
    return 0
