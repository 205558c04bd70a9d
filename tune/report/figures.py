"""Figures of a search (matplotlib's Agg backend, outside pyplot's global state where it can),
saved atomically as PNG."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from wmr_gym.atomic import write_atomic_with


def pyplot():
    """matplotlib's pyplot on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(figsize: tuple[float, float], ncols: int = 1):
    """A matplotlib Figure (outside pyplot's global state) with ``ncols`` Axes side by side:
    ``(fig, ax)`` for one, ``(fig, axes)`` for several."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(1, ncols)


def save_figure(fig, path: str | os.PathLike) -> None:
    """Save ``fig`` as PNG atomically and close it."""
    try:
        write_atomic_with(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    finally:
        if fig.canvas.manager is not None:  # a pyplot figure
            pyplot().close(fig)


def plot_convergence(
    path: str | os.PathLike,
    history: Sequence[dict],
    *,
    hand_tuned_cost: float,
    title: str,
    cost_label: str = "cost (mean over scenarios)",
) -> None:
    """convergence.png: best-so-far and per-generation median cost against evaluations (log
    cost axis), with the hand-tuned gains' cost as a dashed line."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    evals = [h["evaluations"] for h in history]
    ax.plot(evals, [h["best_cost"] for h in history], label="best so far", lw=2)
    ax.plot(evals, [h["median_cost"] for h in history], label="generation median", lw=1, alpha=0.7)
    ax.axhline(hand_tuned_cost, color="k", ls="--", lw=1, label="hand-tuned (paper)")
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel(cost_label)
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_pareto(
    path: str | os.PathLike,
    objectives: np.ndarray,
    front: np.ndarray,
    *,
    hand_tuned: np.ndarray,
    title: str,
) -> None:
    """pareto.png: every evaluated candidate's (tracking, energy) cost parts, the non-dominated
    front over all of them, and the hand-tuned gains' point (log axes)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ax.scatter(objectives[:, 0], objectives[:, 1], s=4, c="0.7", label="evaluated")
    order = np.argsort(front[:, 0])
    ax.plot(front[order, 0], front[order, 1], "o-", ms=3, lw=1, label="Pareto front")
    ax.scatter(
        [hand_tuned[0]], [hand_tuned[1]], marker="*", s=120, c="k", label="hand-tuned (paper)"
    )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tracking cost: w_p ITAE_pos + w_h ITAE_head")
    ax.set_ylabel("energy cost: w_e energy")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
