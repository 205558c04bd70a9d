"""``python -m tune reproduce``: the paper's experiments re-run in this model
(:mod:`tune.studies.reproduce`), into ``results/paper_reproduction.md`` and its figures."""

from __future__ import annotations

import argparse
import os

from ..files.probe import probe_folder


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="re-run the paper's experiments and write the report")
    p.add_argument("--out", default="results", help="output folder (default: results)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..studies.reproduce import run_reproduction

    probe_folder("--out", os.path.join(probe_folder("--out", args.out), "figures"))
    path = run_reproduction(args.out)
    print(f"wrote {path}")
    return 0
