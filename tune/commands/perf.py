"""``python -m tune perf``: throughput of the compiled kernel and the environments, or with
``--executors`` what distribution costs (:mod:`tune.studies.perf`), printed (targets in the
README)."""

from __future__ import annotations

import argparse
import json

from ..defaults import MAX_REPEATS
from .args import int_in


def add_parser(sub) -> None:
    p = sub.add_parser("perf", help="measure kernel (and env) throughput")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--repeats",
        type=int_in("--repeats", 1, MAX_REPEATS),
        default=5,
        help="timed repeats, best kept (default 5)",
    )
    p.add_argument(
        "--executors",
        action="store_true",
        help="instead: the Dask and Ray executors' overhead and a 24-cell sweep against local "
        "(needs the dask and ray extras; several minutes per repeat)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.executors:
        from ..search.executors import check_executor_available
        from ..studies.perf.executors import format_lines, measure

        check_executor_available("dask")
        check_executor_available("ray")
        result = measure(args.repeats)
        lines = format_lines(result)
    else:
        from ..studies.perf.envs import format_envs, measure_envs
        from ..studies.perf.kernel import format_kernel, measure_kernel

        result = measure_kernel(args.repeats)
        result["envs"] = measure_envs(args.repeats)
        lines = [*format_kernel(result), *format_envs(result["envs"])]
    if args.json:
        print(json.dumps(result, allow_nan=False))
    else:
        for line in lines:
            print(line)
    return 0
