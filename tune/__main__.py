"""``python -m tune``: SIGTERM is handled like SIGINT, and Ctrl-C at any moment, the imports
included, ends with the one line ``interrupted`` and exit status 130, never a traceback.

Guarded by ``__name__``: a Dask LocalCluster starts its workers by spawning interpreters that
import the parent's main module, and they must not run the command line again."""

import os
import signal
import sys


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _quiet() -> None:
    """No signal interrupts the exit from here on (a late one finds the work done)."""
    signal.setitimer(signal.ITIMER_REAL, 0)  # a deferred interrupt (cli.raise_interrupt)
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGALRM):
        signal.signal(sig, signal.SIG_IGN)


if __name__ == "__main__":
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
    status, interrupted = 130, False
    try:
        from . import cli

        signal.signal(signal.SIGINT, cli.raise_interrupt)
        signal.signal(signal.SIGTERM, cli.sigterm_handler)
        status = cli.main()
    except KeyboardInterrupt:
        interrupted = True
    for _ in range(100):
        try:
            _quiet()
            break
        except KeyboardInterrupt:  # arrived before _quiet took effect: the status stands
            pass
    if interrupted:
        print("interrupted", file=sys.stderr)
        status = 130
    if status == 130:
        # Leave without the interpreter's finalisation: a KeyboardInterrupt that passed through the
        # interpreter's own run of code (numba's imports, say) makes it re-raise SIGINT at exit,
        # which would turn status 130 into death by signal. The outputs are already on disk whole.
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(130)
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        status = cli.stdout_closed()
    sys.exit(status)
