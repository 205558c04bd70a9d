"""``python -m tune robustness``: robust vs nominal vs paper gains on held-out realistic variants
(:mod:`tune.studies.robustness`), into ``results/robustness.md`` and its figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..files.probe import probe_folder
from ..interrupts import INTERRUPTED_STATUS
from ..studies.robustness import run_robustness


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robustness",
        help="robust vs nominal vs paper gains on held-out realistic variants (results/robustness.md)",
    )
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.add_argument("--quick", action="store_true", help="tiny budgets: a smoke run")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    probe_folder("--out", out / "figures", shown=str(out))
    path = run_robustness(out, args.quick, progress=not args.no_progress)
    if path is None:
        return INTERRUPTED_STATUS
    print(f"wrote {path}")
    return 0
