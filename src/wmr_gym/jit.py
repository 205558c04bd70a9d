"""The one numba configuration of the package: cached on disk, numpy's float semantics (a division
by zero gives inf or NaN, which the kernel reports as divergence, instead of a Python exception).

Where numba finds no place to keep its cache (a read-only install with no writable home or
``NUMBA_CACHE_DIR``), the functions compile on every run instead, with one warning.
"""

from __future__ import annotations

import types
import warnings
from collections.abc import Callable
from functools import partial
from typing import Any

from numba import njit, typeof

_warned = False


def cached(decorator: Callable, func: Callable, **options: Any) -> Callable:
    """``decorator(cache=True, **options)(func)``, or without the disk cache if numba has no
    locator for it (warning once per process)."""
    global _warned
    try:
        return decorator(cache=True, **options)(func)
    except RuntimeError as exc:
        if "no locator available" not in str(exc):
            raise
        if not _warned:
            warnings.warn(
                f"numba cannot cache compiled code here ({exc}); wmr_gym compiles its kernel on "
                "every run (set NUMBA_CACHE_DIR to a writable folder to keep it)",
                RuntimeWarning,
                stacklevel=2,
            )
            _warned = True
        return decorator(cache=False, **options)(func)


def jit(func: Callable | None = None, **options: Any):
    """``numba.njit`` with the package's settings; ``@jit`` or ``jit(**options)(func)``."""
    if func is None:
        return lambda f: cached(njit, f, error_model="numpy", **options)
    return cached(njit, func, error_model="numpy", **options)


def parallel_jit(func: Callable | None = None, **options: Any):
    """:func:`jit` with ``parallel=True`` (``prange`` loops run in threads)."""
    return jit(func, parallel=True, **options)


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
