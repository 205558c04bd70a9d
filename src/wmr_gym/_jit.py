"""The one numba configuration of the package: cached on disk, numpy's float semantics (a division
by zero gives inf or NaN, which the kernel reports as divergence, instead of a Python exception)."""

from __future__ import annotations

import types
from collections.abc import Callable
from functools import partial
from typing import Any

from numba import njit, typeof

jit = partial(njit, cache=True, error_model="numpy")
parallel_jit = partial(njit, cache=True, error_model="numpy", parallel=True)


def twin_builds(loop: Callable) -> tuple[Callable, Callable]:
    """``(threaded, serial)`` builds of one batch loop written with ``prange``.

    numba keys its disk cache on a function's qualified name and source line, not on the
    ``parallel`` flag, so two builds of one function would load each other's machine code. The
    serial build therefore compiles a twin function object (same code, same globals) whose
    qualified name ends in ``_serial``, which gives it a cache entry of its own.
    """
    twin = types.FunctionType(
        loop.__code__, loop.__globals__, f"{loop.__name__}_serial", loop.__defaults__
    )
    twin.__qualname__ = f"{loop.__qualname__}_serial"
    twin.__doc__ = loop.__doc__
    twin.__module__ = loop.__module__
    return parallel_jit(loop), jit(twin)


def bind(dispatcher: Callable, *args: Any) -> Callable[[], Any]:
    """A no-argument call of ``dispatcher(*args)`` through its compiled entry point.

    numba's dispatcher finds the compiled version for the argument types at every call, which for
    records of many arrays costs more than a short kernel step; binding resolves it once. The
    arguments are then fixed objects (arrays updated in place between calls). Falls back to the
    dispatcher if this numba version keeps its entry points elsewhere.
    """
    signature = tuple(typeof(a) for a in args)
    dispatcher.compile(signature)
    try:
        entry = dispatcher.overloads[signature].entry_point
    except (AttributeError, KeyError):
        return partial(dispatcher, *args)
    return partial(entry, *args)
