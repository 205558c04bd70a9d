"""One ask/tell interface over CMA-ES (pycma), pymoo's GA and NSGA-II, and random search.

Every optimiser searches the box [-1, 1]^k of normalised log-gain coordinates (see
:mod:`tune.search.objective`), asks for one generation of candidates at a time and is told their costs.
All randomness comes from one ``np.random.Generator`` per optimiser, seeded from ``seed`` and held
inside the optimiser object, so that the optimiser's state after any number of generations is a
function of its settings and of what it was told: it keeps that log (``told``), and
:meth:`Optimizer.replay` rebuilds the state, bit for bit, from it. That is how a checkpoint
stores pycma's and pymoo's states without pickling them.

As in pycma's ask/tell protocol, ``tell`` takes the candidates with their costs and updates the
optimiser from those candidates (they may differ from what ``ask`` returned), ``result`` is the
best candidate told so far with the number of evaluations, and ``stop()`` is True once the
optimiser itself says it is done.

- ``cmaes``: ``cma.CMAEvolutionStrategy`` with ``bounds=[-1, 1]`` (pycma's BoundTransform), mean
  started at the normalised start gains, sigma0 = 0.5 (a quarter of the box width). pycma's own
  ``seed`` option seeds numpy's global RNG; instead its ``randn`` option draws from this optimiser's
  Generator, which is the same seeding made explicit. pycma's tolerance criteria (tolx, tolfun,
  tolfunhist, tolflatfitness, tolstagnation, maxiter) are switched off, so that a search runs to
  its budget; ``stop()`` passes on the criteria left on, which flag a search that has broken
  down: tolxstagnation (the mean has stopped moving), noeffectaxis and noeffectcoord (steps too
  small to change the mean), tolconditioncov (a covariance too ill-conditioned to sample),
  tolfacupx and tolupsigma (the step size blowing up).
- ``ga``: pymoo's ``GA`` (tournament selection, SBX crossover, polynomial mutation, duplicates
  eliminated), seeded through ``algorithm.setup(problem, seed=seed)``; its first population is the
  start point plus uniform samples. Its termination is set beyond reach, so ``stop()`` stays
  False.
- ``nsga2``: pymoo's ``NSGA2`` on two objectives, the tracking part (w_p ITAE_position +
  w_h ITAE_heading) and the energy part (w_e energy) of the cost, each the mean over scenarios.
  Their sum is the scalar cost (below the cap), so the front is the trade-off inside the one tuning
  cost. Settling time and peak torque were the alternative: under a torque limit nearly every
  candidate's peak torque sits at the limit and settling times plateau at the horizon, which leaves
  NSGA-II no ordering to work with. First population as for ``ga``.
- ``random``: candidates drawn uniformly from the box, ignoring the start point: the floor every
  optimiser must beat. It never stops by itself.
"""

from __future__ import annotations

import math

import numpy as np

from ..defaults import OPTIMIZERS
from .optimizer_base import Optimizer

SIGMA0 = 0.5  # CMA-ES initial step size in normalised coordinates: a quarter of the box [-1, 1]


def default_popsize(optimizer: str, n_free: int) -> int:
    """Candidates per generation: pycma's 4 + 3 ln(n) rounded up to an even number of at least 10
    for CMA-ES (the batched rollout is cheaper per candidate for larger batches), 20 for the
    others."""
    if optimizer == "cmaes":
        n = max(10, 4 + int(3 * math.log(n_free)))
        return n + n % 2
    return 20


def min_popsize(optimizer: str) -> int:
    """The smallest population each optimiser works with."""
    return {"cmaes": 2, "ga": 2, "nsga2": 4, "random": 1}[optimizer]


class _Randn:
    """pycma's ``randn(*shape)`` drawing from an explicit Generator (picklable)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


class CMAES(Optimizer):
    """pycma's CMA-ES in the box [-1, 1]^k, started at ``x0`` with step size ``sigma0``."""

    name = "cmaes"

    def __init__(self, x0: np.ndarray, popsize: int, seed: int, sigma0: float = SIGMA0) -> None:
        super().__init__(len(x0), popsize, seed)
        if len(x0) < 2:
            raise ValueError("cmaes needs at least 2 free gains")
        options = {
            "bounds": [-1.0, 1.0],
            "popsize": popsize,
            "randn": _Randn(np.random.default_rng(seed)),
            "seed": math.nan,
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "tolx": 0,
            "tolfun": 0,
            "tolfunhist": 0,
            "tolflatfitness": math.inf,
            "tolstagnation": math.inf,
            "maxiter": math.inf,
        }
        import cma  # with scipy.stats and matplotlib, 1.4 s: loaded when a search starts

        self.es = cma.CMAEvolutionStrategy(np.asarray(x0, dtype=float), sigma0, options)

    def ask(self) -> np.ndarray:
        return np.clip(np.array(self.es.ask()), -1.0, 1.0)

    def _tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None) -> None:
        # pycma finds the genotype of an asked candidate by its value and maps any other back
        # through its bound transform, so the candidates told are the ones it learns from.
        self.es.tell(list(x), [float(c) for c in cost])

    def stop(self) -> bool:
        return bool(self.es.stop())


class RandomSearch(Optimizer):
    """Uniform samples in [-1, 1]^k from ``np.random.default_rng(seed)``."""

    name = "random"

    def __init__(self, n_free: int, popsize: int, seed: int) -> None:
        super().__init__(n_free, popsize, seed)
        self.rng = np.random.default_rng(seed)

    def ask(self) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, (self.popsize, self.n_free))

    def _tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None) -> None:
        """Nothing to learn: only ``result`` records what is told."""


def make_optimizer(name: str, x0: np.ndarray, popsize: int, seed: int) -> Optimizer:
    """An optimiser by name (see ``OPTIMIZERS``) over ``len(x0)`` coordinates."""
    x0 = np.asarray(x0, dtype=float)
    if name == "cmaes":
        return CMAES(x0, popsize, seed)
    if name in ("ga", "nsga2"):
        from .pymoo_optimizers import PymooGA, PymooNSGA2  # pymoo loads when a search starts

        return (PymooGA if name == "ga" else PymooNSGA2)(x0, popsize, seed)
    if name == "random":
        return RandomSearch(len(x0), popsize, seed)
    raise ValueError(f"unknown optimizer {name!r}; allowed: {', '.join(OPTIMIZERS)}")
