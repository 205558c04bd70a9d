"""The plant: eq. (9) and the kinematics, checked through the compiled kernel against analytic
solutions, the energy identity, the nonholonomic constraint, a second integrator and eq. (12)."""

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid, solve_ivp

from wmr_gym import RobotParams, get_scenario, jacobian, linearize, simulate
from wmr_gym.dynamics import input_power, kinetic_energy, state_rate, velocity_rate


def run(name, controller, duration, dt):
    return simulate(get_scenario(name, duration=duration), controller, dt=dt)


# --- the parameter set -------------------------------------------------------------------------


def test_paper_parameters_reproduce_the_four_combinations_of_eq_10_to_12(params):
    assert params.com_offset == 0.03
    assert params.coriolis == pytest.approx(16.67, rel=1e-3)
    assert params.v_gain == pytest.approx(103, rel=1e-3)
    assert params.omega_gain == pytest.approx(7159, rel=1e-4)


def test_coefficient_vector_holds_raw_and_derived_parameters(params):
    p = RobotParams(mass=1.3, inertia=2e-3, wheel_radius=0.05, track_width=0.4, com_offset=0.1)
    c = p.coefficients()
    j = 1.3 * 0.1**2 + 2e-3
    np.testing.assert_allclose(
        c,
        [1.3, 2e-3, 0.05, 0.4, 0.1, 1.3 * 0.05, j, 1.3 * 0.1 / j, 0.4 / (2 * 0.05 * j), 1 / 0.065],
        rtol=1e-15,
    )


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass", -0.5),
        ("mass", 0.0),
        ("inertia", -1e-4),
        ("wheel_radius", float("nan")),
        ("track_width", float("inf")),
        ("com_offset", -0.01),
    ],
)
def test_invalid_robot_parameters_raise_value_error_naming_them(field, value):
    with pytest.raises(ValueError, match=rf"RobotParams\.{field}.*{value!r}"):
        RobotParams(**{field: value})


def test_com_on_the_axle_is_allowed():
    assert RobotParams(com_offset=0.0).coriolis == 0.0


# --- pointwise model -----------------------------------------------------------------------------


def test_state_rate_is_the_design_model_at_random_points(params, design):
    rng = np.random.default_rng(0)
    c = params.coefficients()
    for s in rng.normal(size=(20, 7)) * [3, 3, 4, 2, 5, 0.3, 0.3]:
        expected = design.rates(s[:5], s[5], s[6])
        np.testing.assert_allclose(state_rate(*s, c), expected, rtol=1e-13, atol=1e-13)


def test_kinetic_energy_and_input_power_follow_from_the_rigid_body_and_its_rolling_wheels(
    params, design
):
    """E = 1/2 m |p_dot|^2 + 1/2 I omega^2, p_dot the centre of mass's velocity from the
    kinematics; the input power is each wheel's torque times its spin, the wheels (radius r, L/2
    either side of the axle midpoint, a behind the centre of mass) rolling without slip. Wheel
    velocities by central differences of their positions as the posture moves along q_dot."""
    m, inertia, r, L, a = (params.mass, params.inertia, params.wheel_radius, params.track_width,
                           params.com_offset)  # fmt: skip
    c = params.coefficients()
    rng = np.random.default_rng(1)

    def wheel_centres(q):
        x, y, th = q
        axle = np.array([x - a * math.cos(th), y - a * math.sin(th)])
        to_right = 0.5 * L * np.array([math.sin(th), -math.cos(th)])
        return axle + to_right, axle - to_right

    h = 1e-6
    for th, v, w, tr, tl in rng.normal(size=(20, 5)) * [3, 2, 5, 0.3, 0.3]:
        q = np.array([0.4, -1.1, th])
        q_dot = np.array(design.rates([*q, v, w], 0.0, 0.0)[:3])
        energy_rigid_body = (
            0.5 * m * (q_dot[0] ** 2 + q_dot[1] ** 2) + 0.5 * inertia * q_dot[2] ** 2
        )
        assert kinetic_energy(v, w, c) == pytest.approx(energy_rigid_body, rel=1e-13)
        ahead, behind = wheel_centres(q + h * q_dot), wheel_centres(q - h * q_dot)
        heading = np.array([math.cos(th), math.sin(th)])
        normal = np.array([-math.sin(th), math.cos(th)])
        power = 0.0
        for tau, p1, p0 in zip((tr, tl), ahead, behind, strict=True):
            velocity = (p1 - p0) / (2 * h)
            assert velocity @ normal == pytest.approx(0.0, abs=1e-8)  # no side slip
            power += tau * (velocity @ heading) / r  # torque x wheel spin
        assert input_power(v, w, tr, tl, c) == pytest.approx(power, rel=1e-7, abs=1e-9)


def test_power_is_the_time_derivative_of_energy_pointwise(params, design):
    """dE/dt = m v v_dot + (m a^2 + I) omega omega_dot: the a omega^2 and -c v omega terms do no
    work (V_bar is skew-symmetric), so only the torques change the energy."""
    rng = np.random.default_rng(2)
    c = params.coefficients()
    j = params.mass * params.com_offset**2 + params.inertia
    for v, w, tr, tl in rng.normal(size=(20, 4)) * [2, 5, 0.3, 0.3]:
        v_dot, w_dot = velocity_rate(v, w, tr, tl, c)
        assert params.mass * v * v_dot + j * w * w_dot == pytest.approx(
            design.power(v, w, tr, tl), rel=1e-10, abs=1e-12
        )


def test_jacobian_is_annihilated_by_the_constraint_and_maps_to_posture_rate(params, design):
    a = params.com_offset
    for theta in (-2.0, 0.0, 0.4, 3.0):
        J = jacobian(theta, params)
        constraint = np.array([-math.sin(theta), math.cos(theta), -a])
        np.testing.assert_allclose(constraint @ J, 0.0, atol=1e-16)
        v, w = 0.8, -1.7
        expected = design.rates([0.0, 0.0, theta, v, w], 0.0, 0.0)[:3]
        np.testing.assert_allclose(J @ [v, w], expected, rtol=1e-14, atol=1e-15)


# --- eq. (12) ------------------------------------------------------------------------------------


def test_linearization_about_the_paper_equilibrium_is_eq_12(params):
    A, B = linearize(params, v=1.4, omega=0.0)
    np.testing.assert_allclose(A, [[0.0, 0.0], [0.0, -23.3]], atol=0.05)
    assert A[1, 1] == pytest.approx(-23, rel=0.02)  # the paper's rounding
    m, a, inertia = params.mass, params.com_offset, params.inertia
    assert A[1, 1] == pytest.approx(-m * a * 1.4 / (m * a * a + inertia), rel=1e-14)
    np.testing.assert_allclose(B, [[103, 103], [7159, -7159]], rtol=1e-3)


def test_linearization_matches_a_finite_difference_jacobian_of_velocity_rate(params):
    c = params.coefficients()
    v, w, tr, tl, h = 0.7, 0.5, 0.02, -0.01, 1e-6
    A, B = linearize(params, v=v, omega=w)
    point = np.array([v, w, tr, tl])
    fd = np.empty((2, 4))
    for i in range(4):
        step = np.zeros(4)
        step[i] = h
        fd[:, i] = (
            np.array(velocity_rate(*(point + step), c))
            - np.array(velocity_rate(*(point - step), c))
        ) / (2 * h)
    np.testing.assert_allclose(A, fd[:, :2], rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(B, fd[:, 2:], rtol=1e-7)


# --- open loop through the kernel (torque mode) --------------------------------------------------


def test_robot_at_rest_under_zero_torque_does_not_move(params, open_loop):
    state0 = [1.5, -2.0, 0.7, 0.0, 0.0]
    states = open_loop(params, state0, (0.0, 0.0), 1e-3, 200)
    np.testing.assert_array_equal(states, np.tile(state0, (201, 1)))


def test_equal_torques_from_rest_accelerate_in_a_straight_line(params, open_loop):
    tau, theta0, dt, n = 0.05, 0.3, 1e-3, 1000
    states = open_loop(params, [1.0, 2.0, theta0, 0.0, 0.0], (tau, tau), dt, n)
    t = np.arange(n + 1) * dt
    v_dot = 2 * tau / (params.mass * params.wheel_radius)
    s = 0.5 * v_dot * t**2
    np.testing.assert_allclose(states[:, 3], v_dot * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(states[:, 0], 1.0 + s * math.cos(theta0), rtol=1e-12)
    np.testing.assert_allclose(states[:, 1], 2.0 + s * math.sin(theta0), rtol=1e-12)
    np.testing.assert_array_equal(states[:, 2], theta0)
    np.testing.assert_array_equal(states[:, 4], 0.0)


def test_opposite_torques_with_com_on_the_axle_spin_the_robot_in_place(open_loop):
    p = RobotParams(com_offset=0.0)
    tau, dt, n = 2e-3, 1e-3, 1000
    states = open_loop(p, [0.5, -0.5, 0.2, 0.0, 0.0], (tau, -tau), dt, n)
    t = np.arange(n + 1) * dt
    # (m a^2 + I) omega_dot = (L/2)(tau_R - tau_L) / r with a = 0
    omega_dot = 0.5 * p.track_width * (2 * tau) / (p.wheel_radius * p.inertia)
    np.testing.assert_array_equal(states[:, 0], 0.5)
    np.testing.assert_array_equal(states[:, 1], -0.5)
    np.testing.assert_array_equal(states[:, 3], 0.0)
    np.testing.assert_allclose(states[:, 4], omega_dot * t, rtol=1e-12)
    np.testing.assert_allclose(states[:, 2], 0.2 + 0.5 * omega_dot * t**2, rtol=1e-12)


def test_opposite_torques_with_offset_com_make_the_axle_creep_forward(params, design, open_loop):
    """No force acts along the body axis, yet v_dot = a omega^2 > 0; omega obeys
    omega_dot = -c v omega + b u2."""
    tau, dt, n = 1e-3, 1e-3, 2000
    states = open_loop(params, [0.0, 0.0, 0.0, 0.0, 0.0], (tau, -tau), dt, n)
    t = np.arange(n + 1) * dt
    v, w = states[:, 3], states[:, 4]
    creep = cumulative_trapezoid(params.com_offset * w**2, t, initial=0.0)
    np.testing.assert_allclose(v, creep, atol=1e-6 * v[-1])  # trapezoid rule: O(dt^2)
    assert np.all(np.diff(v) > 0)
    sol = solve_ivp(
        lambda _, s: design.velocity_rates(s[0], s[1], tau, -tau),
        (0, t[-1]),
        [0.0, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=t,
    )
    np.testing.assert_allclose(w, sol.y[1], rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(v, sol.y[0], rtol=1e-9, atol=1e-11)
    assert np.max(np.abs(w)) > 1.0 and v[-1] > 0.3  # the coupling is exercised, not negligible


def test_larger_right_wheel_torque_turns_left_and_swapping_wheels_mirrors_the_motion(
    params, open_loop
):
    dt, n = 1e-3, 500
    left = open_loop(params, [0.0, 0.0, 0.0, 0.0, 0.0], (0.03, 0.01), dt, n)
    right = open_loop(params, [0.0, 0.0, 0.0, 0.0, 0.0], (0.01, 0.03), dt, n)
    assert left[-1, 4] > 0 and left[-1, 2] > 0 and left[-1, 1] > 0
    mirror = right * [1, -1, -1, 1, -1]
    np.testing.assert_allclose(left, mirror, rtol=1e-13, atol=1e-15)


def test_kernel_plant_matches_a_second_integrator_with_fourth_order_error(
    params, design, open_loop
):
    state0 = [0.3, -0.2, 0.5, 0.4, -1.0]
    torques = (0.004, -0.001)
    T = 2.0
    sol = solve_ivp(
        design.rhs(*torques),
        (0, T),
        state0,
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
    )
    exact = sol.y[:, -1]
    errors = [
        np.max(np.abs(open_loop(params, state0, torques, dt, round(T / dt))[-1] - exact))
        for dt in (0.02, 0.01)
    ]
    assert errors[1] < 1e-6
    assert 12 < errors[0] / errors[1] < 20  # RK4: halving dt divides the error by 2^4


# --- invariants along closed-loop runs -----------------------------------------------------------


def trapezoid_work(design, traj):
    """Work of the held torque over each [t_k, t_k+1), trapezoid rule on the sampled v, omega."""
    v, w = traj["v"], traj["omega"]
    tr, tl = traj["tau_r"][:-1], traj["tau_l"][:-1]
    return (
        0.5 * traj.dt * (design.power(v[:-1], w[:-1], tr, tl) + design.power(v[1:], w[1:], tr, tl))
    )


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_energy_change_equals_input_work_cumulatively_to_second_order(design, controller):
    discrepancies = []
    for dt in (1e-3, 5e-4):
        traj = run("paper-origin", controller, 3.0, dt)
        work = trapezoid_work(design, traj)
        e = design.energy(traj["v"], traj["omega"])
        drift = np.cumsum(np.diff(e) - work)
        scale = np.sum(np.abs(work))
        assert np.max(np.abs(drift)) < 1e-4 * scale
        discrepancies.append(np.max(np.abs(drift)))
    assert 3 < discrepancies[0] / discrepancies[1] < 5.5  # the trapezoid rule's dt^2


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_energy_change_equals_input_work_over_each_step(design, controller):
    """Per step, with the end-corrected trapezoid rule (dE/dt's derivative under the held torque
    from the model), the balance holds to RK4's accuracy."""
    traj = run("paper-origin", controller, 3.0, 1e-3)
    dt = traj.dt
    v, w = traj["v"], traj["omega"]
    tr, tl = traj["tau_r"][:-1], traj["tau_l"][:-1]

    def power_rate(v, w):
        return design.power(*design.velocity_rates(v, w, tr, tl), tr, tl)

    work = trapezoid_work(design, traj) + dt**2 / 12 * (
        power_rate(v[:-1], w[:-1]) - power_rate(v[1:], w[1:])
    )
    delta = np.diff(design.energy(v, w))
    assert np.max(np.abs(delta - work)) < 1e-5 * np.max(np.abs(delta))


@pytest.mark.parametrize("name", ["paper-origin", "paper-offset"])
def test_energy_change_equals_input_work_at_small_dt(design, name):
    traj = run(name, "backstepping", 0.5, 1e-4)
    assert not traj.diverged
    work = trapezoid_work(design, traj)
    drift = np.cumsum(np.diff(design.energy(traj["v"], traj["omega"])) - work)
    assert np.max(np.abs(drift)) < 1e-5 * np.sum(np.abs(work))


def central(values, dt):
    return (values[2:] - values[:-2]) / (2 * dt)


@pytest.mark.parametrize(
    ("name", "controller"), [("figure-eight", "backstepping"), ("paper-origin", "pid")]
)
def test_nonholonomic_constraint_holds_along_a_closed_loop_trajectory(params, name, controller):
    """-sin(theta) x_dot + cos(theta) y_dot - a theta_dot = 0 by central differences of the
    samples; the axle midpoint (a behind the tracked point) moves along the body axis at v."""
    a = params.com_offset
    errors = []
    for dt in (5e-4, 2.5e-4):
        traj = run(name, controller, 3.0, dt)
        x, y, th, v, w = (traj[c] for c in ("x", "y", "theta", "v", "omega"))
        x_dot, y_dot, th_dot = central(x, dt), central(y, dt), central(th, dt)
        s, c = np.sin(th[1:-1]), np.cos(th[1:-1])
        xa_dot, ya_dot = central(x - a * np.cos(th), dt), central(y - a * np.sin(th), dt)
        speed = np.max(np.hypot(x_dot, y_dot))
        after_transient = traj["t"][1:-1] > 0.1  # v jumps by O(1) per step at the start
        forward_error = (c * xa_dot + s * ya_dot - v[1:-1])[after_transient]
        errors.append(
            np.array(
                [
                    np.max(np.abs(-s * x_dot + c * y_dot - a * th_dot)) / speed,
                    np.max(np.abs(-s * xa_dot + c * ya_dot)) / speed,
                    np.max(np.abs(forward_error)) / speed,
                    np.max(np.abs(th_dot - w[1:-1])) / np.max(np.abs(w)),
                ]
            )
        )
        assert np.all(errors[-1] < 2e-3)
    ratio = errors[0] / errors[1]
    assert np.all((ratio > 3) & (ratio < 5)), ratio  # central differences: O(dt^2)
