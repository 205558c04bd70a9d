"""``tune``: automatic gain search, studies and the ``python -m tune`` command line for the
controllers of :mod:`wmr_gym`.

The package has layers, and imports only point down them (``tests/test_architecture.py``):

- :mod:`tune.commands`: the command line, one thin module per command (parsing and printing);
- :mod:`tune.studies`: what the commands run beyond one search (the main job, the benchmark,
  robustness, the paper's reproduction, the optimiser comparison, the bound cache, perf);
- :mod:`tune.rl`: the learned baselines (stable-baselines3) and the error schedule;
- :mod:`tune.search`: the gain search (settings, objective, optimisers, loop, checkpoint,
  outputs, executors, sweeps, held-out statistics);
- :mod:`tune.report` and :mod:`tune.files`: tables and figures; output paths, locks and files;
- :mod:`tune.errors` and :mod:`tune.interrupts`: the error type of bad input; signals and exit
  statuses.

Importing ``tune`` pins numpy's BLAS kernels (:mod:`tune.blas`) and imports none of them (and none of their dependencies). Its one function,
``tune.run`` (:func:`tune.search.api.run`), tunes gains from Python, and is loaded on first use.
"""

from __future__ import annotations

from typing import Any

from .blas import pin_blas

pin_blas()  # before anything loads numpy: the same BLAS kernels, the same numbers (tune.blas)

__all__ = ["run"]


def __getattr__(name: str) -> Any:
    if name == "run":  # loaded on first use, so that ``import tune`` stays light
        from .search.api import run

        return run
    raise AttributeError(f"module 'tune' has no attribute {name!r}")
