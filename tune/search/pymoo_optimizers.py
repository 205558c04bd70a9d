"""pymoo's GA and NSGA-II behind the ask/tell interface of :mod:`tune.search.optimizers`, apart
from it so that checking a search's settings does not load pymoo
(:func:`tune.search.optimizers.make_optimizer` imports this module)."""

from __future__ import annotations

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.algorithms.soo.nonconvex.ga import GA, comp_by_cv_and_fitness
from pymoo.core.evaluator import Evaluator
from pymoo.core.problem import Problem
from pymoo.core.sampling import Sampling
from pymoo.operators.selection.tournament import TournamentSelection
from pymoo.problems.static import StaticProblem

from .optimizer_base import Optimizer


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
