"""Command-line entry point: ``python -m tune [COMMAND] ...``.

Each command lives in its own module exposing ``add_parser(subparsers)`` (which sets
``func`` on its parser) and raises :class:`CliError` for bad input; ``main`` turns that (and an
``OSError`` from writing an output) into one line on stderr and exit status 2, and Ctrl-C
(``KeyboardInterrupt``; SIGTERM does the same, see :func:`interrupt_handlers`) into the one line
``interrupted`` and exit status 130.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import threading
from collections.abc import Iterator, Sequence

from .errors import CliError

INTERRUPTED_STATUS = 130  # 128 + SIGINT, the shell's convention
BROKEN_PIPE_STATUS = 141  # 128 + SIGPIPE

# A negative number as an option's value (``--dt -1e-3``, ``--seed -1``, ``--dt -inf``) rather than
# an option name, so that the value is reported as bad, not as a missing argument.
_NEGATIVE_NUMBER = re.compile(
    r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE
)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit status 2, as for every other bad input)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CliError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    from . import (
        bench_optimizers,
        bound,
        evaluate,
        perf,
        reproduce,
        rl,
        robustness,
        sweep_command,
        tune_command,
    )
    from .benchmark import command as benchmark

    parser = _Parser(
        prog="python -m tune",
        description="Evaluate, benchmark and tune the wmr_gym controllers. "
        "With no command, runs the main job (see README).",
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for module in (
        evaluate,
        perf,
        reproduce,
        tune_command,
        sweep_command,
        bench_optimizers,
        robustness,
        bound,
        benchmark,
        rl,
    ):
        module.add_parser(sub)
    return parser


def _drops_exceptions(frame) -> bool:
    """Whether ``frame`` runs inside code whose exceptions Python prints with a traceback and
    drops: numba's compiler (llvmlite's callbacks), a finaliser, or the weakref callback by which
    the import system frees a module's lock."""
    while frame is not None:
        code = frame.f_code
        if frame.f_globals.get("__name__", "").startswith(("numba.", "llvmlite.")):
            return True
        if code.co_name == "__del__":
            return True
        if code.co_name == "cb" and code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def raise_interrupt(signum, frame) -> None:
    """A SIGINT handler: KeyboardInterrupt, deferred while that would be printed and dropped
    (:func:`_drops_exceptions`: numba compiling, say) and raised 50 ms later, once other Python
    code runs again."""
    if _drops_exceptions(frame):
        signal.signal(signal.SIGALRM, raise_interrupt)
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        return
    raise KeyboardInterrupt


def sigterm_handler(signum, frame) -> None:
    """A SIGTERM handler: whatever handles SIGINT at that moment, so that a search stops,
    checkpoints and writes its best so far on either signal."""
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:
        raise_interrupt(signum, frame)


@contextlib.contextmanager
def interrupt_handlers() -> Iterator[None]:
    """While active (in the main thread): SIGINT raises KeyboardInterrupt (:func:`raise_interrupt`)
    and SIGTERM does what SIGINT does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, sigterm_handler), signal.getsignal(signal.SIGINT)
    if previous[1] is signal.default_int_handler:
        signal.signal(signal.SIGINT, raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        with interrupt_handlers():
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
    except BrokenPipeError:
        return stdout_closed()
    except OSError as exc:
        print(f"error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return INTERRUPTED_STATUS


def stdout_closed() -> int:
    """The reader of stdout has gone (``python -m tune ... | head``): no message, the status of
    death by SIGPIPE, as a shell pipeline's other programs give; stdout is pointed at the null
    device so that the interpreter's final flush does not fail again."""
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return BROKEN_PIPE_STATUS


def _os_error(exc: OSError) -> str:
    """One line for an OSError: the file it names and the reason."""
    reason = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return f"{exc.filename!r}: {reason}" if exc.filename is not None else reason
