"""The records of a gain search: its state (what a checkpoint holds) and its result."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from wmr_gym.controllers import Gains

from .objective import Evaluation, Objective
from .optimizers import Optimizer, make_optimizer
from .settings import SearchConfig

if TYPE_CHECKING:
    from .checkpoint import CheckpointWriter

# The columns of a search's history: one row per generation (history.csv, the checkpoint).
HISTORY_COLUMNS = (
    "generation",
    "evaluations",
    "best_cost",
    "generation_best_cost",
    "median_cost",
    "wall_time_s",
)


class Archive(Mapping):
    """nsga2's record of every candidate, by column: ``x`` (n, free gains), ``gains`` (n, gains),
    ``objectives`` (n, 2) and ``cost`` (n,). Each column reads as the array of its n rows (a
    view); :meth:`append` adds a generation's rows into buffers whose capacity doubles, so that
    a generation costs the same at generation 5,000 as at the first (a stack of the whole
    archive per generation grew with the run)."""

    COLUMNS = ("x", "gains", "objectives", "cost")

    def __init__(self, columns: Mapping[str, np.ndarray]) -> None:
        if set(columns) != set(self.COLUMNS):
            raise ValueError(f"an archive has the columns {', '.join(self.COLUMNS)}")
        self._buffers = {k: np.array(columns[k], dtype=float) for k in self.COLUMNS}
        self._rows = len(self._buffers["cost"])

    def append(self, **rows: np.ndarray) -> None:
        """Add rows, one array per column with the same number of rows each."""
        n = len(rows["cost"])
        end = self._rows + n
        for k in self.COLUMNS:
            buffer = self._buffers[k]
            if end > len(buffer):  # amortised O(1) a row
                grown = np.empty((max(end, 2 * len(buffer)), *buffer.shape[1:]))
                grown[: self._rows] = buffer[: self._rows]
                self._buffers[k] = buffer = grown
            buffer[self._rows : end] = rows[k]
        self._rows = end

    def __getitem__(self, key: str) -> np.ndarray:
        return self._buffers[key][: self._rows]

    def __iter__(self) -> Iterator[str]:
        return iter(self.COLUMNS)

    def __len__(self) -> int:
        return len(self.COLUMNS)


@dataclass
class SearchState:
    """What a checkpoint holds.

    The best candidate is kept once: its normalised coordinates, cost and the evaluation count are
    the optimiser's ``result``; ``best`` adds its scores on every scenario.

    Attributes:
        optimizer: the optimiser, with its RNG and its ``result``.
        generation: generations run so far.
        history: one row per generation (:data:`HISTORY_COLUMNS`).
        best: the best candidate's :class:`Evaluation` (a batch of one), None before the first
            generation.
        elapsed_s: search wall time so far [s], over every run of a resumed search.
        archive: nsga2 only: every candidate's x, gains, objectives and cost (:class:`Archive`).
        checkpoint: where the checkpoint file this state was last written to or loaded from
            ends, so that the next generation is appended there (None: never written; the next
            write writes the file whole).
    """

    optimizer: Optimizer
    generation: int = 0
    history: list = field(default_factory=list)
    best: Evaluation | None = None
    elapsed_s: float = 0.0
    archive: Archive | None = None
    checkpoint: CheckpointWriter | None = field(default=None, repr=False, compare=False)

    @property
    def evaluations(self) -> int:
        """Candidates evaluated so far."""
        return self.optimizer.result.evaluations

    @property
    def best_cost(self) -> float:
        """The best cost so far (inf before the first generation)."""
        return self.optimizer.result.best_cost

    @property
    def best_x(self) -> np.ndarray | None:
        """The best candidate's normalised coordinates of the free gains."""
        return self.optimizer.result.best_x


def new_state(config: SearchConfig, objective: Objective) -> SearchState:
    """A fresh search state with its optimiser."""
    opt = make_optimizer(config.optimizer, objective.x0, config.popsize, config.seed)
    state = SearchState(optimizer=opt)
    if config.optimizer == "nsga2":
        k, n = objective.n_free, len(objective.cls.names())
        state.archive = Archive(
            {
                "x": np.empty((0, k)),
                "gains": np.empty((0, n)),
                "objectives": np.empty((0, 2)),
                "cost": np.empty(0),
            }
        )
    return state


@dataclass
class SearchResult:
    """A finished or interrupted search and the documents written for it.

    Attributes:
        config: the settings.
        state: the final state.
        status: ``"complete"`` or ``"interrupted"``.
        best: the best gains found.
        hand_tuned: the paper's gains scored under the same settings.
        summary: the ``summary.json`` document.
        timing: warm-up and search times of this run.
    """

    config: SearchConfig
    state: SearchState
    status: str
    best: Gains
    hand_tuned: Evaluation
    summary: dict
    timing: dict

    @property
    def best_gains(self) -> dict:
        return self.best.to_dict()
