"""The one numba configuration of the package: cached on disk, numpy's float semantics (a division
by zero gives inf or NaN, which the kernel reports as divergence, instead of a Python exception)."""

from functools import partial

from numba import njit

jit = partial(njit, cache=True, error_model="numpy")
parallel_jit = partial(njit, cache=True, error_model="numpy", parallel=True)
