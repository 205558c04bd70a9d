"""Kinematics and Euler-Lagrange dynamics of the robot (paper eq. 1-12; docs/model.md).

State s = (x, y, theta, v, omega): posture of the centre of mass (x, y in m, theta in rad), linear
speed v [m/s] along the body axis and yaw rate omega [rad/s], counter-clockwise positive.
Inputs tau = (tau_R, tau_L): right and left wheel torques [N m] (the paper's tau_D, tau_E).
Parameters: a coefficient vector from :meth:`RobotParams.coefficients`.

The scalar functions are compiled with numba and are the only implementation of the physics: the
kernel, the envs and the reference integrations in the tests all call them.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import jit
from .params import COEF, RobotParams
from .validation import finite


@jit
def posture_rate(cos_theta, sin_theta, v, omega, a):
    """q_dot = J(q) (v, omega), from the constraint A^T q_dot = 0 with A^T = (-sin, cos, -a)
    (eq. 3, 5); takes cos(theta) and sin(theta) so that callers can share them."""
    return (
        v * cos_theta - a * omega * sin_theta,
        v * sin_theta + a * omega * cos_theta,
        omega,
    )


@jit
def velocity_rate(v, omega, tau_r, tau_l, coef):
    """(v_dot, omega_dot) of the reduced dynamics M_bar nu_dot + V_bar nu = B_bar tau (eq. 9)."""
    v_dot = coef[COEF.com_offset] * omega * omega + coef[COEF.v_gain] * (
        tau_r + tau_l
    )  # eq. (9), row 1
    omega_dot = -coef[COEF.coriolis] * v * omega + coef[COEF.omega_gain] * (
        tau_r - tau_l
    )  # eq. (9), row 2
    return v_dot, omega_dot


@jit
def state_rate(x, y, theta, v, omega, tau_r, tau_l, coef):
    """Time derivative of the full state (x, y, theta, v, omega) under held torques."""
    xd, yd, thd = posture_rate(math.cos(theta), math.sin(theta), v, omega, coef[COEF.com_offset])
    vd, wd = velocity_rate(v, omega, tau_r, tau_l, coef)
    return xd, yd, thd, vd, wd


@jit
def kinetic_energy(v, omega, coef):
    """E = 1/2 m v^2 + 1/2 (m a^2 + I) omega^2 [J]."""
    return 0.5 * coef[COEF.mass] * v * v + 0.5 * coef[COEF.yaw_inertia_axle] * omega * omega


@jit
def input_power(v, omega, tau_r, tau_l, coef):
    """dE/dt = (v (tau_R + tau_L) + omega (L/2)(tau_R - tau_L)) / r [W]; V_bar does no work."""
    return (v * (tau_r + tau_l) + omega * 0.5 * coef[COEF.track_width] * (tau_r - tau_l)) / coef[
        COEF.wheel_radius
    ]


def jacobian(theta: float, params: RobotParams) -> np.ndarray:
    """J(q), the (3, 2) map from (v, omega) [m/s, rad/s] to q_dot (eq. 5)."""
    a = params.com_offset
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -a * s], [s, a * c], [0.0, 1.0]])


def linearize(
    params: RobotParams, v: float = 1.4, omega: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of eq. (9) about (v, omega) [m/s, rad/s], inputs (tau_R, tau_L) [N m].

    Returns ``(A, B)``, each (2, 2), such that d(v, omega)/dt ~ A (dv, domega) + B dtau. About the
    paper's equilibrium (v = 1.4 m/s, omega = 0) this is eq. (12): A = [[0, 0], [0, -23.3]],
    B = [[103, 103], [7159, -7159]] (the paper rounds -23.3 to -23).
    """
    if not isinstance(params, RobotParams):
        raise TypeError(f"params must be a RobotParams, got {params!r}")
    v, omega = finite("v", v, "m/s"), finite("omega", omega, "rad/s")
    a, c = params.com_offset, params.coriolis
    A = np.array([[0.0, 2.0 * a * omega], [-c * omega, -c * v]])
    bv, bw = params.v_gain, params.omega_gain
    B = np.array([[bv, bv], [bw, -bw]])
    return A, B


@jit
def wheel_torques(u1, u2):
    """(tau_R, tau_L) from u1 = tau_R + tau_L and u2 = tau_R - tau_L (eq. 30, 31).

    u1 drives v through 1/(m r) and u2 drives omega through L / (2 r (m a^2 + I)), both with a
    positive sign: this is the sign convention of the whole package.
    """
    return 0.5 * (u1 + u2), 0.5 * (u1 - u2)
