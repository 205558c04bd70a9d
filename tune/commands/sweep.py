"""``python -m tune sweep SPEC.toml``: a grid of whole searches (:mod:`tune.search.sweep_spec`), each one
task on the executor, gathered into ``sweep.csv`` (one row per cell) and ``sweep.md`` (median and
spread over seeds).

The spec, the executor's extra and the output folder are checked before any work. The folder is
locked for the run (:mod:`tune.files.lock`); a fresh sweep into a folder holding cell records of an
earlier one is refused (continue it with ``--resume``). Ctrl-C stops the sweep with status 130,
keeping every cell finished so far; ``sweep.csv`` and ``sweep.md`` are written only once every
cell is done.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from ..defaults import MAX_CELLS
from ..errors import InputError
from ..files.lock import folder_lock
from ..files.probe import probe_folder
from ..files.writers import write_csv, write_text
from .args import add_executor_option


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid of searches (a TOML spec) on an executor",
        description="Run every cell of the grid in SPEC.toml (keys: controller, optimizer, seed, "
        "scenarios, scenario_set, variants, set_seed, risk, torque_limit, budget, popsize; each "
        f"a value or a list; at most {MAX_CELLS} cells) as one search each.",
    )
    p.add_argument("spec", metavar="SPEC.toml", help="the grid (see README, Sweeps)")
    add_executor_option(p)
    p.add_argument("--out", default=None, help="output folder (default results/sweep/SPEC)")
    p.add_argument("--resume", action="store_true", help="skip the cells already finished in --out")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..search.executors import check_executor_available, open_executor
    from ..search.sweep import CELLS, csv_rows, finished_cells, markdown, run_sweep
    from ..search.sweep_spec import load_spec

    cells = load_spec(args.spec)
    check_executor_available(args.executor)
    if args.out == "":
        raise InputError("--out must not be empty")
    out = Path(args.out) if args.out is not None else Path("results/sweep") / Path(args.spec).stem
    probe_folder("--out", out)
    # the lock first, then what the folder holds, then the cluster: a second run into the folder
    # is refused before it has seen the folder as free
    with folder_lock(out):
        if not args.resume and finished_cells(out):
            raise InputError(
                f"--out {os.fspath(out)!r} holds the {CELLS}/ of an earlier sweep; continue it "
                "with --resume or choose another folder"
            )
        with open_executor(args.executor) as executor:
            records = run_sweep(
                cells, executor, out, resume=args.resume, progress=not args.no_progress
            )
    command = "python -m tune " + shlex.join(sys.argv[1:])
    header, rows = csv_rows(cells, records)
    write_csv(out / "sweep.csv", header, rows)
    text = markdown(cells, records, command)
    write_text(out / "sweep.md", text)
    if args.json:
        doc = {"out": os.fspath(out), "columns": header, "rows": rows}
        print(json.dumps(doc, allow_nan=False))
    else:
        print(text, end="")
        print(f"written to {os.fspath(out)}")
    return 0
