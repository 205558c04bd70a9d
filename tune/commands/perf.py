"""``python -m tune perf``: throughput of the compiled kernel and the environments, or with
``--executors`` what distribution costs (:mod:`tune.studies.perf`), printed (targets in the
README)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..defaults import MAX_REPEATS, PERF_ROWS, PERF_SLOW_ROWS
from ..errors import InputError
from .args import int_in, names_option


def add_parser(sub) -> None:
    p = sub.add_parser("perf", help="measure kernel (and env) throughput")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--repeats",
        type=int_in("--repeats", 1, MAX_REPEATS),
        default=None,
        help="timed repeats, best kept (default 5; 2 with --table)",
    )
    p.add_argument(
        "--table",
        action="store_true",
        help="instead: issue 25's speed targets, each in a fresh interpreter (start-up, the main "
        "job warm and cold, the realistic step, the vector env under random actions; minutes)",
    )
    p.add_argument(
        "--rows",
        default=None,
        metavar="NAME,...",
        help=f"with --table: the rows to measure, of {', '.join(PERF_ROWS)} (default: all but "
        "robust_search, which takes minutes)",
    )
    p.add_argument(
        "--against",
        default=None,
        metavar="TREE",
        help="with --table: also measure a source tree (a checkout of another commit, with its "
        "src/wmr_gym and tune), interleaved, and print the ratios",
    )
    p.add_argument(
        "--executors",
        action="store_true",
        help="instead: the Dask and Ray executors' overhead and a 24-cell sweep against local "
        "(needs the dask and ray extras; several minutes per repeat)",
    )
    p.set_defaults(func=run)


def _table_options(args: argparse.Namespace) -> tuple[list[str], Path | None]:
    """The rows and the other tree of ``--table``; InputError for a bad one."""
    if not args.table:
        for option in ("rows", "against"):
            if getattr(args, option) is not None:
                raise InputError(f"--{option} goes with --table, which is not given")
        return [], None
    if args.executors:
        raise InputError("--table and --executors exclude each other; give one")
    names = [n for n in PERF_ROWS if n not in PERF_SLOW_ROWS]
    if args.rows is not None:
        names = names_option("--rows", args.rows, PERF_ROWS)
    against = None
    if args.against is not None:
        against = Path(args.against).resolve()
        if not (
            (against / "tune" / "__init__.py").is_file() and (against / "src" / "wmr_gym").is_dir()
        ):
            raise InputError(
                f"--against {args.against!r} is not a source tree of this project "
                "(no tune/__init__.py and src/wmr_gym there)"
            )
    return names, against


def run(args: argparse.Namespace) -> int:
    names, against = _table_options(args)
    if args.table:
        from ..studies.perf.table import format_row, measure_table

        def show(entry: dict) -> None:
            if not args.json:
                print(format_row(entry), flush=True)

        result = measure_table(names, against, args.repeats or 2, show)
        if args.json:
            print(json.dumps(result, allow_nan=False))
        else:
            before, after = result["load_average_before"][0], result["load_average_after"][0]
            print(f"load average {before:.2f} before, {after:.2f} after, {result['cpus']} cores")
        return 0
    if args.executors:
        from ..search.executors import check_executor_available
        from ..studies.perf.executors import format_lines, measure

        check_executor_available("dask")
        check_executor_available("ray")
        result = measure(args.repeats or 5)
        lines = format_lines(result)
    else:
        from ..studies.perf.envs import format_envs, measure_envs
        from ..studies.perf.kernel import format_kernel, measure_kernel

        result = measure_kernel(args.repeats or 5)
        result["envs"] = measure_envs(args.repeats or 5)
        lines = [*format_kernel(result), *format_envs(result["envs"])]
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        for line in lines:
            print(line)
    return 0
