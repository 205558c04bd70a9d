"""A function evaluated in a spawned child process that can be killed at any moment: for long
native computations (CasADi's IPOPT) that must run beside other work or stop at once.

Python runs a signal handler only between bytecodes, so inside one long C call (building a large
CasADi graph, a MUMPS factorisation) an interrupt waits until the call returns, tens of seconds
later. A child that ignores SIGINT (the terminal sends it to the whole process group) and a
parent that waits in short polls keep the parent's handler running within a fraction of a
second; the parent then kills the child, and on Linux the kernel kills the child's own
children with it. The child writes nothing: its result comes back through a pipe.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

POLL = 0.1  # s between the parent's checks for a signal while it waits
JOIN = 5.0  # s a child that has answered gets to exit by itself
PR_SET_PDEATHSIG = 1  # prctl(2)


def _die_with_parent(parent: int) -> None:
    """On Linux, have the kernel kill this process when its parent dies (a SIGKILL from
    :meth:`Background.kill` then also ends the children this one started)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _child(conn, parent: int, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with_parent(parent)
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # noqa: BLE001 - every failure is the parent's to report
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle: its text is enough
            conn.send(("error", RuntimeError("".join(traceback.format_exception_only(exc)))))
    finally:
        conn.close()


class Background:
    """``fn(*args, **kwargs)`` started in a child process (``fn``, its arguments and its result
    must pickle). :meth:`result` waits for it and raises the child's exception, if any;
    :meth:`kill` ends it. A KeyboardInterrupt while waiting kills the child before it
    propagates."""

    def __init__(self, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe(duplex=False)
        # not daemonic: a daemonic process may not start children, and the command line's
        # child starts the bounds' parallel 2N check; kill() and the kernel's parent-death
        # signal end it instead
        self._process = ctx.Process(target=_child, args=(child, os.getpid(), fn, args, kwargs))
        self._process.start()
        child.close()

    def result(self, timeout: float | None = None) -> Any:
        """The child's result; TimeoutError (the child killed) if it has none after ``timeout``
        seconds (None: wait as long as it takes)."""
        answered = False
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while not self._conn.poll(POLL):
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"no result within {timeout:g} s")
                if not self._process.is_alive() and not self._conn.poll(0):
                    raise RuntimeError(
                        f"the child process ended with exit code {self._process.exitcode}"
                    )
            status, value = self._conn.recv()
            answered = True
        except EOFError:
            raise RuntimeError(
                f"the child process ended without a result (exit code {self._process.exitcode})"
            ) from None
        finally:
            if answered:
                self._process.join(JOIN)  # it has sent its result and is on its way out
            self.kill()
        if status == "error":
            raise value
        return value

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._process.pid

    @property
    def exitcode(self) -> int | None:
        """The child's exit status once it has ended (negative: killed by that signal), else
        None."""
        return self._process.exitcode

    def kill(self) -> None:
        if self._process.is_alive():
            self._process.kill()
        self._process.join()
        self._conn.close()


def call(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` evaluated in a child process; see :class:`Background`."""
    return Background(fn, *args, **kwargs).result()
