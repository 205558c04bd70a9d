"""The command line, ``python -m tune [COMMAND] ...``: one thin module per command.

Each command module has ``add_parser(subparsers)`` (which sets ``func`` on its parser) and
``run(args)``: it parses, checks what only the command line knows (options that go together,
output paths, by probing them), calls the library (:mod:`tune.studies`, :mod:`tune.search`,
:mod:`tune.rl`) and prints. Bad input anywhere raises :class:`~tune.errors.InputError`;
:func:`main` turns it (and an ``OSError`` from writing an output) into one line on stderr and
exit status 2, and Ctrl-C (``KeyboardInterrupt``; SIGTERM does the same, see
:mod:`tune.interrupts`) into the one line ``interrupted`` and exit status 130.

Add a command: a module here with ``add_parser`` and ``run``, listed in :func:`build_parser`.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from .. import interrupts
from ..errors import InputError
from ..files import probe

# A negative number as an option's value (``--dt -1e-3``, ``--seed -1``, ``--dt -inf``) rather than
# an option name, so that the value is reported as bad, not as a missing argument.
_NEGATIVE_NUMBER = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2, as for every other bad input)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    from wmr_gym.catalog import AGGREGATES

    from . import (
        aggregate,
        bench_optimizers,
        benchmark,
        bound,
        evaluate,
        excite,
        identification,
        identify,
        mpc,
        perf,
        reproduce,
        rl,
        robustness,
        sweep,
        tune,
    )

    parser = Parser(
        prog="python -m tune",
        description="Evaluate, benchmark and tune the wmr_gym controllers. "
        "With no command, runs the main job (see README).",
    )
    parser.add_argument(
        "--aggregate",
        dest="main_aggregate",
        default=None,
        choices=AGGREGATES,
        help="with no command: how the main job's two-scenario searches aggregate (default "
        "mean; see tune --aggregate)",
    )
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    for command in (evaluate, perf, reproduce, tune, sweep, bench_optimizers, robustness, bound, mpc,
                    benchmark, aggregate, excite, identify, identification, rl):  # fmt: skip
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    probe.forget_created_folders()
    try:
        with interrupts.handlers():
            if not argv:
                from .main_job import run

                status = run()
            else:
                args = build_parser().parse_args(argv)
                if args.command is None:
                    if args.main_aggregate is None:
                        raise InputError("python -m tune: a command is required")
                    from .main_job import run

                    status = run(args.main_aggregate)
                elif args.main_aggregate is not None:
                    raise InputError(
                        f"python -m tune: --aggregate before {args.command!r} is the main job's; "
                        f"give it after the command"
                    )
                else:
                    status = int(args.func(args) or 0)
        # a command that stopped on an interrupt after writing what it had ends as every
        # interrupted command does: the one line, last
        return interrupts.interrupted() if status == interrupts.INTERRUPTED_STATUS else status
    except InputError as exc:
        probe.remove_created_folders()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        return interrupts.stdout_closed()
    except OSError as exc:
        probe.remove_created_folders()
        print(f"error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return interrupts.interrupted()


def _os_error(exc: OSError) -> str:
    """One line for an OSError: the file it names and the reason."""
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return f"{exc.filename!r}: {reason}" if exc.filename is not None else reason
