"""What the benchmark runs: its scenario columns, its rows and the sizes of the full and the
quick version.

Columns. Each row is scored at the paper's 0.3 N m per-wheel limit on ``paper-origin`` and
``paper-offset`` (the scenarios every search tunes on), on ``circle`` and ``figure-eight``
(references no tuner and no policy was trained on), and on held-out variants of the
``realistic`` scenario set (median and 95th percentile over the variants); the paper's own rows
are also scored without a limit, as the paper ran them.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...search.settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT

OPTIMIZERS = ("cmaes", "ga", "random")
SHAPES = ("paper-origin", "paper-offset", "circle", "figure-eight")
TRAJECTORY_SCENARIOS = PAPER_SCENARIOS  # the scenarios of the trajectory figures
REALISTIC = "realistic"  # the scenario set of the held-out column pair
STATISTICS = ("median", "p95")  # of the held-out variants
SET_SEED = 0


@dataclass(frozen=True)
class Column:
    """One scenario column: a scenario (or the held-out realistic statistic ``"realistic
    held-out median"``/``"... p95"``) at a per-wheel torque limit [N m] (None: no limit)."""

    scenario: str
    torque_limit: float | None

    @property
    def held_out_statistic(self) -> str | None:
        """``"median"`` or ``"p95"`` for the held-out realistic columns, else None."""
        for stat in STATISTICS:
            if self.scenario == held_out_name(stat):
                return stat
        return None

    @property
    def label(self) -> str:
        limit = "no limit" if self.torque_limit is None else f"{self.torque_limit:g} N m"
        return f"{self.scenario} ({limit})"


def held_out_name(statistic: str) -> str:
    return f"{REALISTIC} held-out {statistic}"


LIMITED = tuple(Column(s, PAPER_TORQUE_LIMIT) for s in SHAPES) + tuple(
    Column(held_out_name(stat), PAPER_TORQUE_LIMIT) for stat in STATISTICS
)
UNLIMITED = tuple(Column(s, None) for s in SHAPES)


@dataclass(frozen=True)
class Sizes:
    """The budgets of one version of the benchmark.

    Attributes:
        seeds: seeds per (controller, optimizer) search; rows show the median and the spread.
        budget: evaluations per search (each one candidate on both paper scenarios).
        nsga2_budget: evaluations of the NSGA-II search whose knee point is a row.
        robust: the robust and nominal searches' sizes (see :mod:`tune.studies.robustness`).
        held_out: realistic held-out variants per row.
        sweep: held-out tasks of the mismatch figure.
    """

    seeds: int
    budget: int
    nsga2_budget: int
    robust: dict
    held_out: int
    sweep: int


def sizes(quick: bool) -> Sizes:
    from ..robustness import FULL, QUICK

    if quick:
        return Sizes(seeds=2, budget=40, nsga2_budget=40, robust=QUICK, held_out=8, sweep=4)
    return Sizes(seeds=5, budget=2000, nsga2_budget=2000, robust=FULL, held_out=100, sweep=40)
