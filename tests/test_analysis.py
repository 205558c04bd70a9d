"""analysis.pid_loop_poles against the eigenvalues of the closed loop linearised here.

The closed loop is written out from docs/model.md (eq. 9, the robot-frame error dynamics, the kinematic
law and a continuous PID on each velocity error) in error coordinates, where a straight reference
makes it autonomous; its Jacobian at the tracking equilibrium is taken by central differences of the
nonlinear equations and its eigenvalues by numpy. No transfer function is used.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from wmr_gym import PIDGains, RobotParams, design_pid
from wmr_gym.analysis import pid_loop_poles


def design_closed_loop(p: RobotParams, g: PIDGains, v_r: float):
    """f(s) of the continuous closed loop on a straight reference at v_r [m/s], omega_r = 0.

    s = (e1, e2, e3, v, omega, integral of z1, integral of z2). The PIDs act on z1 = v_c - v and
    z2 = omega_c - omega with an ideal derivative, which makes v_dot and omega_dot implicit:
    v_dot = a omega^2 + (kp1 z1 + ki1 I1 + kd1 (v_c_dot - v_dot)) / (m r), solved for v_dot here.
    """
    m, inertia, r, L, a = p.mass, p.inertia, p.wheel_radius, p.track_width, p.com_offset
    j = m * a * a + inertia
    b_v = 1.0 / (m * r)  # v_dot per unit of u1 = tau_R + tau_L
    b_w = L / (2.0 * r * j)  # omega_dot per unit of u2 = tau_R - tau_L

    def f(s):
        e1, e2, e3, v, w, i1, i2 = s
        e1_dot = w * e2 + v_r * math.cos(e3) - v
        e2_dot = -w * e1 + v_r * math.sin(e3) - a * w
        e3_dot = -w
        v_c = v_r * math.cos(e3) + g.k1 * e1
        w_c = g.k2 * v_r * e2 + g.k3 * v_r * math.sin(e3)
        v_c_dot = -v_r * math.sin(e3) * e3_dot + g.k1 * e1_dot
        w_c_dot = g.k2 * v_r * e2_dot + g.k3 * v_r * math.cos(e3) * e3_dot
        z1, z2 = v_c - v, w_c - w
        v_dot = (a * w * w + b_v * (g.kp1 * z1 + g.ki1 * i1 + g.kd1 * v_c_dot)) / (1 + b_v * g.kd1)
        w_dot = (-(m * a / j) * v * w + b_w * (g.kp2 * z2 + g.ki2 * i2 + g.kd2 * w_c_dot)) / (
            1 + b_w * g.kd2
        )
        return np.array([e1_dot, e2_dot, e3_dot, v_dot, w_dot, z1, z2])

    return f


def velocity_loops_alone(p: RobotParams, g: PIDGains, v_r: float):
    """f(s) of the two PID velocity loops with the commands held at (v_r, 0): the paper's design
    view. s = (v, integral of z1, omega, integral of z2)."""
    m, inertia, r, L, a = p.mass, p.inertia, p.wheel_radius, p.track_width, p.com_offset
    j = m * a * a + inertia
    b_v, b_w = 1.0 / (m * r), L / (2.0 * r * j)

    def f(s):
        v, i1, w, i2 = s
        z1, z2 = v_r - v, -w
        v_dot = (a * w * w + b_v * (g.kp1 * z1 + g.ki1 * i1)) / (1 + b_v * g.kd1)
        w_dot = (-(m * a / j) * v * w + b_w * (g.kp2 * z2 + g.ki2 * i2)) / (1 + b_w * g.kd2)
        return np.array([v_dot, z1, w_dot, z2])

    return f


def jacobian_eigenvalues(f, point, h=1e-6):
    point = np.asarray(point, dtype=float)
    n = point.size
    J = np.empty((n, n))
    for i in range(n):
        step = np.zeros(n)
        step[i] = h
        J[:, i] = (f(point + step) - f(point - step)) / (2 * h)
    assert np.allclose(f(point), 0.0, atol=1e-12), "not an equilibrium"
    return np.linalg.eigvals(J)


def assert_same_spectrum(roots, eigenvalues, rtol=1e-6):
    """The two lists hold the same complex numbers, matched one to one."""
    roots, eigenvalues = np.asarray(roots), np.asarray(eigenvalues)
    assert roots.shape == eigenvalues.shape
    rows, cols = linear_sum_assignment(np.abs(roots[:, None] - eigenvalues[None, :]))
    scale = np.maximum(1.0, np.abs(eigenvalues[cols]))
    np.testing.assert_array_less(np.abs(roots[rows] - eigenvalues[cols]) / scale, rtol)


# Controller records in the package's sign convention: the paper's hand-tuned set, the
# pole-placement design, and a set with derivative terms on both loops.
GAIN_SETS = {
    "paper": PIDGains.paper(),
    "design": design_pid(RobotParams.paper()),
    "with-derivative": PIDGains(3.7, 280.0, 30.0, 1.8, 0.4, 2e-3, 0.26, 0.7, 1e-5),
}
PLANTS = {
    "paper": (RobotParams.paper(), 1.4),
    "heavier-longer": (
        RobotParams(mass=1.2, inertia=2e-3, wheel_radius=0.04, track_width=0.3, com_offset=0.08),
        0.8,
    ),
}


@pytest.mark.parametrize("gains_name", sorted(GAIN_SETS))
@pytest.mark.parametrize("plant_name", sorted(PLANTS))
def test_loop_poles_are_the_eigenvalues_of_the_linearised_closed_loop(gains_name, plant_name):
    params, v_r = PLANTS[plant_name]
    gains = GAIN_SETS[gains_name]
    poles = pid_loop_poles(params, gains, v_r=v_r)
    assert set(poles) == {"velocity", "yaw_rate", "along_track", "lateral"}
    assert [poles[k].size for k in ("velocity", "yaw_rate", "along_track", "lateral")] == [
        2,
        2,
        3,
        4,
    ]

    equilibrium = [0.0, 0.0, 0.0, v_r, 0.0, 0.0, 0.0]
    full = jacobian_eigenvalues(design_closed_loop(params, gains, v_r), equilibrium)
    # the linearised loop splits into the along-track (e1, v, I1) and lateral (e2, e3, omega, I2)
    # parts: together their poles are the whole spectrum
    assert_same_spectrum(np.concatenate([poles["along_track"], poles["lateral"]]), full)

    alone = jacobian_eigenvalues(velocity_loops_alone(params, gains, v_r), [v_r, 0.0, 0.0, 0.0])
    assert_same_spectrum(np.concatenate([poles["velocity"], poles["yaw_rate"]]), alone)


def test_pole_placement_velocity_loops_are_stable_but_the_lateral_loop_is_not():
    """The README's finding (results/paper_reproduction.md): both PID sets the paper gives have
    right-half-plane poles once the yaw-rate loop sits inside the kinematic law."""
    params = RobotParams.paper()
    design = pid_loop_poles(params, design_pid(params))
    for key in ("velocity", "yaw_rate"):
        np.testing.assert_allclose(
            np.sort_complex(design[key]), [-1 - 0.75j, -1 + 0.75j], atol=1e-9
        )
    for gains in (PIDGains.paper(), design_pid(params)):
        equilibrium = [0.0, 0.0, 0.0, 1.4, 0.0, 0.0, 0.0]
        full = jacobian_eigenvalues(design_closed_loop(params, gains, 1.4), equilibrium)
        assert full.real.max() > 0
        assert pid_loop_poles(params, gains)["lateral"].real.max() > 0
