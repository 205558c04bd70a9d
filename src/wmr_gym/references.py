"""Analytic reference trajectories for the tracked point (docs/model.md).

A reference is a planar curve p_r(t) = (x_r(t), y_r(t)) followed by a virtual unicycle: its heading
theta_r is the tangent direction, v_r = |p_r_dot| > 0 and omega_r = theta_r_dot. Each kind supplies
p_r and its first three time derivatives in closed form; one conversion turns them into
(x_r, y_r, theta_r, v_r, omega_r, v_r_dot, omega_r_dot). The compiled kernel reads a reference as an
integer kind and a float64 parameter vector.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .angles import angle_of
from .jit import jit
from .layouts import index_table
from .validation import positive

LINE, CIRCLE, FIGURE_EIGHT, SINUSOID = 0, 1, 2, 3
REFERENCE_KINDS = {
    "line": LINE,
    "circle": CIRCLE,
    "figure-eight": FIGURE_EIGHT,
    "sinusoid": SINUSOID,
}
N_REFERENCE_PARAMS = 8
# Each kind's parameter vector (zero-padded to N_REFERENCE_PARAMS); rates in rad/s, phase in rad.
LINE_PARAM = index_table("LineParam", ("x0", "y0", "vx", "vy"))
CIRCLE_PARAM = index_table("CircleParam", ("cx", "cy", "radius", "rate", "phase"))
FIGURE_EIGHT_PARAM = index_table("FigureEightParam", ("cx", "cy", "ax", "ay", "rate"))
SINUSOID_PARAM = index_table("SinusoidParam", ("x0", "y0", "vx", "amplitude", "rate"))
REFERENCE_STATE_NAMES = ("x_r", "y_r", "theta_r", "v_r", "omega_r", "v_r_dot", "omega_r_dot")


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


@dataclass(frozen=True)
class Reference:
    """Base of the analytic references: a kernel kind (one of ``REFERENCE_KINDS``) and a
    parameter vector. A subclass sets ``kind`` and implements ``params``."""

    kind = -1

    def params(self) -> np.ndarray:
        raise NotImplementedError

    def to_array(self) -> np.ndarray:
        out = np.zeros(N_REFERENCE_PARAMS)
        p = self.params()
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
        _require_positive(speed=self.speed)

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
        _require_positive(radius=self.radius, abs_speed=abs(self.speed))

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
