"""The benchmark's figures (``figures/benchmark/*.png``).

- ``{scenario}_{path,errors,velocity_errors,torques}.png``: each row's run on paper-origin and
  paper-offset at 0.3 N m, one panel per row on shared axes (the paper's figures 4-14 side by
  side). The time axes show the first second, where the transient is, with the whole 20 s in an
  inset.
- ``pareto.png``: every NSGA-II candidate re-scored on paper-origin, tracking settling time
  against energy, the non-dominated front, the other rows' designs and the bound's minimum time.
- ``convergence.png``: best cost against evaluations for CMA-ES, GA and random search, median and
  range over seeds.
- ``mismatch.png``: held-out ITAE against the size of a model mismatch for the nominal, robust
  and paper gains (as ``python -m tune robustness``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

import wmr_gym
from wmr_gym.controllers import CONTROLLERS
from wmr_gym.simulation import Trajectory

from ...report.figures import new_figure, save_figure
from ...search.pareto import non_dominated
from ..robustness import MISMATCH_SIZES, plot_sweep
from . import plan
from .rows import OPTIMIZER_NAMES, Row

TRANSIENT = 1.0  # s: the main time axis; the inset shows the whole run
QUANTITIES = {
    "errors": (("e1", "e1 [m]"), ("e2", "e2 [m]"), ("e3", "e3 [rad]")),
    "velocity_errors": (("z1", "z1 [m/s]"), ("z2", "z2 [rad/s]")),
    "torques": (("tau_r", "tau_R [N m]"), ("tau_l", "tau_L [N m]")),
}


def _grid(n: int) -> tuple[int, int]:
    cols = min(4, n)
    return math.ceil(n / cols), cols


def _panels(n: int, size: tuple[float, float], share: bool):
    """``n`` panels in a grid; ``share``: one time axis for all (each keeps its own y range, so
    that a large error in one row does not flatten the others)."""
    rows, cols = _grid(n)
    fig, _ = new_figure((size[0] * cols, size[1] * rows))
    fig.clear()
    axes = fig.subplots(rows, cols, squeeze=False, sharex=share).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes[:n]


def plot_paths(path: str | os.PathLike, scenario: str, runs: Sequence[tuple[Row, Trajectory]]):
    """One panel per row: the path of the centre of mass against the reference."""
    fig, axes = _panels(len(runs), (3.4, 3.2), share=False)
    sc = wmr_gym.get_scenario(scenario)
    ref = sc.reference(np.linspace(0.0, sc.duration, 400))
    for ax, (row, traj) in zip(axes, runs, strict=True):
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8)
        ax.plot(traj["x"], traj["y"], lw=1.1)
        ax.plot(traj["x"][:1], traj["y"][:1], "o", ms=3)
        ax.set_title(_title(row, traj), fontsize=7)
        ax.set_aspect("equal", adjustable="datalim")
    fig.supxlabel("x [m]")
    fig.supylabel("y [m]")
    fig.suptitle(f"{scenario}, 0.3 N m: path (dashed: reference)")
    fig.tight_layout()
    save_figure(fig, path)


def _title(row: Row, traj: Trajectory) -> str:
    return row.label + (" - DIVERGED" if traj.diverged else "")


def plot_series(
    path: str | os.PathLike, scenario: str, quantity: str, runs: Sequence[tuple[Row, Trajectory]]
) -> None:
    """One panel per row: the quantity's columns over the first ``TRANSIENT`` s, the whole run in
    an inset."""
    fig, axes = _panels(len(runs), (3.4, 2.6), share=True)
    for ax, (row, traj) in zip(axes, runs, strict=True):
        t = traj["t"]
        early = t <= TRANSIENT
        inset = ax.inset_axes([0.58, 0.58, 0.4, 0.38])
        for name, label in QUANTITIES[quantity]:
            values = traj[name]
            ax.plot(t[early], values[early], lw=1, label=label)
            inset.plot(t, values, lw=0.6)
        inset.tick_params(labelsize=5)
        inset.set_title(f"0-{traj.duration:g} s", fontsize=5, pad=1)
        ax.set_title(_title(row, traj), fontsize=7)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=6, loc="lower left")
    fig.supxlabel(f"t [s] (first {TRANSIENT:g} s; inset: the whole run)")
    fig.suptitle(f"{scenario}, 0.3 N m: {quantity.replace('_', ' ')}")
    fig.tight_layout()
    save_figure(fig, path)


def plot_pareto(
    path: str | os.PathLike,
    candidates: Mapping[str, dict],
    designs: Mapping[str, Sequence[tuple[str, float, float]]],
    bound_time: float | None,
) -> None:
    """Per controller: every NSGA-II candidate's (tracking settling time, energy) on
    paper-origin at 0.3 N m, their non-dominated front, the other designs and the bound."""
    fig, axes = new_figure((10.0, 4.2), ncols=len(candidates))
    for ax, (controller, points) in zip(np.atleast_1d(axes), candidates.items(), strict=True):
        xy = np.column_stack([points["settling_time_tracking"], points["energy"]])
        ok = ~np.asarray(points["diverged"], dtype=bool) & np.all(np.isfinite(xy), axis=1)
        xy = xy[ok]
        ax.scatter(xy[:, 0], xy[:, 1], s=3, c="0.75", label="NSGA-II candidates")
        front = xy[non_dominated(xy)]
        order = np.argsort(front[:, 0])
        ax.plot(front[order, 0], front[order, 1], "-", lw=1.2, label="non-dominated")
        for k, (label, x, y) in enumerate(designs.get(controller, ())):
            ax.scatter([x], [y], s=40, marker="*^sDvP<>"[k % 8], label=label, zorder=3)
        if bound_time is not None:
            ax.axvline(bound_time, color="k", ls=":", lw=1, label="bound: minimum time")
        ax.set_xscale("log")
        _style(ax, "tracking settling time [s]", "energy [N^2 m^2 s]",
               f"{controller}, paper-origin, 0.3 N m", legend=6)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path)


def _style(ax, xlabel: str, ylabel: str, title: str, *, legend: int) -> None:
    """A log cost axis, labels, a title, a grid and the legend of one panel."""
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=legend)


def plot_convergence(path: str | os.PathLike, rows: Sequence[Row]) -> None:
    """Per controller, the best cost so far against evaluations: median over seeds and the
    range (shaded) for each optimiser at equal budget."""
    fig, axes = new_figure((10.0, 4.0), ncols=len(CONTROLLERS))
    for ax, controller in zip(axes, CONTROLLERS, strict=True):
        for row in rows:
            if row.key != f"{controller}-{row.optimizer}" or row.optimizer not in plan.OPTIMIZERS:
                continue  # only the equal-budget, multi-seed search rows
            evals = np.array([h["evaluations"] for h in row.histories[0]])
            n = min(len(h) for h in row.histories)
            best = np.array([[h[i]["best_cost"] for i in range(n)] for h in row.histories])
            (line,) = ax.plot(
                evals[:n], np.median(best, axis=0), label=OPTIMIZER_NAMES[row.optimizer]
            )
            ax.fill_between(
                evals[:n], best.min(axis=0), best.max(axis=0), color=line.get_color(), alpha=0.2
            )
        _style(ax, "evaluations", "best cost so far",
               f"{controller}: median and range over seeds", legend=8)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path)


def plot_mismatch(path: Path, sweeps: dict, limit: str) -> None:
    """The mismatch sweep of :func:`~tune.studies.robustness.plot_sweep`; ``limit`` the torque
    limit's text (``SearchConfig.limit_text``)."""
    plot_sweep(path, MISMATCH_SIZES, sweeps, "mismatch", "mismatch size s", limit)
