"""Linear analysis of the PID design inside the kinematic loop (paper sec. 3, eq. 12-14).

About the straight-line operating point (v = v_r, omega = 0, e = 0) the two velocity loops of
eq. (12) close inside the kinematic law: the along-track error obeys e1_dot ~ v_c - v with
v_c ~ v_r + K1 e1, and the lateral errors obey e2_dot ~ v_r e3 - a omega, e3_dot = -omega with
omega_c ~ K2 v_r e2 + K3 v_r e3. The paper designs each
PID on its velocity loop alone; these functions add the outer kinematic loop and return the
closed-loop poles, which decide whether the design works in the full system.
"""

from __future__ import annotations

import numpy as np

from .controllers import PIDGains
from .dynamics import linearize
from .params import RobotParams


def _velocity_loop(b: float, a: float, kp: float, ki: float, kd: float):
    """(numerator, denominator) of the closed velocity loop b (kd s^2 + kp s + ki) / den, for the
    plant b / (s - a) under PID feedback (eq. 13, 14)."""
    num = b * np.array([kd, kp, ki])
    den = np.array([1.0, -a, 0.0]) + num
    return num, den


def pid_loop_poles(params: RobotParams, gains: PIDGains, v_r: float = 1.4) -> dict[str, np.ndarray]:
    """Poles of the linearised loops for the PID ``gains`` about (v_r [m/s], omega = 0).

    Keys: ``velocity`` and ``yaw_rate`` (each PID on its own plant, the paper's design view),
    ``along_track`` (loop 1 inside the e1 law) and ``lateral`` (loop 2 inside the e2, e3 laws:
    s^2 den2(s) + num2(s) (K2 v_r^2 + (K2 v_r a + K3 v_r) s) = 0). A pole with positive real part
    means that loop is unstable in the full system although the velocity loop alone is stable.
    """
    A, B = linearize(params, v=v_r, omega=0.0)
    num1, den1 = _velocity_loop(B[0, 0], A[0, 0], gains.kp1, gains.ki1, gains.kd1)
    num2, den2 = _velocity_loop(B[1, 0], A[1, 1], gains.kp2, gains.ki2, gains.kd2)
    outer1 = np.polyadd(np.polymul([1.0, 0.0], den1), gains.k1 * num1)
    lateral_gain = [gains.k2 * v_r * params.com_offset + gains.k3 * v_r, gains.k2 * v_r**2]
    outer2 = np.polyadd(np.polymul([1.0, 0.0, 0.0], den2), np.polymul(num2, lateral_gain))
    return {
        "velocity": np.roots(den1),
        "yaw_rate": np.roots(den2),
        "along_track": np.roots(outer1),
        "lateral": np.roots(outer2),
    }
