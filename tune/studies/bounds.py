"""The bound cache: the optimal open-loop bounds of a scenario (:mod:`wmr_gym.bounds`, needs
CasADi to solve, not to read), their replay residuals, the torque sequences and a figure.

``python -m tune bound`` solves them and stores their JSON document in the cache
``results/bounds/`` (one file per scenario and torque limit, holding the settings it was computed
with) with an archive of the torque sequences beside it; the main job and the benchmark read it
for the ratios in their tables and never solve a bound themselves.

Where the files live and how they are read (strictly, a bad one ignored with a warning) is
:mod:`tune.files.bound_cache`, which needs no CasADi.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym import Scenario
from wmr_gym.atomic import write_atomic_bytes
from wmr_gym.background import call as call_in_child
from wmr_gym.scenario_records import scenario_record

from ..blas import native_blas_children
from ..errors import InputError
from ..files.bound_cache import (
    KINDS,
    cache_path,
    scenario_name,
    settings,
    task_tag,
    torques_path,
)
from ..files.writers import write_csv, write_json
from ..report.figures import new_figure, save_figure


def torques_archive(results: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{kind: results[kind].torques for kind in KINDS})
    return buffer.getvalue()


def require_casadi() -> None:
    """InputError with the install line unless CasADi (the ``bounds`` extra) is importable."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        raise InputError(
            'python -m tune bound needs CasADi: pip install "wmr-gym[bounds]"'
        ) from None


@dataclass(frozen=True)
class Solved:
    """The three bounds of (scenario, limit): the cache document, the solver's records by kind,
    the archive of their torque sequences (whose digest the document names) and the scenario."""

    doc: dict
    results: dict
    archive: bytes
    scenario: str | Scenario


def solve(scenario: str | Scenario, torque_limit: float, window: float | None = None) -> Solved:
    """The three bounds of (scenario, limit), solved in a child process (so that Ctrl-C stops
    even a long IPOPT call at once); InputError if a solve fails."""
    try:
        with native_blas_children():
            results = call_in_child(compute, scenario, torque_limit, window)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"bound on {scenario_name(scenario)}: {exc}") from None
    archive = torques_archive(results)
    doc = document(scenario, torque_limit, results)
    doc["torques_sha256"] = hashlib.sha256(archive).hexdigest()
    return Solved(doc, results, archive, scenario)


def store(solved: Solved, window: float | None = None, out: Path | None = None) -> None:
    """Cache the document and its torque archive (the archive first: a document always names
    its own torques); with ``out``, also each kind's torque sequence as CSV and the figure
    there."""
    doc, results = solved.doc, solved.results
    if out is not None:
        for kind, b in results.items():
            write_csv(out / f"{kind}.csv", ("t", "tau_r", "tau_l"), _csv_rows(b.torques))
        plot_bound(out / "bound.png", solved.scenario, doc["torque_limit"], results["minimum_cost"])
    cache = cache_path(solved.scenario, doc["torque_limit"], window=window)
    write_atomic_bytes(torques_path(cache), solved.archive)
    write_json(cache, doc)


def compute(scenario: str | Scenario, torque_limit: float, window: float | None = None) -> dict:
    """The three bounds of (scenario, limit), by kind: the cost (over ``window`` [s], None for
    the default rule) first, whose kernel replay starts both time problems (a far better start
    than a closed loop)."""
    from wmr_gym import bounds

    task = wmr_gym.get_scenario(scenario)

    # the 2N check beside the window-doubling one where there are two cores for them
    parallel = (os.cpu_count() or 1) >= 2
    cost = bounds.minimum_cost(task, torque_limit, window=window, parallel=parallel)
    start = cost.residual.trajectory
    return {
        "minimum_time_band": bounds.minimum_time(task, torque_limit, guess=start),
        "minimum_time_exact": bounds.minimum_time(task, torque_limit, exact=True, guess=start),
        "minimum_cost": cost,
    }


def document(scenario: str | Scenario, torque_limit: float, results: dict) -> dict:
    """The ``--json`` document (and cache entry) of three bounds; a scenario of one's own is
    recorded as data (``task``)."""
    doc = {
        "scenario": scenario_name(scenario),
        "torque_limit": torque_limit,
        **{kind: results[kind].value for kind in KINDS},
        "window": results["minimum_cost"].window,
        "residuals": {kind: results[kind].residual.to_dict() for kind in KINDS},
        "convergence": {kind: results[kind].convergence for kind in KINDS},
        "intervals": {kind: results[kind].intervals for kind in KINDS},
        "seconds": {kind: results[kind].seconds for kind in KINDS},
        "settings": settings(),
    }
    if task_tag(scenario):
        doc["task"] = scenario_record(scenario)
    if not _finite(doc):
        raise InputError(
            f"bound on {scenario_name(scenario)}: a non-finite number in the result; nothing written"
        )
    return doc


def _finite(value) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def _csv_rows(torques: np.ndarray) -> list:
    rows = [[float(t), float(r), float(ll)] for t, r, ll in torques[:-1]]
    return [*rows, [float(torques[-1, 0]), "", ""]]


def plot_bound(path: Path, scenario: str | Scenario, torque_limit: float, bound) -> None:
    """The minimum-cost trajectory beside the tuned (:data:`~wmr_gym.bounds.GUESS_GAINS`) and the
    paper's backstepping gains over the bound's window: path and position error."""
    from wmr_gym import bounds

    sc = wmr_gym.get_scenario(scenario)
    runs = [("optimal open loop (bound)", bound.residual.trajectory)]
    for label, gains in (
        ("tuned backstepping", bounds.GUESS_GAINS),
        ("paper backstepping", "paper"),
    ):
        tr = wmr_gym.simulate(sc, "backstepping", gains, torque_limit=torque_limit)
        runs.append((label, tr))
    fig, (a, b) = new_figure((11, 4.5), ncols=2)
    t_ref = np.linspace(0.0, bound.window, 200)
    ref = sc.reference(t_ref)
    a.plot(ref[:, 0], ref[:, 1], "k--", lw=1, label="reference")
    for i, (label, tr) in enumerate(runs):
        keep = tr["t"] <= bound.window + 1e-12
        a.plot(tr["x"][keep], tr["y"][keep], f"C{i}", lw=1.2, label=label)
        b.plot(tr["t"][keep], np.hypot(tr["e1"], tr["e2"])[keep], f"C{i}", lw=1.2, label=label)
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_aspect("equal", adjustable="datalim")
    a.legend(fontsize=8)
    b.set_xlabel("t [s]")
    b.set_ylabel("position error e_p [m]")
    b.set_yscale("symlog", linthresh=1e-3)
    b.grid(True, alpha=0.3)
    fig.suptitle(f"{sc.name}, {torque_limit:g} N m: minimum cost over {bound.window:g} s")
    fig.tight_layout()
    save_figure(fig, path)
