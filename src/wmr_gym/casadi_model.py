"""The robot's model written symbolically for CasADi: one implementation shared by the optimal
open-loop bounds (:mod:`wmr_gym.bounds`) and the model predictive controller
(:mod:`wmr_gym.mpc`). Each expression is built from the kernel's own rate and error functions
(their pure-Python bodies, ``py_func``), so the optimisers predict the very model the kernel
simulates. Needs CasADi (``pip install "wmr-gym[bounds]"``)."""

from __future__ import annotations

import math

import numpy as np

from .controllers.kinematic import frame_error
from .dynamics import posture_rate, velocity_rate
from .kernel import STATE
from .params import COEF

INSTALL_HINT = 'pip install "wmr-gym[bounds]"'


def load_casadi(what: str = "wmr_gym.bounds"):
    """The ``casadi`` module; ImportError naming ``what`` needs it and how to install it."""
    try:
        import casadi
    except ImportError as exc:
        raise ImportError(f"{what} needs CasADi: {INSTALL_HINT}") from exc
    return casadi


def rk4_step(ca, coef: list[float]):
    """One RK4 step x+ = F(x, u, h) of the plant with coefficients ``coef``
    (:meth:`~wmr_gym.params.RobotParams.coefficients`): the kernel's :func:`~wmr_gym.kernel._rk4`
    without realism, from the kernel's rate functions; x = (x, y, theta, v, omega) [m, m, rad,
    m/s, rad/s], u = (tau_R, tau_L) [N m] held over the step, h [s]."""
    x = ca.SX.sym("x", 5)
    u = ca.SX.sym("u", 2)
    h = ca.SX.sym("h")

    def rate(s):
        xd, yd, thd = posture_rate.py_func(  # eq. (5)
            ca.cos(s[STATE.theta]),
            ca.sin(s[STATE.theta]),
            s[STATE.v],
            s[STATE.omega],
            coef[COEF.com_offset],
        )
        vd, wd = velocity_rate.py_func(s[STATE.v], s[STATE.omega], u[0], u[1], coef)  # eq. (9)
        return ca.vertcat(xd, yd, thd, vd, wd)

    k1 = rate(x)
    k2 = rate(x + 0.5 * h * k1)
    k3 = rate(x + 0.5 * h * k2)
    k4 = rate(x + h * k3)
    return ca.Function("rk4", [x, u, h], [x + h / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)])


def frame_error_function(ca):
    """(e1, e2, cos e3, sin e3) of a state x and a reference r = (x_r, y_r, cos theta_r,
    sin theta_r): the kernel's robot-frame error (eq. 10)."""
    x = ca.SX.sym("x", 5)
    r = ca.SX.sym("r", 4)
    th = x[STATE.theta]
    e = frame_error.py_func(
        r[0] - x[STATE.x], r[1] - x[STATE.y], ca.cos(th), ca.sin(th), r[2], r[3]
    )
    return ca.Function("error", [x, r], [ca.vertcat(*e)])


def frame_rows(ref: np.ndarray) -> np.ndarray:
    """(4, n) columns (x_r, y_r, cos theta_r, sin theta_r) of reference rows (x_r, y_r,
    theta_r, ...)."""
    return np.vstack([ref[:, 0], ref[:, 1], np.cos(ref[:, 2]), np.sin(ref[:, 2])])


# |e| <= P relaxed to (e1, e2) . (cos a, sin a) <= P over NORM_SIDES directions a (a regular
# polygon inside the circle |e| = P): P >= cos(pi / NORM_SIDES) |e| = 0.981 |e|. Linear
# constraints stay regular where an optimum keeps |e| at 0, where the exact P^2 >= e1^2 + e2^2
# degenerates (its multiplier w / (2 P) grows without bound): a free-state figure-eight segment
# of 2.5 s took 599 IPOPT iterations (372 s) that way against 74 (27 s) with 16 sides.
NORM_SIDES = 16


def polygon_slack(ca, P, e1, e2, sides: int = NORM_SIDES) -> list:
    """The constraints (each >= 0) P - (e1, e2) . (cos a, sin a) for ``sides`` directions a
    (row vectors over the nodes), whose solutions have P >= cos(pi / sides) sqrt(e1^2 + e2^2)."""
    return [
        ca.vec(P - math.cos(a) * e1 - math.sin(a) * e2)
        for a in 2 * math.pi * np.arange(sides) / sides
    ]


def heading_slack(ca, E, Q, turns: bool) -> list:
    """Constraints (each >= 0) that make Q >= |e3| of the error rows E (e1, e2, cos e3, sin e3),
    written one of two exact ways: Q >= +/- atan2(sin e3, cos e3), regular at e3 = 0 where a
    robot settles; or, where the robot turns round (``turns``: |e3| >= pi / 2 somewhere),
    cos Q <= cos e3 (with Q >= 0), smooth where atan2 jumps by 2 pi."""
    if turns:
        return [ca.vec(E[2, :] - ca.cos(Q))]
    e3 = ca.atan2(E[3, :], E[2, :])
    return [ca.vec(Q - e3), ca.vec(Q + e3)]
