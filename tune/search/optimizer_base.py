"""The ask/tell interface every optimiser of :mod:`tune.search.optimizers` implements, and the
best-so-far record it keeps."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np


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
