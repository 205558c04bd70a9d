"""Two-objective fronts: the non-dominated points of a set (the NSGA-II search's front) and the
knee of a front (the benchmark's NSGA-II row)."""

from __future__ import annotations

import numpy as np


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
