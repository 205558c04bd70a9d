"""Analytic reference trajectories for the tracked point (docs/model.md).

A reference is a planar curve p_r(t) = (x_r(t), y_r(t)) followed by a virtual unicycle: its heading
theta_r is the tangent direction, v_r = |p_r_dot| > 0 and omega_r = theta_r_dot. Each kind supplies
p_r and its first three time derivatives in closed form; one conversion turns them into
(x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot). The compiled kernel reads a reference as an
integer kind and a float64 parameter vector.

The analytic kinds fit in N_REFERENCE_PARAMS numbers; a :class:`PathReference` (a piecewise quintic
fitted to waypoints or samples, :mod:`wmr_gym.paths`) needs a longer vector, and
:func:`reference_rows` pads a batch's vectors to its widest.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .angles import angle_of
from .jit import jit
from .layouts import index_table
from .params import RobotParams
from .paths import (
    DEFAULT_KNOT_SPACING,
    DEFAULT_SPACING,
    MIN_SPEED_FRACTION,
    N_COEFFICIENTS,
    Pieces,
    check_pieces,
    sample_pieces,
    slowest_point,
    waypoint_pieces,
)
from .validation import finite, finite_vector, positive

LINE, CIRCLE, FIGURE_EIGHT, SINUSOID, PATH = 0, 1, 2, 3, 4
REFERENCE_KINDS = {
    "line": LINE,
    "circle": CIRCLE,
    "figure-eight": FIGURE_EIGHT,
    "sinusoid": SINUSOID,
    "path": PATH,
}
N_REFERENCE_PARAMS = 8  # the analytic kinds' width, and the least width of a row
# Each kind's parameter vector (zero-padded to N_REFERENCE_PARAMS); rates in rad/s, phase in rad.
LINE_PARAM = index_table("LineParam", ("x0", "y0", "vx", "vy"))
CIRCLE_PARAM = index_table("CircleParam", ("cx", "cy", "radius", "rate", "phase"))
FIGURE_EIGHT_PARAM = index_table("FigureEightParam", ("cx", "cy", "ax", "ay", "rate"))
SINUSOID_PARAM = index_table("SinusoidParam", ("x0", "y0", "vx", "amplitude", "rate"))
REFERENCE_STATE_NAMES = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "v_r_dot", "omega_r_dot")
# A path's vector, 2 + 13 n numbers for n intervals: [n, t_0 .. t_n, then per interval i the six
# ascending power-basis coefficients of x in (t - t_i), then the six of y]; zero padding after.
PATH_HEADER = 1  # the interval count n, stored as a float
PATH_STRIDE = 2 * N_COEFFICIENTS  # numbers per interval


def path_vector_size(n_intervals: int) -> int:
    """Length of the parameter vector of a path of ``n_intervals`` intervals."""
    return PATH_HEADER + n_intervals + 1 + PATH_STRIDE * n_intervals


@jit
def _quintic(p, base, s):
    """A quintic with ascending coefficients p[base : base + 6] and its first three derivatives
    at s, by Horner's rule."""
    c0, c1, c2 = p[base], p[base + 1], p[base + 2]
    c3, c4, c5 = p[base + 3], p[base + 4], p[base + 5]
    value = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    d1 = c1 + s * (2.0 * c2 + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))
    d2 = 2.0 * c2 + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))
    d3 = 6.0 * c3 + s * (24.0 * c4 + s * 60.0 * c5)
    return value, d1, d2, d3


@jit
def _path_interval(p, n, t):
    """The interval i with t_i <= t < t_(i+1) by bisection, clamped to [0, n - 1]."""
    lo, hi = 0, n - 1
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if p[PATH_HEADER + mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@jit
def _path_curve(p, t):
    """p_r(t) and three derivatives of a path (layout above). Before t_0 and after t_n the path
    goes straight on along its end tangent at its end velocity, with zero acceleration and jerk,
    so v_r never vanishes; NaN if the vector is malformed (the kernel reports divergence)."""
    n = int(p[0])
    if n < 1 or PATH_HEADER + n + 1 + PATH_STRIDE * n > p.shape[0]:  # path_vector_size(n)
        nan = math.nan
        return nan, nan, nan, nan, nan, nan, nan, nan
    t_first, t_last = p[PATH_HEADER], p[PATH_HEADER + n]
    i = _path_interval(p, n, t)
    s = t - p[PATH_HEADER + i]
    beyond = 0.0
    if t < t_first:
        s, beyond = 0.0, t - t_first
    elif t > t_last:
        s, beyond = t_last - p[PATH_HEADER + i], t - t_last
    base = PATH_HEADER + n + 1 + PATH_STRIDE * i
    x, xd, xdd, xddd = _quintic(p, base, s)
    y, yd, ydd, yddd = _quintic(p, base + N_COEFFICIENTS, s)
    if beyond != 0.0:
        return x + xd * beyond, y + yd * beyond, xd, yd, 0.0, 0.0, 0.0, 0.0
    return x, y, xd, yd, xdd, ydd, xddd, yddd


@jit
def _curve(kind, p, t):
    """p_r(t) and its first three derivatives: (x, y, x', y', x'', y'', x''', y''');
    NaN for an unknown kind, which the kernel reports as divergence (Python callers are stopped
    earlier by :func:`reference_kind`)."""
    if kind == LINE:
        x0, y0, vx, vy = p[LINE_PARAM.x0], p[LINE_PARAM.y0], p[LINE_PARAM.vx], p[LINE_PARAM.vy]
        return x0 + vx * t, y0 + vy * t, vx, vy, 0.0, 0.0, 0.0, 0.0
    if kind == CIRCLE:
        R, w = p[CIRCLE_PARAM.radius], p[CIRCLE_PARAM.rate]
        ph = p[CIRCLE_PARAM.phase] + w * t
        c, s = math.cos(ph), math.sin(ph)
        w2 = w * w
        return (
            p[CIRCLE_PARAM.cx] + R * c,
            p[CIRCLE_PARAM.cy] + R * s,
            -R * w * s,
            R * w * c,
            -R * w2 * c,
            -R * w2 * s,
            R * w2 * w * s,
            -R * w2 * w * c,
        )
    if kind == FIGURE_EIGHT:  # x:y = 1:2 Lissajous
        ax, ay = p[FIGURE_EIGHT_PARAM.ax], p[FIGURE_EIGHT_PARAM.ay]
        w = p[FIGURE_EIGHT_PARAM.rate]
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(2.0 * w * t), math.cos(2.0 * w * t)
        return (
            p[FIGURE_EIGHT_PARAM.cx] + ax * s1,
            p[FIGURE_EIGHT_PARAM.cy] + ay * s2,
            ax * w * c1,
            2.0 * ay * w * c2,
            -ax * w * w * s1,
            -4.0 * ay * w * w * s2,
            -ax * w**3 * c1,
            -8.0 * ay * w**3 * c2,
        )
    if kind == SINUSOID:  # advancing along +x
        vx, A, w = p[SINUSOID_PARAM.vx], p[SINUSOID_PARAM.amplitude], p[SINUSOID_PARAM.rate]
        s1, c1 = math.sin(w * t), math.cos(w * t)
        return (
            p[SINUSOID_PARAM.x0] + vx * t,
            p[SINUSOID_PARAM.y0] + A * s1,
            vx,
            A * w * c1,
            0.0,
            -A * w * w * s1,
            0.0,
            -A * w**3 * c1,
        )
    if kind == PATH:
        return _path_curve(p, t)
    nan = math.nan
    return nan, nan, nan, nan, nan, nan, nan, nan


@jit
def reference_frame(kind, p, t):
    """(x_r, y_r, cos theta_r, sin theta_r, v_r, omega_r, v_r_dot, omega_r_dot) at time t [s].

    The heading comes as its unit tangent, which the kernel uses without any trigonometry.
    """
    x, y, xd, yd, xdd, ydd, xddd, yddd = _curve(kind, p, t)
    v2 = xd * xd + yd * yd
    v = math.sqrt(v2)
    cross = xd * ydd - yd * xdd
    dot = xd * xdd + yd * ydd
    omega = cross / v2  # curvature times speed
    v_dot = dot / v
    omega_dot = (xd * yddd - yd * xddd) / v2 - 2.0 * cross * dot / (v2 * v2)
    return x, y, xd / v, yd / v, v, omega, v_dot, omega_dot


@jit
def reference_state(kind, p, t):
    """(x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot) at time t [s], theta_r in (-pi, pi]."""
    x, y, c, s, v, omega, v_dot, omega_dot = reference_frame(kind, p, t)
    return x, y, angle_of(s, c), v, omega, v_dot, omega_dot


@jit
def _reference_table(kind, p, t):
    out = np.empty((t.shape[0], len(REFERENCE_STATE_NAMES)))
    for i in range(t.shape[0]):
        out[i, :] = reference_state(kind, p, t[i])
    return out


def reference_kind(reference: object) -> int:
    """The kernel kind of ``reference``; ValueError unless it is a Reference of a known kind."""
    kind = getattr(reference, "kind", None)
    if not isinstance(reference, Reference) or kind not in REFERENCE_KINDS.values():
        allowed = ", ".join(f"{k} ({name})" for name, k in REFERENCE_KINDS.items())
        raise ValueError(
            f"unknown reference kind {kind!r} of {type(reference).__name__}; a reference must be "
            f"a Reference subclass whose kind is one of {allowed}"
        )
    return kind


def reference_rows(references: Sequence[Reference]) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's view of a batch of references: kinds (B,) int64 and parameter rows (B, W)
    float64, each vector zero-padded to the widest (W >= N_REFERENCE_PARAMS); ValueError for a
    reference of unknown kind."""
    kinds = np.array([reference_kind(r) for r in references], dtype=np.int64)
    vectors = [r.to_array() for r in references]
    width = max([N_REFERENCE_PARAMS, *(v.size for v in vectors)])
    rows = np.zeros((len(vectors), width))
    for row, vector in zip(rows, vectors, strict=True):
        row[: vector.size] = vector
    return kinds, rows


def feedforward_torques(
    reference: Reference, params: RobotParams, t: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(tau_R, tau_L) [N m] that make the robot of ``params`` follow ``reference`` exactly at
    times t [s]: eq. (9) (:func:`wmr_gym.dynamics.velocity_rate`) solved for the torques with
    v = v_r, omega = omega_r, v_dot = v_r_dot and omega_dot = omega_r_dot."""
    if not isinstance(params, RobotParams):
        raise TypeError(f"params must be a RobotParams, got {params!r}")
    table = np.atleast_2d(reference(t))
    v, omega = table[:, 3], table[:, 4]
    v_dot, omega_dot = table[:, 5], table[:, 6]
    # v_dot = a omega^2 + v_gain u1 and omega_dot = -coriolis v omega + omega_gain u2
    u1 = (v_dot - params.com_offset * omega * omega) / params.v_gain  # tau_R + tau_L
    u2 = (omega_dot + params.coriolis * v * omega) / params.omega_gain  # tau_R - tau_L
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2)


@dataclass(frozen=True)
class Reference:
    """Base of the analytic references: a kernel kind (one of ``REFERENCE_KINDS``) and a
    parameter vector. A subclass sets ``kind`` and implements ``params``."""

    kind = -1

    def params(self) -> np.ndarray:
        raise NotImplementedError

    def to_array(self) -> np.ndarray:
        """The parameter vector zero-padded to at least N_REFERENCE_PARAMS (a path's is longer)."""
        p = self.params()
        out = np.zeros(max(N_REFERENCE_PARAMS, p.size))
        out[: p.size] = p
        return out

    def __call__(self, t: float | np.ndarray) -> np.ndarray:
        """Reference at time(s) t [s]: rows of (x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot)."""
        ts = np.atleast_1d(np.asarray(t, dtype=float))
        table = _reference_table(reference_kind(self), self.to_array(), ts)
        return table[0] if np.ndim(t) == 0 else table


def _pack(table: tuple, **values: float) -> np.ndarray:
    """A kind's parameter vector in the order of its table."""
    return np.array([values[name] for name in table._fields], dtype=float)


def _require_positive(**values: float) -> None:
    for name, value in values.items():
        positive(name, value)


def _require_finite(**values: float) -> None:
    for name, value in values.items():
        finite(name, value)


def _require_point(**points: tuple[float, float]) -> None:
    """Each point [m] is 2 finite numbers (a NaN there makes every observation and reward NaN)."""
    for name, point in points.items():
        finite_vector(name, point, 2, "numbers (x, y) [m]")


def _require_finite_params(reference: Reference) -> None:
    """The kernel's parameter vector is finite: finite fields can still overflow in it (a rate
    speed / radius or 2 pi / period of a tiny radius or period)."""
    vector = reference.params()
    if not np.all(np.isfinite(vector)):
        table = {
            LINE: LINE_PARAM,
            CIRCLE: CIRCLE_PARAM,
            FIGURE_EIGHT: FIGURE_EIGHT_PARAM,
            SINUSOID: SINUSOID_PARAM,
        }[reference.kind]
        i = int(np.argmin(np.isfinite(vector)))
        raise ValueError(
            f"{type(reference).__name__}'s kernel parameter {table._fields[i]} is "
            f"{float(vector[i])!r}, not finite: its fields are out of range"
        )


@dataclass(frozen=True)
class LineReference(Reference):
    """Straight line through ``start`` [m] at ``heading`` [rad], travelled at ``speed`` [m/s].

    The paper's reference (sec. 5): heading 45 deg, speed 1.4 m/s, from the origin at t = 0.
    """

    heading: float = math.pi / 4
    speed: float = 1.4
    start: tuple[float, float] = (0.0, 0.0)
    kind = LINE

    def __post_init__(self) -> None:
        _require_finite(heading=self.heading)
        _require_positive(speed=self.speed)
        _require_point(start=self.start)
        _require_finite_params(self)

    def params(self) -> np.ndarray:
        vx, vy = self.speed * math.cos(self.heading), self.speed * math.sin(self.heading)
        return _pack(LINE_PARAM, x0=self.start[0], y0=self.start[1], vx=vx, vy=vy)


@dataclass(frozen=True)
class CircleReference(Reference):
    """Circle of ``radius`` [m] about ``center`` [m] at ``speed`` [m/s], counter-clockwise if
    ``speed`` > 0 and clockwise if < 0, starting at polar angle ``phase`` [rad]."""

    radius: float = 2.0
    speed: float = 1.0
    center: tuple[float, float] = (0.0, 0.0)
    phase: float = -math.pi / 2
    kind = CIRCLE

    def __post_init__(self) -> None:
        _require_finite(speed=self.speed, phase=self.phase)
        _require_positive(radius=self.radius, abs_speed=abs(self.speed))
        _require_point(center=self.center)
        _require_finite_params(self)

    def params(self) -> np.ndarray:
        rate = self.speed / self.radius
        return _pack(
            CIRCLE_PARAM,
            cx=self.center[0],
            cy=self.center[1],
            radius=self.radius,
            rate=rate,
            phase=self.phase,
        )


@dataclass(frozen=True)
class FigureEightReference(Reference):
    """Lissajous figure-eight x = cx + A_x sin(w t), y = cy + A_y sin(2 w t), period 2 pi / w [s].

    Its speed never vanishes (x' and y' have no common zero), so theta_r is always defined.
    """

    amplitude_x: float = 3.0
    amplitude_y: float = 1.5
    period: float = 20.0
    center: tuple[float, float] = (0.0, 0.0)
    kind = FIGURE_EIGHT

    def __post_init__(self) -> None:
        _require_positive(
            amplitude_x=self.amplitude_x, amplitude_y=self.amplitude_y, period=self.period
        )
        _require_point(center=self.center)
        _require_finite_params(self)

    def params(self) -> np.ndarray:
        w = 2 * math.pi / self.period
        return _pack(
            FIGURE_EIGHT_PARAM,
            cx=self.center[0],
            cy=self.center[1],
            ax=self.amplitude_x,
            ay=self.amplitude_y,
            rate=w,
        )


@dataclass(frozen=True)
class SinusoidReference(Reference):
    """y = y0 + A sin(w t) while x advances at ``forward_speed`` [m/s]; w = 2 pi / period [1/s]."""

    forward_speed: float = 1.0
    amplitude: float = 1.0
    period: float = 10.0
    start: tuple[float, float] = (0.0, 0.0)
    kind = SINUSOID

    def __post_init__(self) -> None:
        _require_positive(
            forward_speed=self.forward_speed, amplitude=self.amplitude, period=self.period
        )
        _require_point(start=self.start)
        _require_finite_params(self)

    def params(self) -> np.ndarray:
        w = 2 * math.pi / self.period
        return _pack(
            SINUSOID_PARAM,
            x0=self.start[0],
            y0=self.start[1],
            vx=self.forward_speed,
            amplitude=self.amplitude,
            rate=w,
        )


def _float_rows(values: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(c) for c in row) for row in values)


@dataclass(frozen=True, repr=False)
class PathReference(Reference):
    """A piecewise-quintic curve p_r(t) (:mod:`wmr_gym.paths`): ``breakpoints`` t_0 < ... < t_n
    [s] and, per interval i, the six ascending power-basis coefficients of x and of y in
    (t - t_i) [m / s^k]. Build one with :meth:`from_waypoints` or :meth:`from_samples`.

    Before t_0 and after t_n the reference goes straight on along its end tangent at its end
    velocity (zero acceleration and jerk), so v_r never vanishes; omega_r and the accelerations
    jump to 0 there unless the curve ends straight (a waypoint curve ends with zero acceleration,
    so only omega_r_dot jumps). Fields are tuples of floats, so a path compares, hashes and
    pickles by value; :meth:`to_dict` records it as JSON-able data. The constructor takes
    array-likes and stores them as tuples of floats.
    """

    breakpoints: tuple[float, ...]
    x_coefficients: tuple[tuple[float, ...], ...]
    y_coefficients: tuple[tuple[float, ...], ...]
    kind = PATH

    def __post_init__(self) -> None:
        pieces = check_pieces(self.breakpoints, self.x_coefficients, self.y_coefficients)
        object.__setattr__(self, "breakpoints", tuple(float(b) for b in pieces.breakpoints))
        object.__setattr__(self, "x_coefficients", _float_rows(pieces.x))
        object.__setattr__(self, "y_coefficients", _float_rows(pieces.y))
        t, ratio = slowest_point(pieces)
        if ratio < MIN_SPEED_FRACTION:  # the fits name a waypoint or sample before this
            raise ValueError(
                f"the path almost stops at t = {t:.6g} s: its speed falls to {100 * ratio:.2g} % "
                f"of the mean, below {100 * MIN_SPEED_FRACTION:g} %"
            )

    @classmethod
    def from_pieces(cls, pieces: Pieces) -> PathReference:
        """A path from a :class:`wmr_gym.paths.Pieces`."""
        return cls(pieces.breakpoints, pieces.x, pieces.y)

    @classmethod
    def from_waypoints(
        cls,
        points: Sequence[Sequence[float]] | np.ndarray,
        speed: float,
        *,
        spacing: float = DEFAULT_SPACING,
    ) -> PathReference:
        """A smooth curve through the (x, y) waypoints [m] (at least 3) at nearly constant
        ``speed`` [m/s], from t = 0; it leaves along the first chord and arrives along the last
        at ``speed`` with zero acceleration.

        The speed is made nearly constant by dense resampling by arc length: a chord-length
        quintic through the waypoints is cut into pieces of at most ``spacing`` [m] and 5 deg of
        turning (waypoints kept) and a quintic spline in time passes through the cut points at
        t = arc length / speed (:func:`wmr_gym.paths.waypoint_pieces`); the measured speed stays
        within 0.4 % of ``speed`` even round a 169 deg hairpin.
        ValueError naming the waypoint for a non-finite or repeated waypoint, a cusp (chords
        turning by more than 170 deg) or a fit whose speed falls below 5 % of its mean.
        """
        return cls.from_pieces(waypoint_pieces(points, speed, spacing))

    @classmethod
    def from_samples(
        cls,
        t: Sequence[float] | np.ndarray,
        x: Sequence[float] | np.ndarray,
        y: Sequence[float] | np.ndarray,
        *,
        knot_spacing: float = DEFAULT_KNOT_SPACING,
    ) -> PathReference:
        """A least-squares quintic spline through time-stamped samples (t [s], x [m], y [m]), at
        least 6, t strictly increasing: a planner's output or a logged run. Interior knots sit
        about every ``knot_spacing`` [s], fewer where an interval would hold under 6 samples.
        The path's time origin is the first sample: its t = 0 is t[0].

        ValueError naming the sample for a non-finite value, a non-increasing t or a fit whose
        speed falls below 5 % of its mean (the samples stop or reverse).
        """
        return cls.from_pieces(sample_pieces(t, x, y, knot_spacing))

    @property
    def pieces(self) -> Pieces:
        """The curve as :class:`wmr_gym.paths.Pieces` arrays."""
        return Pieces(
            np.array(self.breakpoints), np.array(self.x_coefficients), np.array(self.y_coefficients)
        )

    @property
    def n_intervals(self) -> int:
        return len(self.breakpoints) - 1

    @property
    def duration(self) -> float:
        """t_n - t_0 [s], the span the curve covers before it goes straight on."""
        return self.breakpoints[-1] - self.breakpoints[0]

    def params(self) -> np.ndarray:
        n = self.n_intervals
        coefficients = np.hstack([self.x_coefficients, self.y_coefficients])
        return np.concatenate([[float(n)], self.breakpoints, coefficients.ravel()])

    def to_dict(self) -> dict[str, Any]:
        """JSON-able data (plain lists of floats) that :meth:`from_dict` rebuilds bit for bit."""
        return {
            "kind": "path",
            "breakpoints": list(self.breakpoints),
            "x_coefficients": [list(row) for row in self.x_coefficients],
            "y_coefficients": [list(row) for row in self.y_coefficients],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PathReference:
        """The path :meth:`to_dict` recorded, with or without its ``"kind"`` (a caller that
        dispatches on the kind may strip it); ValueError for other data."""
        keys = {"breakpoints", "x_coefficients", "y_coefficients"}
        if (
            not isinstance(data, Mapping)
            or set(data) - {"kind"} != keys
            or data.get("kind", "path") != "path"
        ):
            raise ValueError(
                f"a path record is a mapping with keys {sorted(keys)} (and optionally kind "
                f"'path'), got {data!r}"
            )
        try:
            return cls(data["breakpoints"], data["x_coefficients"], data["y_coefficients"])
        except ValueError as exc:
            raise ValueError(f"bad path record: {exc}") from exc

    def peak_feedforward_torque(self, params: RobotParams, step: float = 0.01) -> float:
        """The largest |tau_R| or |tau_L| [N m] of :func:`feedforward_torques` over [t_0, t_n],
        sampled every ``step`` [s] and at t_n (beyond, the path is straight at constant speed and
        needs no torque)."""
        step = positive("step", step, "s")
        t0, t1 = self.breakpoints[0], self.breakpoints[-1]
        times = np.append(np.arange(t0, t1, step), t1)
        tau_r, tau_l = feedforward_torques(self, params, times)
        return float(max(np.max(np.abs(tau_r)), np.max(np.abs(tau_l))))

    def __repr__(self) -> str:
        start = (self.x_coefficients[0][0], self.y_coefficients[0][0])
        return (
            f"PathReference({self.n_intervals} intervals, {self.duration:.6g} s, "
            f"from ({start[0]:.6g}, {start[1]:.6g}) m)"
        )
