"""Kinematic tracking law (gains K1-K3): posture error to velocity command (docs/model.md).

The error is expressed in the robot frame (Kanayama et al. 1990), e = R(theta)^T (q_r - q), with
e3 wrapped to (-pi, pi]. Its dynamics for a tracked point a metres ahead of the axle:

    e1_dot = omega e2 + v_r cos(e3) - v
    e2_dot = -omega e1 + v_r sin(e3) - a omega
    e3_dot = omega_r - omega
"""

from __future__ import annotations

import math

from ..angles import angle_of, wrap_angle  # noqa: F401  (wrap_angle is re-exported)
from ..jit import jit


@jit
def frame_error(dx, dy, cos_theta, sin_theta, cos_theta_r, sin_theta_r):
    """(e1, e2, cos e3, sin e3) from the position offset (dx, dy) = p_r - p [m] and both headings
    as unit vectors: the robot-frame error without trigonometry (the kernel's path)."""
    e1 = cos_theta * dx + sin_theta * dy
    e2 = -sin_theta * dx + cos_theta * dy
    cos_e3 = cos_theta_r * cos_theta + sin_theta_r * sin_theta
    sin_e3 = sin_theta_r * cos_theta - cos_theta_r * sin_theta
    return e1, e2, cos_e3, sin_e3


@jit
def tracking_error(x, y, theta, x_r, y_r, theta_r):
    """(e1, e2, e3): posture error in the robot frame [m, m, rad], e3 in (-pi, pi]."""
    e1, e2, c3, s3 = frame_error(
        x_r - x, y_r - y, math.cos(theta), math.sin(theta), math.cos(theta_r), math.sin(theta_r)
    )
    return e1, e2, angle_of(s3, c3)


@jit
def velocity_command(k1, k2, k3, e1, e2, c3, s3, v, omega, v_r, omega_r, v_r_dot, omega_r_dot, a):
    """(v_c, omega_c, v_c_dot, omega_c_dot) of the kinematic law and its exact time derivative.

    v_c = v_r cos e3 + K1 e1, omega_c = omega_r + K2 v_r e2 + K3 v_r sin e3, with c3 = cos e3 and
    s3 = sin e3; the derivatives follow by the chain rule through the error dynamics above,
    evaluated at the measured (v, omega) [m/s, rad/s] with the controller's nominal
    centre-of-mass offset a [m].
    """
    v_c = v_r * c3 + k1 * e1
    omega_c = omega_r + k2 * v_r * e2 + k3 * v_r * s3
    e1_dot = omega * e2 + v_r * c3 - v
    e2_dot = -omega * e1 + v_r * s3 - a * omega
    e3_dot = omega_r - omega
    v_c_dot = v_r_dot * c3 - v_r * s3 * e3_dot + k1 * e1_dot
    omega_c_dot = (
        omega_r_dot + k2 * (v_r_dot * e2 + v_r * e2_dot) + k3 * (v_r_dot * s3 + v_r * c3 * e3_dot)
    )
    return v_c, omega_c, v_c_dot, omega_c_dot
