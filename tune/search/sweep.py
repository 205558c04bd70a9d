"""A sweep: whole searches (:mod:`tune.search.sweep_spec` cells) run as tasks on an executor, their
results gathered.

Each cell is one task, :func:`run_cell`: the search loop of :func:`tune.search.loop.run_search`, in
whichever process the executor gives it, returning a JSON-ready record (best cost and gains, the
paper's gains' cost, the summary and the history). This process writes each record as it arrives,
atomically, to ``OUT/cells/KEY.json`` (:attr:`tune.search.sweep_spec.Cell.key`, unique to the cell's
settings), so an interrupted sweep keeps every finished cell and ``resume`` runs only the others. A
search is deterministic given its settings, so a cell gives the same record on every executor and
every worker (the wall times aside), and a cell rerun after its worker died gives the record it
would have given. A record read back on ``resume`` is checked like user input (the strict reader
of :mod:`tune.files.records`, then every field the tables use), before anything is written.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ..errors import InputError
from ..files.records import NotJSON, read_json
from ..files.writers import write_json
from ..report.tables import markdown_table
from .checkpoint import gains_problem
from .executors import Executor, LocalExecutor
from .loop import run_search
from .settings import SearchConfig
from .sweep_spec import AXES, Cell

CELLS = "cells"
RECORD_VERSION = 1
# Columns of sweep.csv after the cell's axis values.
RESULT_COLUMNS = ("best_cost", "hand_tuned_cost", "generations", "evaluations", "seconds")
# Far above the largest record the caps allow (its history and summary grow with the generations
# and the variants), and a bound on what one cell's file can make this process read.
MAX_RECORD_BYTES = 2**28


def run_cell(config: SearchConfig) -> dict:
    """One cell's search (nothing written), as a JSON-ready record; KeyboardInterrupt if it was
    cut short (a search stopped by SIGINT is no result at its budget)."""
    t0 = time.perf_counter()
    result = run_search(config, None, progress=False)
    if result.status == "interrupted":
        raise KeyboardInterrupt
    return {
        "version": RECORD_VERSION,
        "settings": config.settings(),
        "best_cost": result.state.best_cost,
        "hand_tuned_cost": result.summary["hand_tuned"]["metrics"]["cost"],
        "best_gains": result.best_gains,
        "generations": result.state.generation,
        "evaluations": result.state.evaluations,
        "seconds": time.perf_counter() - t0,
        "pid": os.getpid(),  # of the worker that ran it
        "summary": result.summary,
        "history": result.state.history,
    }


def cell_path(out: str | os.PathLike, cell: Cell) -> Path:
    return Path(out) / CELLS / f"{cell.key}.json"


def read_record(out: str | os.PathLike, cell: Cell) -> dict | None:
    """The finished record of ``cell`` in ``out``, None if there is none (or it is not a record of
    this cell: not JSON, another version, other settings; then the cell runs again and its file
    is replaced). A record of this cell with a value no search gives is refused: InputError
    naming the file and the field (a hand-edited record is not silently rerun or tabulated)."""
    path = cell_path(out, cell)
    if not path.exists() and not path.is_symlink():
        return None
    what = f"sweep record {os.fspath(path)!r}"
    try:
        doc = read_json(path, "sweep record", MAX_RECORD_BYTES)
    except NotJSON:
        return None
    if not isinstance(doc, dict) or doc.get("version") != RECORD_VERSION:
        return None
    if doc.get("params") != cell.params or doc.get("settings") != cell.config.settings():
        return None
    check_record(doc, cell.config, what)
    return doc


def _shown(value: object) -> str:
    """A value for a message: short, one line, whatever its nesting."""
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _field(doc: dict, key: str, what: str) -> object:
    if key not in doc:
        raise InputError(f"{what}: {key} is missing")
    return doc[key]


def _check_number(
    what: str, key: str, value: object, low: float = -math.inf, high: float = math.inf
) -> None:
    """A finite real number (not a bool) in [low, high]."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or not low <= value <= high
    ):
        allowed = "" if low == -math.inf else f" >= {low:g}"
        if high != math.inf:
            allowed = f" in [{low:g}, {high:g}]"
        raise InputError(f"{what}: {key} must be a finite number{allowed}, got {_shown(value)}")


def _check_count(what: str, key: str, value: object, high: int) -> None:
    """A whole number in [1, high]: a finished search ran at least one generation."""
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= high:
        raise InputError(
            f"{what}: {key} must be a whole number in [1, {high}], got {_shown(value)}"
        )


def _check_gains(what: str, value: object, config: SearchConfig) -> None:
    """``{gain: value}`` of the controller's gains, finite, where the search could have put them."""
    names = list(config.box_record())
    if not isinstance(value, dict):
        raise InputError(
            f"{what}: best_gains must map the {config.controller} gains to numbers, got "
            f"{_shown(value)}"
        )
    unknown = sorted(set(value) - set(names))
    missing = [n for n in names if n not in value]
    if unknown or missing:
        problem = f"has an unknown gain {_shown(unknown[0])}" if unknown else f"lacks {missing[0]}"
        raise InputError(
            f"{what}: best_gains {problem}; the {config.controller} gains are {', '.join(names)}"
        )
    for name in names:
        _check_number(what, f"best_gains.{name}", value[name])
    problem = gains_problem(config, value)
    if problem is not None:
        raise InputError(f"{what}: best_gains.{problem}")


def check_record(doc: dict, config: SearchConfig, what: str) -> None:
    """InputError naming ``what`` and the field unless every field that sweep.csv, sweep.md and
    ``--json`` use holds a value the search of ``config`` can give."""
    for key in ("best_cost", "hand_tuned_cost", "seconds"):
        _check_number(what, key, _field(doc, key, what), 0.0)
    _check_count(what, "generations", _field(doc, "generations", what), config.generations)
    _check_count(what, "evaluations", _field(doc, "evaluations", what), config.budget)
    _check_gains(what, _field(doc, "best_gains", what), config)


def finished_cells(out: str | os.PathLike) -> list[Path]:
    folder = Path(out) / CELLS
    return sorted(folder.glob("*.json")) if folder.is_dir() else []


def run_sweep(
    cells: Sequence[Cell],
    executor: Executor | None = None,
    out: str | os.PathLike | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
    on_record: Callable[[Cell, dict], None] | None = None,
) -> list[dict]:
    """Run every cell (those finished in ``out`` skipped if ``resume``) as one task each on
    ``executor`` (default: one after another here); the records in cell order.

    Args:
        cells: the sweep's cells.
        executor: where the tasks run.
        out: folder for the per-cell records (``OUT/cells/``), None to write nothing.
        resume: take the records already in ``out`` instead of running those cells.
        progress: a tqdm bar over cells on stderr.
        on_record: called in this process with each cell and its record as it arrives.
    """
    from tqdm import tqdm

    executor = executor if executor is not None else LocalExecutor()
    records: dict[int, dict] = {}
    if out is not None:
        (Path(out) / CELLS).mkdir(parents=True, exist_ok=True)
        if resume:
            for i, cell in enumerate(cells):
                record = read_record(out, cell)
                if record is not None:
                    records[i] = record
    todo = [i for i in range(len(cells)) if i not in records]
    with tqdm(
        total=len(cells),
        initial=len(records),
        unit="cell",
        desc=f"sweep ({executor.name})",
        disable=not progress,
        file=sys.stderr,
    ) as bar:
        tasks = executor.imap_unordered(run_cell, [cells[i].config for i in todo])
        for j, record in tasks:
            i = todo[j]
            record = {"params": cells[i].params, **record}
            if out is not None:
                write_json(cell_path(out, cells[i]), record)
            records[i] = record
            if on_record is not None:
                on_record(cells[i], record)
            bar.update(1)
    return [records[i] for i in range(len(cells))]


def csv_rows(cells: Sequence[Cell], records: Sequence[dict]) -> tuple[list[str], list[list]]:
    """Header and rows of ``sweep.csv``: one row per cell, its axis values, results and gains."""
    axes = [k for k in AXES if any(k in c.params for c in cells)]
    header = [*axes, *RESULT_COLUMNS, "best_gains"]
    rows = []
    for cell, record in zip(cells, records, strict=True):
        values = [_text(cell.params.get(k, "")) for k in axes]
        results = [record[c] for c in RESULT_COLUMNS]
        rows.append([*values, *results, json.dumps(record["best_gains"], sort_keys=True)])
    return header, rows


def _text(value) -> str:
    """An axis value as the spec writes it (shortest float repr, ``none`` for no torque limit)."""
    return "none" if value is None else str(value)


def group_over_seeds(cells: Sequence[Cell], records: Sequence[dict]) -> list[tuple[dict, list]]:
    """``[(params without the seed, [records of its seeds]), ...]`` in grid order."""
    groups: dict[str, tuple[dict, list]] = {}
    for cell, record in zip(cells, records, strict=True):
        params = {k: v for k, v in cell.params.items() if k != "seed"}
        groups.setdefault(json.dumps(params), (params, []))[1].append(record)
    return list(groups.values())


def markdown(cells: Sequence[Cell], records: Sequence[dict], command: str) -> str:
    """``sweep.md``: per cell of the grid without its seed axis, the median best cost over the
    seeds and its spread (min, max), beside the paper's gains under the same settings."""
    groups = group_over_seeds(cells, records)
    varying = [k for k in AXES if k != "seed" and len({str(p.get(k)) for p, _ in groups}) > 1]
    fixed = {k: v for k, v in groups[0][0].items() if k not in varying}
    lines = [
        "# Sweep",
        "",
        f"Command: `{command}`",
        "",
        "Fixed: " + ", ".join(f"{k} {_text(v)}" for k, v in fixed.items()) + ".",
        "Best cost of each search (the shared tuning cost, wmr_gym.cost; lower is better): the "
        "median over seeds, with the min and max; `hand-tuned` is the paper's gains' cost under "
        "the same settings; time is the median wall time of one search on its worker.",
        "",
    ]
    rows = []
    for params, recs in groups:
        costs = [r["best_cost"] for r in recs]
        rows.append(
            [
                *[_text(params.get(k)) for k in varying],
                str(len(recs)),
                f"{statistics.median(costs):.4g}",
                f"{min(costs):.4g}",
                f"{max(costs):.4g}",
                f"{recs[0]['hand_tuned_cost']:.4g}",
                f"{statistics.median(r['seconds'] for r in recs):.1f}",
            ]
        )
    header = [*varying, "seeds", "median best cost", "min", "max", "hand-tuned", "time [s]"]
    lines.append(markdown_table(header, rows))
    return "\n".join(lines) + "\n"
