"""One BLAS kernel family on every x86-64 CPU, so that a search gives the same numbers on every
machine.

OpenBLAS (numpy's and SciPy's) chooses its kernels by the CPU when it loads, and the kernel
families round differently. pycma's eigendecomposition and matrix products go through it, so a
search's candidates drift apart between CPUs: after 600 evaluations of ``python -m tune tune
--controller backstepping`` k1 was 5.334172855011348 under the ``Prescott`` kernels and
5.334172855011639 under ``Haswell``, and after 2,000 the gains differ by 1 %. The kernel itself
uses no BLAS and is not affected.

:func:`pin_blas` sets ``OPENBLAS_CORETYPE=Prescott`` (SSE3, which every x86-64 CPU has) before
numpy loads. It runs when ``tune`` is imported, so ``python -m tune`` and the workers of a Dask or
Ray sweep (which inherit the environment) all use it. The search's matrices are a few gains
across, so the slower kernels cost nothing measurable there (``python -m tune perf``).
``WMR_GYM_NATIVE_BLAS=1`` keeps the CPU's own choice. Python code that imports numpy before
``tune`` gets the CPU's choice too: set ``OPENBLAS_CORETYPE=Prescott`` in the environment for
the committed numbers.

Not pinned: numpy's own SIMD loops. Its float64 ``exp``, through which a search maps its
coordinates to gains, has AVX-512 loops that round differently from the AVX2 ones of this
project's machines (a benchmark search rerun on such a CPU ended elsewhere, results/README.md),
and ``NPY_DISABLE_CPU_FEATURES`` refuses to start numpy with names it does not know, which vary
between numpy versions. Those CPUs, and other architectures (arm64, Apple's Accelerate), agree
to the tolerance results/README.md states.
"""

from __future__ import annotations

import contextlib
import os
import platform
import sys
from collections.abc import Iterator

CORETYPE = "Prescott"
NATIVE_VARIABLE = "WMR_GYM_NATIVE_BLAS"
X86_64 = ("x86_64", "amd64")
_UNSET = object()
_replaced: object = _UNSET  # OPENBLAS_CORETYPE's value before pin_blas set it (None: none)


def pin_blas() -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`CORETYPE` if numpy has not loaded yet, the machine is
    x86-64 and ``WMR_GYM_NATIVE_BLAS`` is not set; the core type set, or None."""
    if "numpy" in sys.modules or os.environ.get(NATIVE_VARIABLE, "") not in ("", "0"):
        return None
    if platform.machine().lower() not in X86_64:
        return None
    global _replaced
    if _replaced is _UNSET:
        _replaced = os.environ.get("OPENBLAS_CORETYPE")
    os.environ["OPENBLAS_CORETYPE"] = CORETYPE
    return CORETYPE


@contextlib.contextmanager
def native_blas_children() -> Iterator[None]:
    """Processes started in the block load OpenBLAS with the CPU's own kernels (the environment
    as it was before :func:`pin_blas`, and ``WMR_GYM_NATIVE_BLAS=1`` so that their own ``import
    tune`` keeps it); this process is not affected, its OpenBLAS being loaded already.

    For the optimal-control bounds: CasADi's bundled OpenBLAS reads the same variable, and under
    the Prescott kernels IPOPT's linear solver (MUMPS) stops in ``Error_In_Step_Computation``
    on paper-origin's minimum-cost problem, which the CPU's kernels solve (the committed bounds
    were solved so). IPOPT's result is not bit-reproducible between CPUs in any case; the bound
    caches record what they were solved with (docs/bounds.md).
    """
    saved = {name: os.environ.get(name) for name in ("OPENBLAS_CORETYPE", NATIVE_VARIABLE)}
    if _replaced is not _UNSET:
        if _replaced is None:
            os.environ.pop("OPENBLAS_CORETYPE", None)
        else:
            os.environ["OPENBLAS_CORETYPE"] = str(_replaced)
    os.environ[NATIVE_VARIABLE] = "1"
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
