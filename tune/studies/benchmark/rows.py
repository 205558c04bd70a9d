"""Where each benchmark row's controller comes from.

A row is one controller design: fixed gains (the paper's, pole placement, the best of a search
per seed, the NSGA-II knee, robust tuning), a committed RL policy, or the optimal open-loop bound.
A row with several seeds is scored per seed and shown as the median with the spread; its
trajectory figures use the seed whose paper-scenario cost is the median one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import wmr_gym
from wmr_gym.controllers import CONTROLLERS, gains_class

from ...files import bound_cache
from ...search.executors import Executor
from ...search.loop import run_searches
from ...search.pareto import knee_index, non_dominated
from ...search.settings import PAPER_TORQUE_LIMIT
from ...search.sweep import run_sweep
from ...search.sweep_spec import Cell, expand
from ..optimizers import optimizer_sweep
from ..robustness import RISK as ROBUST_RISK
from . import plan

OPTIMIZER_NAMES = {"cmaes": "CMA-ES", "ga": "GA", "random": "random search", "nsga2": "NSGA-II"}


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


SearchRunner = Callable[[Sequence[Cell]], list[dict]]


def sweep_runner(
    executor: Executor, records_out: Path | None, *, resume: bool, progress: bool
) -> SearchRunner:
    """Run searches as the cells of a sweep (:func:`tune.search.sweep.run_sweep`) on ``executor``, each
    finished one written to ``records_out/cells/`` at once; with ``resume`` the cells already there are
    taken instead of run again (a search is deterministic given its settings). Each record has
    ``best_gains``, ``history`` and ``seconds``; an interrupt raises KeyboardInterrupt."""

    def run(cells: Sequence[Cell]) -> list[dict]:
        return run_sweep(cells, executor, records_out, resume=resume, progress=progress)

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


def _median_wall(records: Sequence[dict]) -> float:
    return float(np.median([r["seconds"] for r in records]))


def search_rows(sizes: plan.Sizes, run: SearchRunner, aggregate: str = "mean") -> list[Row]:
    """Per controller and optimiser, ``sizes.seeds`` searches at ``sizes.budget`` evaluations on
    the ``aggregate`` of the costs over both paper scenarios (:func:`wmr_gym.cost.aggregate_cost`)."""
    spec = optimizer_sweep(
        CONTROLLERS, plan.OPTIMIZERS, range(sizes.seeds), sizes.budget, aggregate=aggregate
    )
    cells = expand(spec)
    on = "" if aggregate == "mean" else f", {aggregate} ratio"
    records = run(cells)
    grouped: dict[tuple[str, str], list[dict]] = {}
    for cell, record in zip(cells, records, strict=True):
        grouped.setdefault((cell.params["controller"], cell.params["optimizer"]), []).append(record)
    return [
        Row(
            f"{controller}-{optimizer}",
            f"{controller}, {OPTIMIZER_NAMES[optimizer]}{on} (median of {sizes.seeds} seeds)",
            controller,
            "gains",
            tuple(r["best_gains"] for r in mine),
            budget=sizes.budget,
            wall_s=_median_wall(mine),
            histories=tuple(r["history"] for r in mine),
            optimizer=optimizer,
        )
        for (controller, optimizer), mine in grouped.items()
    ]


def origin_rows(sizes: plan.Sizes, run: SearchRunner) -> list[Row]:
    """Per controller, CMA-ES (seed 0) on paper-origin alone, as the main job's second search:
    what a search gets when one scenario's cost is all it sees (the two-scenario mean is
    dominated by paper-offset's, hundreds of times larger)."""
    cells = expand(optimizer_sweep(CONTROLLERS, ["cmaes"], [0], sizes.budget, ("paper-origin",)))
    return [
        Row(
            f"{cell.params['controller']}-cmaes-origin",
            f"{cell.params['controller']}, CMA-ES on paper-origin alone (seed 0)",
            cell.params["controller"],
            "gains",
            (record["best_gains"],),
            budget=sizes.budget,
            wall_s=_median_wall([record]),
            optimizer="cmaes",
        )
        for cell, record in zip(cells, run(cells), strict=True)
    ]


def knee_rows(sizes: plan.Sizes, executor: Executor, progress: bool) -> list[Row]:
    """Per controller, ``sizes.seeds`` NSGA-II searches, all run in lockstep: the knee of each
    seed's (tracking, energy) front, shown as the median over the seeds like the other search
    rows. These run here, not as sweep cells: a knee needs its search's whole archive. The
    Pareto figure shows seed 0's archive."""
    cells = expand(optimizer_sweep(CONTROLLERS, ["nsga2"], range(sizes.seeds), sizes.nsga2_budget))
    results = run_searches(
        [cell.config for cell in cells], [None] * len(cells), progress=progress, executor=executor
    )
    if any(result.status != "complete" for result in results):
        raise KeyboardInterrupt
    grouped: dict[str, list] = {}
    for cell, result in zip(cells, results, strict=True):
        grouped.setdefault(cell.params["controller"], []).append((cell.params["seed"], result))
    rows = []
    for controller, mine in grouped.items():
        names = gains_class(controller).names()
        by_seed = [result for _, result in sorted(mine, key=lambda pair: pair[0])]
        knees = []
        for result in by_seed:
            archive = result.state.archive
            front = non_dominated(archive["objectives"])
            pick = front[knee_index(archive["objectives"][front])]
            knees.append(dict(zip(names, map(float, archive["gains"][pick]), strict=True)))
        rows.append(
            Row(
                f"{controller}-nsga2-knee",
                f"{controller}, NSGA-II knee point (median of {len(knees)} seeds)",
                controller,
                "gains",
                tuple(knees),
                budget=sizes.nsga2_budget,
                wall_s=float(np.median([r.timing["search_s"] for r in by_seed])),
                optimizer="nsga2",
                extra={"archive": by_seed[0].state.archive},
            )
        )
    return rows


def robust_rows(sizes: plan.Sizes, run: SearchRunner) -> tuple[list[Row], dict]:
    """Per controller, CMA-ES on the CVaR over realistic training variants (as ``python -m tune
    robustness``), and the same search on the same tasks without imperfections (the nominal
    gains of the mismatch figure). Returns the robust rows and ``{controller: nominal gains}``."""
    common = {
        "controller": list(CONTROLLERS),
        "optimizer": "cmaes",
        "seed": 0,
        "variants": sizes.robust["variants"],
        "set_seed": plan.SET_SEED,
        "torque_limit": PAPER_TORQUE_LIMIT,
        "budget": sizes.robust["budget"],
    }
    robust = expand({**common, "scenario_set": plan.REALISTIC, "risk": ROBUST_RISK})
    nominal = expand({**common, "scenario_set": "nominal", "risk": "mean"})
    records = run([*robust, *nominal])
    n = len(robust)
    rows = [
        Row(
            f"{cell.params['controller']}-robust",
            f"{cell.params['controller']}, robust-tuned (CMA-ES, {ROBUST_RISK} over "
            f"{cell.params['variants']} realistic variants)",
            cell.params["controller"],
            "gains",
            (record["best_gains"],),
            budget=cell.params["budget"],
            wall_s=_median_wall([record]),
            optimizer="cmaes",
            extra={"config": cell.config},  # the robot and limit of the mismatch figure
        )
        for cell, record in zip(robust, records[:n], strict=True)
    ]
    gains = {
        cell.params["controller"]: r["best_gains"]
        for cell, r in zip(nominal, records[n:], strict=True)
    }
    return rows, gains


def bound_row() -> tuple[Row | None, list[str]]:
    """The optimal open-loop bounds of the shape columns at 0.3 N m, read from the cache that
    ``python -m tune bound`` fills (``results/bounds/``; solving needs CasADi, reading does not),
    and a note for each column that has none."""
    docs, missing = {}, []
    for scenario in plan.SHAPES:
        doc = bound_cache.cached(scenario, PAPER_TORQUE_LIMIT)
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


RL_MODELS = {  # key: (mode, the committed model); results/rl/README.md says how each was trained
    "rl-torque": ("torque", Path("results") / "rl" / "torque" / "model.zip"),
    "rl-gains": ("gains", Path("results") / "rl" / "gains" / "model.zip"),
    "rl-gains-warm": ("gains", Path("results") / "rl" / "gains-warm" / "model.zip"),
}
# The CMA-ES gain schedule of the position error that the warm-started policy was cloned from
# (``python -m tune rl schedule``): a row of its own, so the table shows what PPO added to it.
SCHEDULE = Path("results") / "rl" / "schedule" / "schedule.json"


def policy_rows() -> tuple[list[Row], list[str]]:
    """The committed RL policies (torque mode, gains scheduling, gains scheduling warm-started
    from the error schedule), loaded with what they were trained with, and the error schedule
    (no extra needed), with a note for each that cannot be loaded (no ``rl`` extra, no file)."""
    import importlib.util

    out, notes = [], []
    if importlib.util.find_spec("stable_baselines3") is None:
        notes.append('The RL rows need the `rl` extra: `pip install torch==2.13.0 "wmr-gym[rl]"`.')
    else:
        from ...rl.policy import policy_from_files

        for key, (mode, path) in RL_MODELS.items():
            if not path.is_file():
                notes.append(f"No committed {mode}-mode policy at {path}: its row is missing.")
                continue
            policy, doc = policy_from_files(path)
            algo = str(doc["algo"]).upper()
            what = "wheel torques" if mode == "torque" else f"{doc['controller']} gains scheduled"
            if doc.get("warm_start"):
                what += ", warm-started from the error schedule"
            out.append(
                Row(
                    key,
                    f"RL policy: {what} ({algo}, {doc['timesteps']:,} steps, seed {doc['seed']})",
                    doc["controller"],
                    "policy",
                    budget=int(doc["timesteps"]),
                    wall_s=float(doc["wall_time_s"])
                    if doc.get("wall_time_s") is not None
                    else None,
                    source={"policy": policy, "doc": doc, "mode": mode},
                )
            )
    schedule = schedule_row()
    if schedule is None:
        notes.append(f"No committed error schedule at {SCHEDULE}: its row is missing.")
    else:
        out.append(schedule)
    return out, notes


def schedule_row() -> Row | None:
    """The committed error schedule as a policy row, scored like ``rl compare`` scores it: in the
    gains env at the paper's torque limit; None if there is no schedule file."""
    from ...rl import config as rl_config
    from ...rl.schedule import read_schedule_file

    if not SCHEDULE.is_file():
        return None
    schedule, doc = read_schedule_file(str(SCHEDULE))
    search = doc.get("search", {})
    seconds = search.get("wall_time_s")
    return Row(
        "error-schedule",
        f"error schedule: {schedule.controller} gains on the position error (CMA-ES, "
        f"{search.get('evaluations', 0):,} evaluations, seed {search.get('seed', 0)})",
        schedule.controller,
        "policy",
        budget=search.get("evaluations"),
        wall_s=float(seconds) if seconds is not None else None,
        source={
            "policy": schedule,
            "doc": {"eval_kwargs": {"torque_limit": rl_config.PAPER_TORQUE_LIMIT}},
            "mode": "gains",
        },
    )
