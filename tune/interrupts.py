"""Signals and exit statuses: the one place where ``tune`` handles SIGINT and SIGTERM.

The contract of the command line (``python -m tune`` and the ``wmr-tune`` script alike, both
:func:`run`): SIGTERM is handled like SIGINT, and Ctrl-C at any moment, the imports included,
ends with the one line ``interrupted`` on stderr and exit status 130, never a traceback; a
reader that closes stdout ends the command quietly with status 141. Outputs are written
atomically, so an interrupt leaves each of them complete or absent.

The pieces that code under the command line uses:

- :func:`handlers`: SIGINT raises KeyboardInterrupt (deferred where Python would print and drop
  it, :func:`raise_interrupt`), SIGTERM does what SIGINT does;
- :class:`StopOnSigint`: a loop that stops after its current step on the first SIGINT;
- :func:`deferred`: a block (writing outputs) that finishes before a SIGINT takes effect;
- :func:`sigint_ignored`: child processes started inside it ignore the terminal's SIGINT;
- :func:`interrupted`: the ``interrupted`` line and status 130.

This module imports only the standard library, so that :func:`run` holds from the first moment.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from typing import NoReturn

INTERRUPTED_STATUS = 130  # 128 + SIGINT, the shell's convention
BROKEN_PIPE_STATUS = 141  # 128 + SIGPIPE
INTERRUPTED_LINE = "interrupted"
DEFER_S = 0.05  # s an interrupt waits where raising it would lose it
QUIET_TRIES = 100  # attempts at ignoring further signals on the way out


def drops_exceptions(frame) -> bool:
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
    (:func:`drops_exceptions`: numba compiling, say) and raised ``DEFER_S`` later, once other
    Python code runs again."""
    if drops_exceptions(frame):
        signal.signal(signal.SIGALRM, raise_interrupt)
        signal.setitimer(signal.ITIMER_REAL, DEFER_S)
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


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def handlers() -> Iterator[None]:
    """While active (in the main thread): SIGINT raises KeyboardInterrupt (:func:`raise_interrupt`)
    and SIGTERM does what SIGINT does."""
    if not _main_thread():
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


class StopOnSigint:
    """While active (in the main thread), the first SIGINT sets ``requested``, so that a loop
    stops after the step in progress; a second one raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.requested = False
        self._installed = False
        self._previous = None

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise_interrupt(signum, frame)
        self.requested = True

    def __enter__(self) -> StopOnSigint:
        if _main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
            self._installed = True
        return self

    def __exit__(self, *exc) -> None:
        if self._installed:
            previous = signal.SIG_DFL if self._previous is None else self._previous
            signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """SIGINT waits until the block is done (its outputs are written whole), then interrupts."""
    if not _main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the block starts processes, which inherit that: Ctrl-C at the
    terminal reaches the whole process group, and only this process should act on it (by
    closing what it started), not every child with a traceback of its own. (Blocking the signal
    instead would keep a Ctrl-C of the start-up for later, but Dask's workers unblock it.) A
    Ctrl-C during the block is therefore lost."""
    if not _main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.SIG_DFL)


def interrupted() -> int:
    """Print the one line ``interrupted`` on stderr; the exit status of an interrupted command."""
    print(INTERRUPTED_LINE, file=sys.stderr)
    return INTERRUPTED_STATUS


def stdout_closed() -> int:
    """The reader of stdout has gone (``python -m tune ... | head``): no message, the status of
    death by SIGPIPE, as a shell pipeline's other programs give; stdout is pointed at the null
    device so that the interpreter's final flush does not fail again."""
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return BROKEN_PIPE_STATUS


def _quiet() -> None:
    """No signal interrupts the exit from here on (a late one finds the work done)."""
    signal.setitimer(signal.ITIMER_REAL, 0)  # a deferred interrupt (raise_interrupt)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(sig, signal.SIG_IGN)


def run(main: Callable[[], int]) -> NoReturn:
    """Run the command line ``main`` (which imports what it needs) under the contract of the
    module docstring, and exit with its status."""
    signal.signal(signal.SIGINT, raise_interrupt)
    signal.signal(signal.SIGTERM, sigterm_handler)
    status, was_interrupted = INTERRUPTED_STATUS, False
    try:
        status = main()
    except KeyboardInterrupt:
        was_interrupted = True
    for _ in range(QUIET_TRIES):
        try:
            _quiet()
            break
        except KeyboardInterrupt:  # arrived before _quiet took effect: the status stands
            pass
    if was_interrupted:
        status = interrupted()
    if status == INTERRUPTED_STATUS:
        # Leave without the interpreter's finalisation: a KeyboardInterrupt that passed through the
        # interpreter's own run of code (numba's imports, say) makes it re-raise SIGINT at exit,
        # which would turn status 130 into death by signal. The outputs are already on disk whole.
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os._exit(INTERRUPTED_STATUS)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        status = stdout_closed()
    sys.exit(status)
