"""``python -m tune``: SIGTERM is handled like SIGINT, and Ctrl-C at any moment, the imports
included, ends with the one line ``interrupted`` and exit status 130, never a traceback."""

import signal
import sys


def _interrupt(signum, frame):
    raise KeyboardInterrupt


signal.signal(signal.SIGINT, _interrupt)
signal.signal(signal.SIGTERM, _interrupt)
try:
    from . import cli

    signal.signal(signal.SIGINT, cli.raise_interrupt)
    signal.signal(signal.SIGTERM, cli.sigterm_handler)
    status = cli.main()
except KeyboardInterrupt:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a further Ctrl-C cannot cut this line short
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("interrupted", file=sys.stderr)
    status = 130
sys.exit(status)
