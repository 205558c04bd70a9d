"""Where each benchmark row's controller comes from.

A row is one controller design: fixed gains (the paper's, pole placement, the best of a search
per seed, the NSGA-II knee, robust tuning), a committed RL policy, or the optimal open-loop bound.
A row with several seeds is scored per seed and shown as the median with the spread; its
trajectory figures use the seed whose paper-scenario cost is the median one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import wmr_gym
from wmr_gym.controllers import gains_class

from ..optimizers import default_popsize
from ..robust import nominal_config
from ..robustness import robust_config
from ..settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT, SearchConfig
from ..state import SearchResult
from . import plan

OPTIMIZER_NAMES = {"cmaes": "CMA-ES", "ga": "GA", "random": "random search", "nsga2": "NSGA-II"}


class Interrupted(Exception):
    """A search of the benchmark was interrupted: the benchmark stops and writes nothing."""


@dataclass
class Row:
    """One controller design of the benchmark.

    Attributes:
        key: a unique, file-safe name (``"pid-cmaes"``).
        label: what the tables show.
        controller: ``"backstepping"``, ``"pid"``, ``"torque"`` (a policy choosing wheel
            torques) or ``"bound"``.
        kind: ``"gains"``, ``"policy"`` or ``"bound"``.
        gains: one ``{name: value}`` per seed (gains rows).
        unlimited: also scored without a torque limit (the paper's own rows).
        budget: evaluations per seed of its search (RL: environment steps), None for none.
        wall_s: wall time of its search per seed, median over seeds [s], None for none.
        histories: each seed's search history (the convergence figure).
        source: anything else the scorer needs (the policy, the bound's records).
    """

    key: str
    label: str
    controller: str
    kind: str
    gains: tuple[dict, ...] = ()
    unlimited: bool = False
    budget: int | None = None
    wall_s: float | None = None
    histories: tuple[list, ...] = ()
    optimizer: str | None = None
    source: Any = None
    extra: dict = field(default_factory=dict)


SearchRunner = Callable[[Sequence[SearchConfig]], list[SearchResult]]


def local_runner(progress: bool) -> SearchRunner:
    """Run the searches one after another in this process (each one batched rollout per
    generation, threaded over the cores)."""
    from ..search import run_search

    def run(configs: Sequence[SearchConfig]) -> list[SearchResult]:
        results = []
        for config in configs:
            result = run_search(config, None, progress=progress)
            if result.status != "complete":
                raise Interrupted
            results.append(result)
        return results

    return run


def paper_rows() -> list[Row]:
    """The paper's backstepping gains, its hand-tuned PID and the pole-placement PID (eq. 15-16),
    scored with and without the torque limit."""
    design = wmr_gym.design_pid(wmr_gym.RobotParams.paper())
    return [
        Row("backstepping-paper", "backstepping, paper gains", "backstepping", "gains",
            (wmr_gym.BacksteppingGains.paper().to_dict(),), unlimited=True, budget=0),
        Row("pid-paper", "PID, paper's hand-tuned gains", "pid", "gains",
            (wmr_gym.PIDGains.paper().to_dict(),), unlimited=True, budget=0),
        Row("pid-pole-placement", "PID, pole placement (eq. 15-16)", "pid", "gains",
            (design.to_dict(),), unlimited=True, budget=0),
    ]  # fmt: skip


def search_config(controller: str, optimizer: str, seed: int, budget: int) -> SearchConfig:
    """A search of the main job's kind: both paper scenarios, 0.3 N m, from the paper's gains."""
    cls = gains_class(controller)
    return SearchConfig(
        controller=controller,
        optimizer=optimizer,
        scenarios=PAPER_SCENARIOS,
        torque_limit=PAPER_TORQUE_LIMIT,
        budget=budget,
        popsize=default_popsize(optimizer, len(cls.names())),
        seed=seed,
        start=cls.paper().to_dict(),
    )


def _median_wall(results: Sequence[SearchResult]) -> float:
    return float(np.median([r.timing["search_s"] for r in results]))


def search_rows(sizes: plan.Sizes, run: SearchRunner) -> list[Row]:
    """Per controller and optimiser, ``sizes.seeds`` searches at ``sizes.budget`` evaluations."""
    cells = [(c, o) for c in plan.CONTROLLERS for o in plan.OPTIMIZERS]
    configs = [search_config(c, o, s, sizes.budget) for c, o in cells for s in range(sizes.seeds)]
    results = run(configs)
    rows = []
    for k, (controller, optimizer) in enumerate(cells):
        mine = results[k * sizes.seeds : (k + 1) * sizes.seeds]
        rows.append(
            Row(
                f"{controller}-{optimizer}",
                f"{controller}, {OPTIMIZER_NAMES[optimizer]} (median of {sizes.seeds} seeds)",
                controller,
                "gains",
                tuple(r.best_gains for r in mine),
                budget=sizes.budget,
                wall_s=_median_wall(mine),
                histories=tuple(r.state.history for r in mine),
                optimizer=optimizer,
            )
        )
    return rows


def origin_rows(sizes: plan.Sizes, run: SearchRunner) -> list[Row]:
    """Per controller, CMA-ES (seed 0) on paper-origin alone, as the main job's second search:
    what a search gets when one scenario's cost is all it sees (the two-scenario mean is
    dominated by paper-offset's, hundreds of times larger)."""
    configs = [
        dataclasses.replace(search_config(c, "cmaes", 0, sizes.budget), scenarios=("paper-origin",))
        for c in plan.CONTROLLERS
    ]
    return [
        Row(
            f"{controller}-cmaes-origin",
            f"{controller}, CMA-ES on paper-origin alone (seed 0)",
            controller,
            "gains",
            (result.best_gains,),
            budget=sizes.budget,
            wall_s=_median_wall([result]),
            optimizer="cmaes",
        )
        for controller, result in zip(plan.CONTROLLERS, run(configs), strict=True)
    ]


def knee_index(objectives: np.ndarray) -> int:
    """The knee of a two-objective front: the point farthest from the straight line through its
    two extremes, with each objective on a log scale normalised to [0, 1] over the front (the
    point where trading one objective for the other stops paying)."""
    logs = np.log10(np.maximum(objectives, 1e-300))
    span = logs.max(axis=0) - logs.min(axis=0)
    z = (logs - logs.min(axis=0)) / np.where(span > 0, span, 1.0)
    a, b = z[np.argmin(z[:, 0])], z[np.argmin(z[:, 1])]
    direction = b - a
    norm = np.hypot(*direction)
    if norm == 0:
        return int(np.argmin(z.sum(axis=1)))
    distance = np.abs(direction[0] * (z[:, 1] - a[1]) - direction[1] * (z[:, 0] - a[0])) / norm
    return int(np.argmax(distance))


def knee_rows(sizes: plan.Sizes, run: SearchRunner) -> list[Row]:
    """Per controller, one NSGA-II search (seed 0): the knee of its (tracking, energy) front."""
    from ..report import non_dominated

    configs = [search_config(c, "nsga2", 0, sizes.nsga2_budget) for c in plan.CONTROLLERS]
    rows = []
    for controller, result in zip(plan.CONTROLLERS, run(configs), strict=True):
        archive = result.state.archive
        front = non_dominated(archive["objectives"])
        pick = front[knee_index(archive["objectives"][front])]
        names = gains_class(controller).names()
        rows.append(
            Row(
                f"{controller}-nsga2-knee",
                f"{controller}, NSGA-II knee point (seed 0)",
                controller,
                "gains",
                (dict(zip(names, map(float, archive["gains"][pick]), strict=True)),),
                budget=sizes.nsga2_budget,
                wall_s=_median_wall([result]),
                optimizer="nsga2",
                extra={"archive": archive},
            )
        )
    return rows


def robust_rows(sizes: plan.Sizes, run: SearchRunner) -> tuple[list[Row], dict]:
    """Per controller, CMA-ES on the CVaR over realistic training variants (as ``python -m tune
    robustness``), and the same search without imperfections (the nominal gains of the mismatch
    figure). Returns the robust rows and ``{controller: nominal gains}``."""
    robust = [robust_config(c, sizes.robust) for c in plan.CONTROLLERS]
    results = run([*robust, *(nominal_config(c) for c in robust)])
    n = len(plan.CONTROLLERS)
    rows, nominal = [], {}
    for k, controller in enumerate(plan.CONTROLLERS):
        config, result = robust[k], results[k]
        rows.append(
            Row(
                f"{controller}-robust",
                f"{controller}, robust-tuned (CMA-ES, {config.risk} over {config.variants} "
                "realistic variants)",
                controller,
                "gains",
                (result.best_gains,),
                budget=config.budget,
                wall_s=_median_wall([result]),
                optimizer="cmaes",
            )
        )
        nominal[controller] = results[n + k].best_gains
    return rows, nominal


def bound_row() -> tuple[Row | None, list[str]]:
    """The optimal open-loop bounds of the shape columns at 0.3 N m, read from the cache that
    ``python -m tune bound`` fills (``results/bounds/``; solving needs CasADi, reading does not),
    and a note for each column that has none."""
    from ..bound import cached

    docs, missing = {}, []
    for scenario in plan.SHAPES:
        doc = cached(scenario, PAPER_TORQUE_LIMIT)
        if doc is None:
            missing.append(
                f"No bound is cached for {scenario} at {PAPER_TORQUE_LIMIT:g} N m, so its ratios "
                f"are '-': `python -m tune bound --scenario {scenario}` computes it (needs "
                '`pip install "wmr-gym[bounds]"`).'
            )
        else:
            docs[scenario] = doc
    if not docs:
        return None, missing
    seconds = [
        sum(d["seconds"].values()) for d in docs.values() if isinstance(d.get("seconds"), dict)
    ]
    row = Row(
        "bound",
        "optimal open-loop bound (minimum time to the band; minimum cost)",
        "bound",
        "bound",
        wall_s=float(np.median(seconds)) if seconds else None,
        source=docs,
    )
    return row, missing
