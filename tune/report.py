"""Outputs of a search: tables, CSV files and figures (matplotlib's Agg backend), all written
atomically (a temporary file beside the target, then ``os.replace``)."""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Sequence

import numpy as np

from wmr_gym.atomic import write_atomic_text, write_atomic_with

HISTORY_COLUMNS = (
    "generation",
    "evaluations",
    "best_cost",
    "generation_best_cost",
    "median_cost",
    "wall_time_s",
)

# (metric key, column header, format) of the comparison tables.
TABLE_METRICS = (
    ("settling_time_tracking", "settle track [s]", "{:.3f}"),
    ("settling_time_velocity", "settle vel [s]", "{:.3f}"),
    ("peak_torque", "peak tau [N m]", "{:.3f}"),
    ("itae_position", "ITAE pos [m s^2]", "{:.4g}"),
    ("itae_heading", "ITAE head [rad s^2]", "{:.4g}"),
    ("energy", "energy [N^2 m^2 s]", "{:.4g}"),
    ("cost", "cost", "{:.4g}"),
)


def write_json(path: str | os.PathLike, doc: dict) -> None:
    """Write a JSON document atomically, indented; ValueError (before anything is written) if it
    holds a non-finite number, which JSON cannot."""
    text = json.dumps(doc, indent=2, allow_nan=False) + "\n"
    write_atomic_text(path, lambda f: f.write(text))


def write_csv(path: str | os.PathLike, header: Sequence[str], rows: Sequence[Sequence]) -> None:
    """Write a CSV file with a header line, atomically; floats with 17 significant digits."""

    def fmt(v):
        return f"{v:.17g}" if isinstance(v, float) else v

    def write(f):
        w = csv.writer(f)
        w.writerow(header)
        for row in rows:
            w.writerow([fmt(v) for v in row])

    write_atomic_text(path, write)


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
    ax.set_ylabel("cost (mean over scenarios)")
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


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Indices of the rows of (n, m) ``points`` that no other row dominates (minimisation), in
    their original order; of identical rows only the first is kept."""
    points = np.asarray(points, dtype=float)
    keep = []
    for i, p in enumerate(points):
        dominated = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        duplicate = any(np.array_equal(points[j], p) for j in keep)
        if not dominated and not duplicate:
            keep.append(i)
    return np.array(keep, dtype=int)


def metrics_table(rows: Sequence[tuple[str, str, dict]], extra: Sequence[tuple] = ()) -> str:
    """A plain-text table of ``(label, scenario, {metric: value})`` rows (TABLE_METRICS columns,
    then the ``extra`` ones in the same (key, header, format) form; a diverged run is marked, a
    value None, not finite or missing shows as ``-``)."""
    columns = (*TABLE_METRICS, *extra)
    header = ["gains", "scenario", *(h for _, h, _ in columns)]
    body = []
    for label, scenario, m in rows:
        cells = [label, scenario + (" (diverged)" if m.get("diverged") else "")]
        cells += ["-" if m.get(key) is None else fmt.format(m[key]) for key, _, fmt in columns]
        body.append(cells)
    return text_table(header, body, left=2)


def gains_table(rows: Sequence[tuple[str, dict]]) -> str:
    """A plain-text table of ``(label, {gain: value})`` rows, one column per gain."""
    names = list(rows[0][1])
    header = ["gains", *names]
    body = [[label, *(f"{g[n]:.4g}" for n in names)] for label, g in rows]
    return text_table(header, body, left=1)


def text_table(header: Sequence[str], body: Sequence[Sequence[str]], left: int = 1) -> str:
    """Aligned plain-text columns: the first ``left`` left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]

    def line(cells):
        return "  ".join(
            c.ljust(w) if i < left else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return "\n".join([line(header), "  ".join("-" * w for w in widths), *map(line, body)])


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
