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
from abc import ABC, abstractmethod
from typing import NamedTuple

import cma
import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.soo.nonconvex.ga import GA, comp_by_cv_and_fitness
from pymoo.core.evaluator import Evaluator
from pymoo.core.problem import Problem
from pymoo.core.sampling import Sampling
from pymoo.operators.selection.tournament import TournamentSelection
from pymoo.problems.static import StaticProblem

OPTIMIZERS = ("cmaes", "ga", "nsga2", "random")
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


class OptimizerResult(NamedTuple):
    """The best candidate told so far (pycma's ``es.result`` in small).

    Attributes:
        best_x: (k,) the best candidate in normalised coordinates, None before the first ``tell``.
        best_cost: its cost, inf before the first ``tell``.
        evaluations: candidates told so far.
    """

    best_x: np.ndarray | None
    best_cost: float
    evaluations: int


class Optimizer(ABC):
    """Ask for a generation of candidates in [-1, 1]^k, tell their costs, repeat.

    Attributes:
        popsize: candidates per generation (``ask`` returns at most this many rows).
        n_objectives: 1, or 2 for NSGA-II (which is told ``objectives``).
    """

    name: str = ""
    n_objectives: int = 1

    def __init__(self, n_free: int, popsize: int, seed: int) -> None:
        self.n_free = n_free
        self.popsize = popsize
        self.seed = seed
        self._result = OptimizerResult(None, math.inf, 0)
        self.told: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = []

    @abstractmethod
    def ask(self) -> np.ndarray:
        """(P, k) candidates of the next generation, P <= popsize, inside [-1, 1]."""

    def tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None = None) -> None:
        """Update the optimiser from the (P, k) candidates ``x`` and their (P,) costs (and, for
        NSGA-II, their (P, 2) objectives); ``result`` then counts them. ValueError if the shapes
        do not fit."""
        x = np.array(x, dtype=float)
        cost = np.array(cost, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_free or len(x) == 0:
            raise ValueError(f"tell: x must have shape (P, {self.n_free}), got {x.shape}")
        if cost.shape != (len(x),):
            raise ValueError(f"tell: cost must have shape ({len(x)},), got {cost.shape}")
        if self.n_objectives > 1 and np.shape(objectives) != (len(x), self.n_objectives):
            raise ValueError(
                f"tell: {self.name} needs objectives of shape ({len(x)}, {self.n_objectives}), "
                f"got {None if objectives is None else np.shape(objectives)}"
            )
        self._tell(x, cost, objectives)
        self.told.append((x, cost, None if objectives is None else np.array(objectives, float)))
        best = self._result
        i = int(np.argmin(cost))
        if cost[i] < best.best_cost:
            best = best._replace(best_x=x[i].copy(), best_cost=float(cost[i]))
        self._result = best._replace(evaluations=best.evaluations + len(x))

    @abstractmethod
    def _tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None) -> None:
        """Update the optimiser's own state from the told (already checked) arrays."""

    def replay(self, told: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]) -> None:
        """Bring a fresh optimiser (same name, start, popsize and seed) to the state it had after
        being told ``told``, one generation at a time, by asking and telling again: every draw
        comes from the optimiser's seeded Generator, so the state is the same to the bit.
        ValueError if a generation asked differs from the one told (another version of pycma or
        pymoo, or a log of another search)."""
        for g, (x, cost, objectives) in enumerate(told):
            asked = self.ask()
            if asked.shape != x.shape or not np.array_equal(asked, x):
                raise ValueError(f"generation {g + 1} asked again differs from the one told")
            self.tell(x, cost, objectives)

    @property
    def result(self) -> OptimizerResult:
        """The best candidate told so far, its cost and the evaluations told."""
        return self._result

    def stop(self) -> bool:
        """True once the optimiser itself says it is done (never, unless a subclass says so)."""
        return False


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
        self.es = cma.CMAEvolutionStrategy(np.asarray(x0, dtype=float), sigma0, options)

    def ask(self) -> np.ndarray:
        return np.clip(np.array(self.es.ask()), -1.0, 1.0)

    def _tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None) -> None:
        # pycma finds the genotype of an asked candidate by its value and maps any other back
        # through its bound transform, so the candidates told are the ones it learns from.
        self.es.tell(list(x), [float(c) for c in cost])

    def stop(self) -> bool:
        return bool(self.es.stop())


class _Box(Problem):
    """The search box [-1, 1]^k for pymoo; evaluation happens outside (ask/tell)."""

    def __init__(self, n_var: int, n_obj: int) -> None:
        super().__init__(n_var=n_var, n_obj=n_obj, xl=-1.0, xu=1.0)


class _StartPlusUniform(Sampling):
    """pymoo sampling: the start point, then uniform samples in the box."""

    def __init__(self, x0: np.ndarray) -> None:
        super().__init__()
        self.x0 = np.asarray(x0, dtype=float)

    def _do(self, problem, n_samples, *args, random_state=None, **kwargs):
        rest = random_state.uniform(-1.0, 1.0, (n_samples - 1, problem.n_var))
        return np.vstack([self.x0[None, :], rest])


class _Pymoo(Optimizer):
    """A pymoo algorithm driven through its ask/tell interface."""

    def __init__(self, algorithm, x0: np.ndarray, popsize: int, seed: int) -> None:
        super().__init__(len(x0), popsize, seed)
        self.problem = _Box(len(x0), self.n_objectives)
        self.algorithm = algorithm
        self.algorithm.setup(self.problem, seed=seed, termination=("n_gen", 2**62))
        self._asked = None

    def ask(self) -> np.ndarray:
        self._asked = self.algorithm.ask()
        return np.array(self._asked.get("X"), dtype=float)

    def _tell(self, x: np.ndarray, cost: np.ndarray, objectives: np.ndarray | None) -> None:
        asked = self._asked
        if asked is None or len(asked) != len(x):
            raise ValueError(
                f"tell: {self.name} is told one asked generation of "
                f"{0 if asked is None else len(asked)} candidates, got {len(x)}"
            )
        asked.set("X", x)  # the asked individuals keep pymoo's bookkeeping, with x as told
        F = cost[:, None] if self.n_objectives == 1 else np.asarray(objectives, dtype=float)
        Evaluator().eval(StaticProblem(self.problem, F=F), asked)
        self.algorithm.tell(infills=asked)
        self._asked = None

    def stop(self) -> bool:
        return not self.algorithm.has_next()


def _ga_comparison(pop, P, random_state=None, **kwargs):
    """pymoo's GA tournament comparison as a module-level (so picklable) function: pymoo's own
    is wrapped in a local closure that pickle cannot name."""
    return comp_by_cv_and_fitness(pop, P, random_state=random_state, **kwargs)


class PymooGA(_Pymoo):
    """pymoo's single-objective genetic algorithm."""

    name = "ga"

    def __init__(self, x0: np.ndarray, popsize: int, seed: int) -> None:
        super().__init__(
            GA(
                pop_size=popsize,
                sampling=_StartPlusUniform(x0),
                selection=TournamentSelection(func_comp=_ga_comparison),
                eliminate_duplicates=True,
            ),
            x0,
            popsize,
            seed,
        )


class PymooNSGA2(_Pymoo):
    """pymoo's NSGA-II on (tracking cost, energy cost)."""

    name = "nsga2"
    n_objectives = 2

    def __init__(self, x0: np.ndarray, popsize: int, seed: int) -> None:
        super().__init__(
            NSGA2(pop_size=popsize, sampling=_StartPlusUniform(x0), eliminate_duplicates=True),
            x0,
            popsize,
            seed,
        )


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
    if name == "ga":
        return PymooGA(x0, popsize, seed)
    if name == "nsga2":
        return PymooNSGA2(x0, popsize, seed)
    if name == "random":
        return RandomSearch(len(x0), popsize, seed)
    raise ValueError(f"unknown optimizer {name!r}; allowed: {', '.join(OPTIMIZERS)}")
