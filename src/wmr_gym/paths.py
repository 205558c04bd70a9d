"""Piecewise-quintic planar curves p(t) = (x(t), y(t)): fitting them and checking them.

A curve is a :class:`Pieces`: breakpoints t_0 < ... < t_n [s] and, for each interval i, the six
power-basis coefficients of x and of y in the local time s = t - t_i (ascending powers, so
``x[i] @ s**arange(6)`` is x(t) [m]). Quintic splines with simple interior knots are C4, so the
third derivative the backstepping controller feeds forward is continuous.

This module knows nothing of the kernel: :class:`wmr_gym.references.PathReference` packs a
``Pieces`` into a parameter vector. Two fits make one:

- :func:`waypoint_pieces`: a curve through (x, y) waypoints at a nearly constant speed;
- :func:`sample_pieces`: a least-squares fit to time-stamped samples.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.interpolate import BSpline, PPoly, make_interp_spline, make_lsq_spline

from .validation import positive

DEGREE = 5
N_COEFFICIENTS = DEGREE + 1  # per coordinate per interval
# A fitted speed below this fraction of the mean speed is refused: v_r -> 0 leaves the heading
# undefined and omega_r = cross / v^2 unbounded.
MIN_SPEED_FRACTION = 0.05
# Consecutive waypoint chords turning by more than this are a cusp (the curve would reverse).
MAX_CHORD_TURN_DEG = 170.0
# from_waypoints resamples the geometric curve in pieces at most this long [m] and turning at
# most MAX_PIECE_TURN [rad]; the time-parametrised spline then keeps its speed within about 1 %
# of the requested one (see the tests for the measured spread).
DEFAULT_SPACING = 0.25
MAX_PIECE_TURN = math.radians(5.0)
MAX_PIECES_PER_SEGMENT = 400  # bounds the vector's length near a (refused) near-cusp
# from_samples: every knot interval of the least-squares spline holds at least this many samples,
# so the fit is over-determined locally (a quintic has six coefficients).
DEFAULT_KNOT_SPACING = 0.5
MIN_SAMPLES_PER_INTERVAL = N_COEFFICIENTS
MIN_SAMPLES = N_COEFFICIENTS
MIN_WAYPOINTS = 3
# Arc length by composite Gauss-Legendre quadrature over fine cells of each waypoint segment.
_FINE_CELLS = 512
_GAUSS = leggauss(4)
# Points per interval at which a curve's speed is checked.
_SPEED_CHECKS_PER_INTERVAL = 16


class Pieces(NamedTuple):
    """A piecewise-quintic curve: ``breakpoints`` (n+1,) [s], ``x`` and ``y`` (n, 6) ascending
    power-basis coefficients in t - t_i [m / s^k]."""

    breakpoints: np.ndarray
    x: np.ndarray
    y: np.ndarray


# --------------------------------------------------------------------------- evaluation


def evaluate(pieces: Pieces, t: np.ndarray, order: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The ``order``-th time derivative of (x, y) at times t [s] within [t_0, t_n] (an interval
    is extended by its own polynomial outside; :class:`PathReference` goes straight instead)."""
    t = np.asarray(t, dtype=float)
    b = pieces.breakpoints
    i = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(b) - 2)
    s = t - b[i]
    powers = np.arange(N_COEFFICIENTS)
    # d^k/ds^k s^j = j! / (j-k)! s^(j-k) for j >= k
    scale = np.array([math.perm(j, order) for j in powers], dtype=float)
    exponents = np.maximum(powers - order, 0)
    basis = scale * s[..., None] ** exponents
    return np.sum(pieces.x[i] * basis, axis=-1), np.sum(pieces.y[i] * basis, axis=-1)


def _speed_check_times(pieces: Pieces) -> np.ndarray:
    """Times [s] at which a curve's speed is checked: evenly inside every interval, both ends."""
    b = pieces.breakpoints
    fractions = np.arange(_SPEED_CHECKS_PER_INTERVAL) / _SPEED_CHECKS_PER_INTERVAL
    inner = b[:-1, None] + np.diff(b)[:, None] * fractions
    return np.append(inner.ravel(), b[-1])


def slowest_point(pieces: Pieces) -> tuple[float, float]:
    """(time [s], speed / mean speed) where the curve is slowest; the mean is weighted by time."""
    t = _speed_check_times(pieces)
    xd, yd = evaluate(pieces, t, 1)
    speed = np.hypot(xd, yd)
    mean = np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t)) / (t[-1] - t[0])  # trapezoid
    k = int(np.argmin(speed))
    return float(t[k]), (float(speed[k] / mean) if mean > 0 else 0.0)


def check_pieces(breakpoints: object, x: object, y: object) -> Pieces:
    """``Pieces`` from array-likes, ValueError naming what is wrong: at least one interval,
    finite numbers, strictly increasing breakpoints, (n, 6) coefficients of x and y."""
    b = _real_array("breakpoints", breakpoints)
    if b.ndim != 1 or b.size < 2:
        raise ValueError(f"a path needs at least 2 breakpoints (one interval), got shape {b.shape}")
    n = b.size - 1
    cx, cy = _real_array("x coefficients", x), _real_array("y coefficients", y)
    for name, c in (("x", cx), ("y", cy)):
        if c.shape != (n, N_COEFFICIENTS):
            raise ValueError(
                f"{name} coefficients must have shape ({n}, {N_COEFFICIENTS}) for {n} intervals, "
                f"got {c.shape}"
            )
    for name, values in (("breakpoint", b), ("x coefficient row", cx), ("y coefficient row", cy)):
        bad = _first_nonfinite(values)
        if bad is not None:
            raise ValueError(f"{name} {bad} is not finite: {values[bad].tolist()!r}")
    k = _first_non_increase(b)
    if k is not None:
        raise ValueError(
            f"breakpoints must increase strictly: breakpoint {k} ({float(b[k])!r} s) follows "
            f"{float(b[k - 1])!r} s"
        )
    return Pieces(b, cx, cy)


# --------------------------------------------------------------------------- input checks


def _real_array(name: str, values: object) -> np.ndarray:
    """A float64 array of real numbers (no strings, bools or ragged rows), else ValueError."""
    try:
        array = np.asarray(values)
    except ValueError as exc:  # ragged nesting
        raise ValueError(f"{name} must be a regular array of numbers: {exc}") from exc
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers, got dtype {array.dtype}")
    return array.astype(float)


def _first_nonfinite(values: np.ndarray) -> int | None:
    """Index of the first row (or entry) holding a NaN or infinity, else None."""
    bad = ~np.isfinite(values)
    if values.ndim > 1:
        bad = bad.reshape(values.shape[0], -1).any(axis=1)
    return int(np.argmax(bad)) if bad.any() else None


def _first_non_increase(values: np.ndarray) -> int | None:
    """Index k of the first entry that is not above entry k - 1, else None."""
    steps = np.diff(values)
    return int(np.argmax(steps <= 0)) + 1 if np.any(steps <= 0) else None


def _waypoint_array(points: object) -> np.ndarray:
    p = _real_array("waypoints", points)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"waypoints must be an (n, 2) array of (x, y) [m], got shape {p.shape}")
    if p.shape[0] < MIN_WAYPOINTS:
        raise ValueError(f"a path needs at least {MIN_WAYPOINTS} waypoints, got {p.shape[0]}")
    bad = _first_nonfinite(p)
    if bad is not None:
        raise ValueError(f"waypoint {bad} is not finite: {tuple(p[bad].tolist())}")
    return p


def _check_chords(p: np.ndarray) -> np.ndarray:
    """The chords between consecutive waypoints; ValueError at a repeat or a cusp."""
    chords = np.diff(p, axis=0)
    lengths = np.hypot(chords[:, 0], chords[:, 1])
    scale = max(1.0, float(np.max(np.abs(p))))
    for k, length in enumerate(lengths):
        if length <= 1e-12 * scale:  # a repeat has no direction to leave it along
            raise ValueError(f"waypoint {k + 1} repeats waypoint {k}: {tuple(p[k + 1].tolist())}")
    units = chords / lengths[:, None]
    cosines = np.clip(np.sum(units[:-1] * units[1:], axis=1), -1.0, 1.0)
    turns = np.degrees(np.arccos(cosines))
    for k, turn in enumerate(turns):
        if turn > MAX_CHORD_TURN_DEG:
            raise ValueError(
                f"the path turns back by {turn:.1f} deg at waypoint {k + 1} (a cusp); consecutive "
                f"chords may turn by at most {MAX_CHORD_TURN_DEG:g} deg"
            )
    return chords


def _sample_arrays(t: object, x: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    arrays = [_real_array(name, v) for name, v in (("t", t), ("x", x), ("y", y))]
    if any(a.ndim != 1 for a in arrays) or len({a.size for a in arrays}) != 1:
        shapes = ", ".join(str(a.shape) for a in arrays)
        raise ValueError(f"samples t, x, y must be 1-D and of one length, got shapes {shapes}")
    ts, xs, ys = arrays
    if ts.size < MIN_SAMPLES:
        raise ValueError(
            f"a path fit needs at least {MIN_SAMPLES} samples (a quintic has {N_COEFFICIENTS} "
            f"coefficients), got {ts.size}"
        )
    table = np.column_stack(arrays)
    bad = _first_nonfinite(table)
    if bad is not None:
        raise ValueError(f"sample {bad} is not finite: (t, x, y) = {tuple(table[bad].tolist())}")
    k = _first_non_increase(ts)
    if k is not None:
        raise ValueError(
            f"sample times must increase strictly: t[{k}] = {float(ts[k])!r} s follows "
            f"t[{k - 1}] = {float(ts[k - 1])!r} s"
        )
    return ts, np.column_stack([xs, ys])


def _refuse_slow(pieces: Pieces, times: np.ndarray, what: str) -> None:
    """ValueError if the fitted speed falls below MIN_SPEED_FRACTION of its mean, naming the
    ``what`` (waypoint or sample) whose time is nearest."""
    t, ratio = slowest_point(pieces)
    if ratio < MIN_SPEED_FRACTION:
        k = int(np.argmin(np.abs(times - t)))
        raise ValueError(
            f"the fitted path almost stops near {what} {k} (t = {t:.3g} s): its speed falls to "
            f"{100 * ratio:.2g} % of the mean, below {100 * MIN_SPEED_FRACTION:g} %"
        )


# --------------------------------------------------------------------------- fitting


def _to_pieces(spline: BSpline) -> Pieces:
    """The power-basis form of a 2-D quintic B-spline, without its zero-length end intervals."""
    forms = [PPoly.from_spline(BSpline(spline.t, spline.c[:, j], spline.k)) for j in range(2)]
    x = forms[0].x
    keep = np.diff(x) > 0
    breakpoints = np.append(x[:-1][keep], x[1:][keep][-1])
    # PPoly holds descending powers in rows; Pieces holds ascending powers in columns
    x_coef, y_coef = (f.c[::-1, keep].T.copy() for f in forms)
    return Pieces(breakpoints, x_coef, y_coef)


def _end_conditions(start: np.ndarray, end: np.ndarray) -> tuple[list, list]:
    """Velocity ``start`` / ``end`` and zero acceleration at the two ends."""
    zero = np.zeros(2)
    return [(1, start), (2, zero)], [(1, end), (2, zero)]


def _quintic_through(u: np.ndarray, p: np.ndarray, start: np.ndarray, end: np.ndarray) -> BSpline:
    return make_interp_spline(u, p, k=DEGREE, bc_type=_end_conditions(start, end))


def _segment_table(
    curve: BSpline, u0: float, u1: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell edges in u over [u0, u1] and, up to each edge, the curve's arc length [m] and its
    turning (integral of |curvature| ds) [rad], by composite Gauss-Legendre over fine cells."""
    edges = np.linspace(u0, u1, _FINE_CELLS + 1)
    nodes, weights = _GAUSS
    half = 0.5 * np.diff(edges)[:, None]
    u = (0.5 * (edges[:-1] + edges[1:]))[:, None] + half * nodes
    d1, d2 = curve(u, 1), curve(u, 2)
    speed = np.hypot(d1[..., 0], d1[..., 1])
    turn_rate = np.abs(d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]) / np.maximum(
        speed * speed, 1e-300
    )
    length = np.concatenate([[0.0], np.cumsum(np.sum(half * weights * speed, axis=1))])
    turning = np.concatenate([[0.0], np.cumsum(np.sum(half * weights * turn_rate, axis=1))])
    return edges, length, turning


def _resample_by_arc_length(
    p: np.ndarray, geometric: BSpline, u: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on ``geometric`` at most ``spacing`` [m] of arc and MAX_PIECE_TURN of turning
    apart, waypoints included, with their arc lengths [m] from the start and the positions of
    the waypoints among them.

    Each segment is cut into equal steps of length / spacing + turning / MAX_PIECE_TURN, so the
    points crowd where the curve bends (a hairpin's tip) rather than spreading evenly.
    """
    points, arc, where = [p[0]], [0.0], [0]
    travelled = 0.0
    for i in range(len(p) - 1):
        edges, length, turning = _segment_table(geometric, u[i], u[i + 1])
        effort = length / spacing + turning / MAX_PIECE_TURN
        pieces = min(max(1, math.ceil(effort[-1])), MAX_PIECES_PER_SEGMENT)
        # linear inversion over fine cells: the along-curve error is far below 1 um
        inner_u = np.interp(effort[-1] * np.arange(1, pieces) / pieces, effort, edges)
        points.extend(geometric(inner_u))
        points.append(p[i + 1])  # the waypoint itself, so the curve passes through it exactly
        arc.extend(travelled + np.interp(inner_u, edges, length))
        travelled += length[-1]
        arc.append(travelled)
        where.append(len(points) - 1)
    return np.array(points), np.array(arc), np.array(where)


def waypoint_pieces(points: object, speed: float, spacing: float = DEFAULT_SPACING) -> Pieces:
    """A C4 quintic curve through the (x, y) waypoints [m] at nearly constant ``speed`` [m/s],
    starting at t = 0 and leaving/arriving along the first/last chord with zero acceleration.

    Two fits: a geometric quintic through the waypoints parametrised by chord length, resampled
    densely by arc length (points at most ``spacing`` [m] and 5 deg of turning apart, waypoints
    kept), then a quintic in time through those points at t = arc length / speed. Dense
    resampling keeps the speed nearly constant, where knots at the waypoints alone (even with
    their times iterated to the arc length) leave it varying by several % inside each segment.
    """
    speed = positive("speed", speed, "m/s")
    spacing = positive("spacing", spacing, "m")
    p = _waypoint_array(points)
    chords = _check_chords(p)
    lengths = np.hypot(chords[:, 0], chords[:, 1])
    first, last = chords[0] / lengths[0], chords[-1] / lengths[-1]
    u = np.concatenate([[0.0], np.cumsum(lengths)])
    geometric = _quintic_through(u, p, first, last)  # unit tangent at both ends
    dense, arc, where = _resample_by_arc_length(p, geometric, u, spacing)
    times = arc / speed
    pieces = _to_pieces(_quintic_through(times, dense, speed * first, speed * last))
    _refuse_slow(pieces, times[where], "waypoint")
    return pieces


def _interior_knots(t: np.ndarray, spacing: float) -> np.ndarray:
    """Knots about every ``spacing`` [s] over [t_0, t_n], dropping any that would leave fewer
    than MIN_SAMPLES_PER_INTERVAL samples in an interval (sparse or uneven samples)."""
    intervals = max(1, round((t[-1] - t[0]) / spacing))
    candidates = t[0] + (t[-1] - t[0]) * np.arange(1, intervals) / intervals
    first_at = np.searchsorted(t, candidates)  # index of the first sample at or after each
    kept: list[float] = []
    last = 0  # index of the first sample of the open interval
    for c, k in zip(candidates, first_at, strict=True):
        if k - last >= MIN_SAMPLES_PER_INTERVAL and t.size - k >= MIN_SAMPLES_PER_INTERVAL:
            kept.append(float(c))
            last = k
    return np.array(kept)


def sample_pieces(
    t: object, x: object, y: object, knot_spacing: float = DEFAULT_KNOT_SPACING
) -> Pieces:
    """A least-squares quintic spline through time-stamped samples (t [s], x [m], y [m]), interior
    knots about every ``knot_spacing`` [s]; the time origin moves to t[0] (breakpoint 0 is 0)."""
    knot_spacing = positive("knot_spacing", knot_spacing, "s")
    ts, xy = _sample_arrays(t, x, y)
    local = ts - ts[0]
    inner = _interior_knots(local, knot_spacing)
    knots = np.concatenate([np.full(DEGREE + 1, 0.0), inner, np.full(DEGREE + 1, local[-1])])
    try:
        spline = make_lsq_spline(local, xy, knots, k=DEGREE)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"the samples do not determine a quintic spline fit: {exc}") from exc
    pieces = _to_pieces(spline)
    _refuse_slow(pieces, local, "sample")
    return pieces
