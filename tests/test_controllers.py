"""The kinematic law, backstepping and PID: the sampled closed loop against a continuous-time
integration, the Lyapunov design, the analytic command derivatives and the PID design of eq. (15)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from wmr_gym import (
    BacksteppingGains,
    PIDGains,
    RobotParams,
    Scenario,
    design_pid,
    get_scenario,
    simulate,
)
from wmr_gym.controllers import PAPER_LOOP2_SIGN, gains_class
from wmr_gym.controllers.backstepping import backstepping_torques
from wmr_gym.controllers.kinematic import (
    frame_error,
    tracking_error,
    velocity_command,
    wrap_angle,
)
from wmr_gym.dynamics import state_rate, wheel_torques
from wmr_gym.references import LineReference, reference_frame

TWO_PI = 2 * math.pi


def numpy_wrap(angle):
    """Angle to (-pi, pi], independently of the package."""
    wrapped = np.angle(np.exp(1j * np.asarray(angle)))
    return np.where(wrapped <= -math.pi, math.pi, wrapped)


def closed_loop_rhs(scenario: Scenario, controller: str, gains):
    """Continuous-time closed loop (controller evaluated at every instant) for solve_ivp, from the
    package's compiled scalar laws; PID carries the integrals of z1, z2 as two extra states."""
    kind, ref = scenario.reference.kind, scenario.reference.to_array()
    coef, a = scenario.plant.coefficients(), scenario.plant.com_offset
    g = gains.to_array()

    def rhs(t, s):
        x, y, th, v, w = s[:5]
        x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = reference_frame(kind, ref, t)
        e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, math.cos(th), math.sin(th), c_r, s_r)
        v_c, w_c, v_c_dot, w_c_dot = velocity_command(
            g[0], g[1], g[2], e1, e2, c3, s3, v, w, v_r, w_r, v_r_dot, w_r_dot, a
        )
        z1, z2 = v_c - v, w_c - w
        if controller == "backstepping":
            tau = backstepping_torques(g[3], g[4], z1, z2, v, w, v_c_dot, w_c_dot, coef)
            return state_rate(x, y, th, v, w, *tau, coef)
        u1 = g[3] * z1 + g[4] * s[5]  # kd1 = kd2 = 0 here
        u2 = g[6] * z2 + g[7] * s[6]
        return (*state_rate(x, y, th, v, w, *wheel_torques(u1, u2), coef), z1, z2)

    return rhs


def continuous_solution(scenario, controller, gains):
    s0 = scenario.initial_state()
    if controller == "pid":
        s0 = np.r_[s0, 0.0, 0.0]
    sol = solve_ivp(
        closed_loop_rhs(scenario, controller, gains),
        (0.0, scenario.duration),
        s0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        dense_output=True,
    )
    assert sol.success
    return sol


# --- the sampled loop converges to the continuous-time loop --------------------------------------


@pytest.mark.parametrize(
    ("name", "controller", "duration", "dts"),
    [
        ("paper-origin", "backstepping", 2.0, (1e-3, 5e-4, 2.5e-4)),
        ("paper-origin", "pid", 2.0, (1e-3, 5e-4, 2.5e-4)),
        # unbounded torque commands v ~ -500 m/s here, so omega_dot = -c v omega is stiff: the
        # sampled loop diverges at dt = 1 ms and is in its first-order regime only below ~25 us
        ("paper-offset", "backstepping", 1.0, (2.5e-5, 1.25e-5, 6.25e-6)),
        ("paper-offset", "pid", 1.0, (1e-4, 5e-5, 2.5e-5)),
    ],
)
def test_sampled_closed_loop_converges_linearly_to_the_continuous_loop(
    name, controller, duration, dts
):
    """The kernel holds the controller's torque over each step (zero-order hold), so its error
    against the continuous-time closed loop is O(dt): halving dt halves it."""
    scenario = get_scenario(name, duration=duration)
    gains = gains_class(controller).paper()
    sol = continuous_solution(scenario, controller, gains)
    checkpoints = np.linspace(0.0, duration, 5)[1:]
    exact = sol.sol(checkpoints)[:5].T
    errors = []
    for dt in dts:
        traj = simulate(scenario, controller, gains, dt=dt)
        assert not traj.diverged
        rows = np.round(checkpoints / dt).astype(int)
        errors.append(np.max(np.abs(traj.data[rows, 1:6] - exact)))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 1.8) & (ratios < 2.4)), (errors, ratios)


@pytest.mark.parametrize("name", ["paper-origin", "figure-eight", "circle"])
def test_backstepping_makes_velocity_errors_decay_exponentially_at_k4_and_k5(name):
    """The Lyapunov design (eq. 22, 29): in continuous time z1_dot = -K4 z1, z2_dot = -K5 z2."""
    gains = BacksteppingGains(k1=3.0, k2=5.0, k3=4.0, k4=20.0, k5=12.0)
    scenario = get_scenario(name, duration=1.0)
    sol = continuous_solution(scenario, "backstepping", gains)
    kind, ref = scenario.reference.kind, scenario.reference.to_array()
    a = scenario.plant.com_offset
    g = gains.to_array()

    def velocity_errors(t):
        x, y, th, v, w = sol.sol(t)
        x_r, y_r, c_r, s_r, v_r, w_r, v_r_dot, w_r_dot = reference_frame(kind, ref, t)
        e1, e2, c3, s3 = frame_error(x_r - x, y_r - y, math.cos(th), math.sin(th), c_r, s_r)
        v_c, w_c, _, _ = velocity_command(*g[:3], e1, e2, c3, s3, v, w, v_r, w_r, 0, 0, a)
        return v_c - v, w_c - w

    z0 = np.array(velocity_errors(0.0))
    assert np.all(np.abs(z0) > 0.1)
    for t in (0.05, 0.1, 0.2, 0.4):
        expected = z0 * np.exp(-np.array([gains.k4, gains.k5]) * t)
        np.testing.assert_allclose(velocity_errors(t), expected, rtol=1e-6, atol=1e-9)


def test_backstepping_torques_give_velocity_error_rates_of_minus_k4_z1_and_minus_k5_z2(params):
    """Pointwise, with eq. (9) written out here: z1_dot = v_c_dot - v_dot = -K4 z1 and likewise."""
    rng = np.random.default_rng(3)
    m, r, L, a, inertia = (
        params.mass,
        params.wheel_radius,
        params.track_width,
        params.com_offset,
        params.inertia,
    )
    j = m * a * a + inertia
    c = params.coefficients()
    for k4, k5, z1, z2, v, w, v_c_dot, w_c_dot in rng.normal(size=(20, 8)) * 3:
        tau_r, tau_l = backstepping_torques(k4, k5, z1, z2, v, w, v_c_dot, w_c_dot, c)
        v_dot = a * w * w + (tau_r + tau_l) / (m * r)
        w_dot = -(m * a / j) * v * w + L * (tau_r - tau_l) / (2 * r * j)
        assert v_c_dot - v_dot == pytest.approx(-k4 * z1, rel=1e-9, abs=1e-9)
        assert w_c_dot - w_dot == pytest.approx(-k5 * z2, rel=1e-9, abs=1e-9)


def test_backstepping_uses_the_nominal_model_not_the_plant():
    nominal = RobotParams(mass=0.8)
    c_nominal, c_plant = nominal.coefficients(), RobotParams().coefficients()
    args = (200.0, 60.0, 0.3, -0.2, 1.0, 0.5, 0.1, 0.2)
    u1 = sum(backstepping_torques(*args, c_nominal))
    u1_plant = sum(backstepping_torques(*args, c_plant))
    assert u1 / u1_plant == pytest.approx(0.8 / 0.5, rel=1e-12)  # u1 is proportional to m r


# --- what the kernel records at each sample -------------------------------------------------------


def rotate_errors(traj, scenario):
    ref = scenario.reference(traj["t"])
    x, y, th = traj["x"], traj["y"], traj["theta"]
    dx, dy = ref[:, 0] - x, ref[:, 1] - y
    e1 = np.cos(th) * dx + np.sin(th) * dy
    e2 = -np.sin(th) * dx + np.cos(th) * dy
    return ref, e1, e2, numpy_wrap(ref[:, 2] - th)


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_recorded_errors_and_commands_follow_the_kinematic_law(controller):
    scenario = get_scenario("figure-eight", duration=2.0)
    gains = gains_class(controller).paper()
    traj = simulate(scenario, controller, gains, dt=1e-3)
    ref, e1, e2, e3 = rotate_errors(traj, scenario)
    np.testing.assert_allclose(traj["e1"], e1, atol=1e-12)
    np.testing.assert_allclose(traj["e2"], e2, atol=1e-12)
    np.testing.assert_allclose(traj["e3"], e3, atol=1e-12)
    v_r, w_r = ref[:, 3], ref[:, 4]
    v_c = v_r * np.cos(e3) + gains.k1 * e1
    w_c = w_r + gains.k2 * v_r * e2 + gains.k3 * v_r * np.sin(e3)
    np.testing.assert_allclose(traj["v_c"], v_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(traj["omega_c"], w_c, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(traj["z1"], v_c - traj["v"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(traj["z2"], w_c - traj["omega"], rtol=1e-12, atol=1e-12)


def test_recorded_backstepping_torques_are_eq_30_and_31_of_the_recorded_state(params):
    scenario = get_scenario("sinusoid", duration=2.0)
    g = BacksteppingGains.paper()
    traj = simulate(scenario, "backstepping", g, dt=1e-3)
    ref, e1, e2, e3 = rotate_errors(traj, scenario)
    v_r, w_r, v_r_dot, w_r_dot = ref[:, 3], ref[:, 4], ref[:, 5], ref[:, 6]
    v, w = traj["v"], traj["omega"]
    m, r, L, a, inertia = (
        params.mass,
        params.wheel_radius,
        params.track_width,
        params.com_offset,
        params.inertia,
    )
    j = m * a * a + inertia
    e1_dot = w * e2 + v_r * np.cos(e3) - v
    e2_dot = -w * e1 + v_r * np.sin(e3) - a * w
    e3_dot = w_r - w
    v_c_dot = v_r_dot * np.cos(e3) - v_r * np.sin(e3) * e3_dot + g.k1 * e1_dot
    w_c_dot = (
        w_r_dot
        + g.k2 * (v_r_dot * e2 + v_r * e2_dot)
        + g.k3 * (v_r_dot * np.sin(e3) + v_r * np.cos(e3) * e3_dot)
    )
    u1 = m * r * (-a * w**2 + v_c_dot + g.k4 * traj["z1"])  # eq. (23)
    u2 = 2 * r * j / L * (w_c_dot + m * a / j * v * w + g.k5 * traj["z2"])  # eq. (28)
    scale = np.max(np.abs(u1)) + np.max(np.abs(u2))
    np.testing.assert_allclose(traj["tau_r"], (u1 + u2) / 2, atol=1e-9 * scale)
    np.testing.assert_allclose(traj["tau_l"], (u1 - u2) / 2, atol=1e-9 * scale)


def test_recorded_pid_torques_follow_the_discrete_pid_law():
    """u = kp z + ki (sum of the earlier samples' z) dt + kd (z_k - z_{k-1}) / dt, derivative 0 at
    the first sample; u1 on z1, u2 on z2."""
    gains = PIDGains(
        k1=5.0, k2=8.0, k3=6.0, kp1=0.5, ki1=0.8, kd1=2e-3, kp2=4e-3, ki2=2e-3, kd2=1e-5
    )
    dt = 1e-3
    traj = simulate(get_scenario("sinusoid", duration=2.0), "pid", gains, dt=dt)
    assert not traj.diverged

    def law(z, kp, ki, kd):
        integral = np.concatenate([[0.0], np.cumsum(z)[:-1]]) * dt
        derivative = np.concatenate([[0.0], np.diff(z) / dt])
        return kp * z + ki * integral + kd * derivative

    u1 = law(traj["z1"], gains.kp1, gains.ki1, gains.kd1)
    u2 = law(traj["z2"], gains.kp2, gains.ki2, gains.kd2)
    scale = np.max(np.abs(u1)) + np.max(np.abs(u2))
    np.testing.assert_allclose(traj["tau_r"] + traj["tau_l"], u1, atol=1e-10 * scale)
    np.testing.assert_allclose(traj["tau_r"] - traj["tau_l"], u2, atol=1e-10 * scale)


# --- analytic command derivatives ----------------------------------------------------------------


def command_rates(traj, scenario, gains):
    """(v_c_dot, omega_c_dot) from velocity_command at each recorded sample."""
    ref = scenario.reference(traj["t"])
    a = scenario.plant.com_offset
    out = np.empty((traj.data.shape[0], 2))
    for k, row in enumerate(traj.data):
        e3 = row[10]
        out[k] = velocity_command(
            *gains.to_array()[:3],
            row[8],
            row[9],
            math.cos(e3),
            math.sin(e3),
            row[4],
            row[5],
            *ref[k, 3:7],
            a,
        )[2:]
    return out


@pytest.mark.parametrize("name", ["sinusoid", "figure-eight"])
def test_command_derivatives_match_finite_differences_of_the_recorded_commands(name):
    scenario = get_scenario(name, duration=2.0)
    gains = BacksteppingGains.paper()
    errors = []
    for dt in (5e-4, 2.5e-4):
        traj = simulate(scenario, "backstepping", gains, dt=dt)
        rates = command_rates(traj, scenario, gains)[1:-1]
        fd = np.column_stack([(traj[c][2:] - traj[c][:-2]) / (2 * dt) for c in ("v_c", "omega_c")])
        late = traj["t"][1:-1] > 0.1  # the first 0.1 s: torques jump by O(1) between samples
        err = np.max(np.abs(rates - fd)[late], axis=0) / np.max(np.abs(rates[late]), axis=0)
        assert np.all(err < 1e-3), err
        errors.append(err)
    ratio = errors[0] / errors[1]
    assert np.all((ratio > 3) & (ratio < 5)), ratio  # central differences: O(dt^2)


@pytest.mark.parametrize("name", ["paper-origin", "circle", "figure-eight", "sinusoid"])
def test_command_derivatives_are_the_rate_along_the_motion_pointwise(name):
    """Freeze (v, omega), move the posture along q_dot = J(q)(v, omega) and the reference time by
    +-h, and difference the commands v_c = v_r cos e3 + K1 e1, omega_c = omega_r + K2 v_r e2 +
    K3 v_r sin e3 (written out here)."""
    scenario = get_scenario(name)
    ref, a = scenario.reference, 0.03
    k1, k2, k3 = 4.0, 7.0, 3.0
    rng = np.random.default_rng(4)
    h = 1e-6

    def commands(q, t):
        x_r, y_r, th_r, v_r, w_r = ref(t)[:5]
        e1 = math.cos(q[2]) * (x_r - q[0]) + math.sin(q[2]) * (y_r - q[1])
        e2 = -math.sin(q[2]) * (x_r - q[0]) + math.cos(q[2]) * (y_r - q[1])
        e3 = th_r - q[2]
        return np.array(
            [v_r * math.cos(e3) + k1 * e1, w_r + k2 * v_r * e2 + k3 * v_r * math.sin(e3)]
        )

    for _ in range(10):
        t = rng.uniform(0.0, 15.0)
        q = rng.normal(size=3) * [1.0, 1.0, 2.0]
        v, w = rng.normal(size=2) * [1.0, 2.0]
        q_dot = np.array(
            [
                v * math.cos(q[2]) - a * w * math.sin(q[2]),
                v * math.sin(q[2]) + a * w * math.cos(q[2]),
                w,
            ]
        )
        fd = (commands(q + h * q_dot, t + h) - commands(q - h * q_dot, t - h)) / (2 * h)
        x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot = ref(t)
        e1, e2, e3 = tracking_error(*q, x_r, y_r, th_r)
        out = velocity_command(
            k1, k2, k3, e1, e2, math.cos(e3), math.sin(e3), v, w, v_r, w_r, v_r_dot, w_r_dot, a
        )
        np.testing.assert_allclose(out[:2], commands(q, t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(out[2:], fd, rtol=1e-6, atol=1e-6)


# --- the tracking error and its wrapping ---------------------------------------------------------


def test_tracking_error_is_the_reference_offset_in_the_robot_frame():
    rng = np.random.default_rng(5)
    for x, y, th, x_r, y_r, th_r in rng.normal(size=(20, 6)) * [2, 2, 5, 2, 2, 5]:
        rotation = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        e12 = rotation.T @ [x_r - x, y_r - y]
        e1, e2, e3 = tracking_error(x, y, th, x_r, y_r, th_r)
        np.testing.assert_allclose([e1, e2], e12, atol=1e-12)
        assert e3 == pytest.approx(float(numpy_wrap(th_r - th)), abs=1e-12)
        assert -math.pi < e3 <= math.pi


def test_wrap_angle_maps_to_half_open_interval_minus_pi_to_pi():
    angles = np.array([0.0, 1.0, -1.0, 3.0, -3.0, 4.0, -4.0, 10.0, -10.0, 100.0, 7 * math.pi])
    wrapped = np.array([wrap_angle(x) for x in angles])
    np.testing.assert_allclose(np.exp(1j * wrapped), np.exp(1j * angles), atol=1e-12)
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi


def test_heading_error_stays_wrapped_while_the_heading_winds_up():
    traj = simulate(get_scenario("circle", duration=20.0), "backstepping", dt=1e-3)
    theta, e3 = traj["theta"], traj["e3"]
    assert np.ptp(theta) > TWO_PI  # the robot has turned more than once
    assert np.all((e3 > -math.pi) & (e3 <= math.pi))
    ref = get_scenario("circle").reference(traj["t"])
    np.testing.assert_allclose(np.exp(1j * e3), np.exp(1j * (ref[:, 2] - theta)), atol=1e-9)


def test_heading_error_of_exactly_pi_is_reported_as_plus_pi():
    assert tracking_error(0.0, 0.0, math.pi, 0.0, 0.0, 0.0)[2] == math.pi
    flipped = Scenario("flipped", LineReference(heading=0.0, speed=1.0), (0.0, 0.0, math.pi), 0.01)
    assert simulate(flipped, "backstepping", dt=1e-3)["e3"][0] == math.pi


# --- PID design (eq. 12-16) ----------------------------------------------------------------------


def test_pole_placement_pid_reproduces_eq_15_and_16(params):
    g = design_pid(params)
    assert g.kp1 == pytest.approx(2 / 103, rel=1e-3)
    assert g.ki1 == pytest.approx(1.5625 / 103, rel=1e-3)
    assert g.kd1 == 0.0
    # our convention: loop 2 is +7159/(s + 23.33), so kp2 = (2 - 23.33)/7159 < 0; the paper
    # prints +21/7159 (rounded) in its opposite-sign convention
    assert g.kp2 == pytest.approx(-(23.33 - 2) / 7159, rel=1e-3)
    assert g.kp2 == pytest.approx(PAPER_LOOP2_SIGN * 21 / 7159, rel=0.02)
    assert g.ki2 == pytest.approx(1.5625 / 7159, rel=1e-3)
    assert g.kd2 == 0.0
    assert (g.k1, g.k2, g.k3) == (45.0, 20.0, 50.0)


def closed_loop_poles(numerator, denominator, kp, ki):
    """Roots of den(s) s + num(s) (kp s + ki): PI controller around plant num/den."""
    return np.roots(np.polyadd(np.polymul(denominator, [1, 0]), np.polymul(numerator, [kp, ki])))


def sorted_roots(roots):
    return roots[np.argsort(roots.imag)]


@pytest.mark.parametrize(
    ("b1", "b2", "pole2", "tol"),
    [
        pytest.param(None, None, None, 1e-9, id="exact-model"),
        pytest.param(103.0, 7159.0, 23.33, 5e-3, id="paper-rounding"),
    ],
)
def test_pole_placement_pid_puts_both_loops_at_minus_one_plus_minus_0_75j(
    params, b1, b2, pole2, tol
):
    b1 = params.v_gain if b1 is None else b1
    b2 = params.omega_gain if b2 is None else b2
    pole2 = params.coriolis * 1.4 if pole2 is None else pole2
    g = design_pid(params)
    target = np.array([-1 - 0.75j, -1 + 0.75j])
    loop1 = closed_loop_poles([b1], [1, 0], g.kp1, g.ki1)  # 103/s
    loop2 = closed_loop_poles([b2], [1, pole2], g.kp2, g.ki2)  # 7159/(s + 23.33)
    np.testing.assert_allclose(sorted_roots(loop1), target, atol=tol)
    np.testing.assert_allclose(sorted_roots(loop2), target, atol=tol)


@pytest.mark.parametrize(("settling_time", "damping", "v"), [(2.0, 0.6, 1.4), (8.0, 0.9, 0.7)])
def test_pole_placement_pid_meets_other_specifications(params, settling_time, damping, v):
    g = design_pid(params, settling_time=settling_time, damping=damping, v=v)
    sigma = 4.0 / settling_time
    wd = sigma * math.sqrt(1 / damping**2 - 1)
    target = np.array([-sigma - 1j * wd, -sigma + 1j * wd])
    loop1 = closed_loop_poles([params.v_gain], [1, 0], g.kp1, g.ki1)
    loop2 = closed_loop_poles([params.omega_gain], [1, params.coriolis * v], g.kp2, g.ki2)
    np.testing.assert_allclose(sorted_roots(loop1), target, atol=1e-9)
    np.testing.assert_allclose(sorted_roots(loop2), target, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"damping": 1.0}, r"^damping must be < 1 for complex poles, got 1\.0$"),
        ({"damping": 0.0}, r"^damping must be finite and > 0, got 0\.0$"),
        ({"settling_time": -4.0}, r"^settling_time must be finite and > 0 s, got -4\.0$"),
        ({"settling_time": float("nan")}, r"^settling_time must be .*, got nan$"),
    ],
)
def test_pole_placement_rejects_invalid_specifications(params, kwargs, message):
    with pytest.raises(ValueError, match=message):
        design_pid(params, **kwargs)


def test_paper_pid_gains_are_sec_6_2_mapped_through_the_loop2_sign():
    g = PIDGains.paper()
    assert PAPER_LOOP2_SIGN == -1.0
    assert (g.k1, g.k2, g.k3) == (45.0, 20.0, 50.0)
    assert (g.kp1, g.ki1, g.kd1) == (0.7596, 1.165, 0.0)
    assert g.kp2 == pytest.approx(2.613e-5, rel=1e-12)
    assert g.ki2 == pytest.approx(1.603e-3, rel=1e-12)
    assert g.kd2 == 0.0


def test_paper_backstepping_gains_are_sec_5():
    assert BacksteppingGains.paper().to_array().tolist() == [45.0, 20.0, 50.0, 200.0, 60.0]


# --- gain records ----------------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [BacksteppingGains, PIDGains])
def test_normalised_coordinates_map_log_uniformly_onto_the_bounds(cls):
    b = cls.bounds()
    k = b.shape[0]
    np.testing.assert_allclose(cls.denormalize(-np.ones(k)), b[:, 0], rtol=1e-12)
    np.testing.assert_allclose(cls.denormalize(np.ones(k)), b[:, 1], rtol=1e-12)
    np.testing.assert_allclose(cls.denormalize(np.zeros(k)), np.sqrt(b[:, 0] * b[:, 1]), rtol=1e-12)
    np.testing.assert_allclose(cls.denormalize(3 * np.ones(k)), b[:, 1], rtol=1e-12)  # clipped
    x = np.random.default_rng(6).uniform(-1, 1, size=(7, k))
    np.testing.assert_allclose(cls.normalize(cls.denormalize(x)), x, atol=1e-12)


@pytest.mark.parametrize("cls", [BacksteppingGains, PIDGains])
def test_gain_records_round_trip_through_arrays_and_dicts(cls):
    g = cls.from_array(cls.denormalize(np.linspace(-0.9, 0.9, len(cls.names()))))
    assert cls.from_array(g.to_array()) == g
    assert cls.from_dict(g.to_dict()) == g
    assert list(g.to_dict()) == list(cls.names())
