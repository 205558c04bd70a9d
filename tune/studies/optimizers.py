"""The optimiser comparison (``python -m tune bench-optimizers``): every optimiser at the same
budget over several seeds, the median best cost reported against random search (the floor every
optimiser must beat).

The comparison is a sweep (:mod:`tune.search.sweep`) of controllers x optimisers x seeds
(:func:`optimizer_sweep`, which the benchmark runs too), so it runs on any executor; an
interrupted search stops the whole comparison, which then writes no table."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np

from ..report.tables import markdown_table
from ..search.executors import Executor
from ..search.settings import PAPER_SCENARIOS, PAPER_TORQUE_LIMIT
from ..search.sweep import run_sweep
from ..search.sweep_spec import Cell, expand

DEFAULT_OUT = Path("results") / "optimizer_comparison.md"


def optimizer_sweep(
    controllers: Sequence[str],
    optimizers: Sequence[str],
    seeds: Iterable[int],
    budget: int,
    scenarios: Sequence[str] = PAPER_SCENARIOS,
    torque_limit: float | None = PAPER_TORQUE_LIMIT,
    aggregate: str = "mean",
) -> dict:
    """Searches of the main job's kind as a sweep spec (:mod:`tune.search.sweep_spec`):
    controllers x optimizers x seeds, each optimiser at its default population size, from the
    paper's gains, on the ``aggregate`` of the costs over ``scenarios`` (the mean by default).
    ``bench-optimizers`` and the benchmark both run this sweep."""
    given = {} if aggregate == "mean" else {"aggregate": aggregate}  # mean: the cells of before
    return {
        "controller": list(controllers),
        "optimizer": list(optimizers),
        "seed": list(seeds),
        "scenarios": "+".join(scenarios),
        "torque_limit": "none" if torque_limit is None else torque_limit,
        "budget": budget,
        **given,
    }


def compare(
    controllers: Sequence[str],
    optimizers: Sequence[str],
    seeds: int,
    budget: int,
    scenarios: Sequence[str],
    torque_limit: float | None,
    executor: Executor | None = None,
    on_record: Callable[[Cell, dict], None] | None = None,
) -> dict:
    """``{controller: {optimizer: {"costs": [per seed], "median": ..., "seconds": ...}}}``, plus
    ``{controller: {"hand-tuned": {"cost": ...}}}``: the paper's gains under the same settings.
    ``seconds`` adds up the searches' wall times on their workers; ``on_record(cell, record)``
    is called as each search finishes."""
    spec = optimizer_sweep(controllers, optimizers, range(seeds), budget, scenarios, torque_limit)
    cells = expand(spec)
    records = run_sweep(cells, executor, None, progress=False, on_record=on_record)
    out: dict = {}
    for cell, record in zip(cells, records, strict=True):
        by_opt = out.setdefault(cell.params["controller"], {})
        entry = by_opt.setdefault(cell.params["optimizer"], {"costs": [], "seconds": 0.0})
        entry["costs"].append(record["best_cost"])
        entry["seconds"] += record["seconds"]
        entry["median"] = float(np.median(entry["costs"]))
    for cell, record in zip(cells, records, strict=True):
        out[cell.params["controller"]]["hand-tuned"] = {"cost": record["hand_tuned_cost"]}
    return out


def markdown(results: dict, settings: dict) -> str:
    lines = [
        "# Optimiser comparison at equal budget",
        "",
        f"Command: `{settings['command']}`",
        "",
        f"Budget {settings['budget']} evaluations per run, seeds 0..{settings['seeds'] - 1}, "
        f"scenarios {', '.join(settings['scenarios'])}, torque limit "
        f"{settings['torque_limit']} N m. Cost: the mean over scenarios of the shared tuning cost "
        "(wmr_gym.cost); lower is better. `vs random` is the median best cost divided by random "
        "search's.",
        "",
    ]
    rows = []
    for controller, by_opt in results.items():
        floor = by_opt.get("random", {}).get("median")
        for name, r in by_opt.items():
            if name == "hand-tuned":
                rows.append([controller, "hand-tuned (paper)", f"{r['cost']:.4g}", "", "", "", ""])
                continue
            ratio = f"{r['median'] / floor:.3g}" if floor else "-"
            rows.append(
                [
                    controller,
                    name,
                    f"{r['median']:.4g}",
                    f"{min(r['costs']):.4g}",
                    f"{max(r['costs']):.4g}",
                    ratio,
                    f"{r['seconds']:.1f}",
                ]
            )
    lines.append(
        markdown_table(
            ["controller", "optimizer", "median best cost", "min", "max", "vs random", "time [s]"],
            rows,
        )
    )
    return "\n".join(lines) + "\n"
