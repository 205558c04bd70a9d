"""``python -m tune robustness``: robust vs nominal vs paper gains on held-out realistic variants
(:mod:`tune.studies.robustness`), into ``results/robustness.md`` and its figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ..files.probe import probe_folder
from ..interrupts import INTERRUPTED_STATUS
from . import task


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robustness",
        help="robust vs nominal vs paper gains on held-out realistic variants (results/robustness.md)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default: results, or results/robots/NAME for --robot NAME.toml)",
    )
    task.add_robot_option(p)
    p.add_argument("--quick", action="store_true", help="tiny budgets: a smoke run")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    robot = task.robot_of(args)
    if robot is not None and robot.has_realism:
        raise InputError(
            f"--robot {args.robot!r} has a [realism] table; the study's sets draw their own "
            "imperfections, so give a robot file without one"
        )
    if args.out is not None:
        out = Path(args.out)
    else:
        out = Path("results") if robot is None else Path("results", "robots", Path(args.robot).stem)
    probe_folder("--out", out / "figures", shown=str(out))
    from ..studies.robustness import run_robustness

    path = run_robustness(out, args.quick, progress=not args.no_progress, robot=robot)
    if path is None:
        return INTERRUPTED_STATUS
    print(f"wrote {path}")
    return 0
