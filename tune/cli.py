"""Command-line entry point: ``python -m tune [COMMAND] ...``.

Each command lives in its own module exposing ``add_parser(subparsers)`` (which sets
``func`` on its parser) and raises :class:`CliError` for bad input; ``main`` turns that into one
line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import CliError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2, as for every other bad input)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    from . import bench_optimizers, evaluate, perf, reproduce, robustness, tune_command

    parser = _Parser(
        prog="python -m tune",
        description="Evaluate, benchmark and tune the wmr_gym controllers. "
        "With no command, runs the main job (see README).",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for module in (evaluate, perf, reproduce, tune_command, bench_optimizers, robustness):
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if not argv:
            from .main_job import run_main_job

            return run_main_job()
        args = build_parser().parse_args(argv)
        if args.command is None:
            raise CliError("python -m tune: a command is required")
        return int(args.func(args) or 0)
    except CliError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
