"""Path references: piecewise quintics fitted to waypoints or samples, evaluated by the kernel's
reference code, checked against finite differences, the analytic circle and eq. (9)."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest
from numpy.polynomial import polynomial as poly

from wmr_gym import CircleReference, FigureEightReference, LineReference, Scenario
from wmr_gym.references import (
    N_REFERENCE_PARAMS,
    PATH,
    REFERENCE_KINDS,
    PathReference,
    feedforward_torques,
    path_vector_size,
    reference_rows,
)

# Columns of Reference.__call__.
X, Y, THETA, V, OMEGA, V_DOT, OMEGA_DOT = range(7)
H = 1e-5  # central-difference step [s]

GENTLE = [(0.0, 0.0), (2.0, 0.5), (4.0, 0.0), (6.0, -0.5), (8.0, 0.0)]
SQUARE = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 4.0)]  # 90 deg corners


@pytest.fixture(scope="module")
def gentle() -> PathReference:
    return PathReference.from_waypoints(GENTLE, 1.0)


@pytest.fixture(scope="module")
def square() -> PathReference:
    return PathReference.from_waypoints(SQUARE, 0.8)


def circle_samples(start: float = 0.0) -> tuple[CircleReference, np.ndarray, np.ndarray]:
    """100 Hz samples of the 2 m, 1 m/s circle over 20 s from ``start`` [s]."""
    circle = CircleReference(radius=2.0, speed=1.0)
    t = start + np.arange(2001) / 100.0
    return circle, t, circle(t)


@pytest.fixture(scope="module")
def circle_fit() -> tuple[CircleReference, PathReference]:
    circle, t, table = circle_samples()
    return circle, PathReference.from_samples(t, table[:, X], table[:, Y])


def heading_difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * (a - b)))


# --------------------------------------------------------------------------- waypoints


@pytest.mark.parametrize("points", [GENTLE, SQUARE], ids=["gentle", "square"])
def test_the_waypoint_curve_passes_through_every_waypoint(points):
    path = PathReference.from_waypoints(points, 1.0)
    at_breakpoints = path(np.array(path.breakpoints))[:, [X, Y]]
    for k, point in enumerate(points):
        miss = np.min(np.hypot(*(at_breakpoints - point).T))
        assert miss < 1e-9, f"waypoint {k} missed by {miss} m"
    np.testing.assert_allclose(path(0.0)[[X, Y]], points[0], atol=1e-12)
    np.testing.assert_allclose(path(path.duration)[[X, Y]], points[-1], atol=1e-9)


@pytest.mark.parametrize(
    ("points", "speed", "spread"),
    [(GENTLE, 1.0, 1e-4), (SQUARE, 0.8, 1e-3)],  # measured: 1.5e-6 and 2.6e-5
    ids=["gentle", "square"],
)
def test_the_waypoint_curve_keeps_the_requested_speed(points, speed, spread):
    path = PathReference.from_waypoints(points, speed)
    t = np.linspace(0.0, path.duration, 20001)
    table = path(t)
    assert np.max(np.abs(table[:, V] / speed - 1.0)) < spread
    # the speed of the positions themselves, and the time the arc length takes at that speed
    travelled = np.sum(np.hypot(np.diff(table[:, X]), np.diff(table[:, Y])))
    assert path.duration == pytest.approx(travelled / speed, rel=1e-6)


def test_the_waypoint_curve_leaves_and_arrives_along_the_end_chords_without_acceleration():
    path = PathReference.from_waypoints(SQUARE, 0.8)
    first, last = path(0.0), path(path.duration)
    assert first[THETA] == pytest.approx(0.0, abs=1e-12)  # first chord along +x
    assert last[THETA] == pytest.approx(math.pi / 2, abs=1e-9)  # last chord along +y
    for row in (first, last):
        assert row[V] == pytest.approx(0.8, rel=1e-12)
        np.testing.assert_allclose(row[[OMEGA, V_DOT]], 0.0, atol=1e-9)


def test_a_hairpin_keeps_a_nearly_constant_speed():
    """Samples crowd at the tip of a 169 deg turn, where an even spread left 34 % of the speed."""
    path = PathReference.from_waypoints([(0.0, 0.0), (4.0, 0.0), (0.0, 0.8)], 1.0)
    speed = path(np.linspace(0.0, path.duration, 20001))[:, V]
    assert np.max(np.abs(speed - 1.0)) < 0.01  # measured 0.4 %


# --------------------------------------------------------------------------- the kernel's view


def central_difference(path, column, t):
    delta = path(t + H)[:, column] - path(t - H)[:, column]
    if column == THETA:
        delta = heading_difference(path(t + H)[:, column], path(t - H)[:, column])
    return delta / (2.0 * H)


@pytest.mark.parametrize("name", ["gentle", "square", "circle_fit"])
def test_reference_velocities_match_finite_differences_of_the_curve(name, request):
    path = request.getfixturevalue(name)
    path = path[1] if isinstance(path, tuple) else path
    # interior times, including each side of some breakpoints
    b = np.array(path.breakpoints[1:-1:3])
    t = np.sort(np.concatenate([np.linspace(0.05, path.duration - 0.05, 97), b - 2e-4, b + 2e-4]))
    table = path(t)
    np.testing.assert_allclose(
        central_difference(path, X, t), table[:, V] * np.cos(table[:, THETA]), atol=1e-7
    )
    np.testing.assert_allclose(
        central_difference(path, Y, t), table[:, V] * np.sin(table[:, THETA]), atol=1e-7
    )
    for column, rate in ((THETA, OMEGA), (V, V_DOT), (OMEGA, OMEGA_DOT)):
        np.testing.assert_allclose(
            central_difference(path, column, t), table[:, rate], rtol=1e-6, atol=1e-6
        )


@pytest.mark.parametrize("name", ["square", "circle_fit"])
def test_the_curve_is_c4_and_the_reference_continuous_across_breakpoints(name, request):
    path = request.getfixturevalue(name)
    path = path[1] if isinstance(path, tuple) else path
    b = np.array(path.breakpoints)
    h = np.diff(b)
    for coefficients in (np.array(path.x_coefficients), np.array(path.y_coefficients)):
        for k in range(5):
            left = [poly.polyval(h[i], poly.polyder(coefficients[i], k)) for i in range(len(h) - 1)]
            right = coefficients[1:, k] * math.factorial(k)
            scale = max(1.0, float(np.max(np.abs(right))))
            np.testing.assert_allclose(left, right, atol=1e-9 * scale, err_msg=f"derivative {k}")
    before, after = path(b[1:-1] - 1e-9), path(b[1:-1] + 1e-9)
    np.testing.assert_allclose(before, after, atol=1e-6)


def test_the_parameter_vector_is_n_breakpoints_then_x_and_y_coefficients_per_interval(square):
    vector = square.to_array()
    n = square.n_intervals
    assert vector.size == path_vector_size(n) == 2 + 13 * n > N_REFERENCE_PARAMS
    assert vector[0] == n
    np.testing.assert_array_equal(vector[1 : n + 2], square.breakpoints)
    i = n // 2
    base = n + 2 + 12 * i
    t = square.breakpoints[i] + 0.3 * (square.breakpoints[i + 1] - square.breakpoints[i])
    s = t - square.breakpoints[i]
    row = square(t)
    assert row[X] == pytest.approx(poly.polyval(s, vector[base : base + 6]), abs=1e-13)
    assert row[Y] == pytest.approx(poly.polyval(s, vector[base + 6 : base + 12]), abs=1e-13)
    assert REFERENCE_KINDS["path"] == PATH == square.kind == 4


@pytest.mark.parametrize("name", ["square", "circle_fit"])
def test_beyond_its_ends_the_path_goes_straight_on_at_its_end_velocity(name, request):
    path = request.getfixturevalue(name)
    path = path[1] if isinstance(path, tuple) else path
    for edge, direction in ((path.breakpoints[-1], 1.0), (path.breakpoints[0], -1.0)):
        end = path(edge)
        for d in (1e-6, 0.5, 7.0):
            row = path(edge + direction * d)
            step = direction * d * end[V] * np.array([math.cos(end[THETA]), math.sin(end[THETA])])
            np.testing.assert_allclose(row[[X, Y]], end[[X, Y]] + step, atol=1e-12 * (1 + d))
            assert row[THETA] == pytest.approx(end[THETA], abs=1e-12)
            assert row[V] == pytest.approx(end[V], rel=1e-12)
            assert row[OMEGA] == row[V_DOT] == row[OMEGA_DOT] == 0.0


def test_reference_rows_pad_every_vector_to_the_widest(square):
    circle = CircleReference(radius=1.5, speed=0.7)
    kinds, rows = reference_rows([circle, square, LineReference()])
    assert kinds.dtype == np.int64 and kinds.tolist() == [1, PATH, 0]
    assert rows.dtype == np.float64 and rows.shape == (3, square.to_array().size)
    np.testing.assert_array_equal(rows[1], square.to_array())
    np.testing.assert_array_equal(rows[0, :N_REFERENCE_PARAMS], circle.to_array())
    assert not rows[0, N_REFERENCE_PARAMS:].any() and not rows[2, N_REFERENCE_PARAMS:].any()
    kinds, rows = reference_rows([circle])  # analytic kinds alone keep the old width
    assert rows.shape == (1, N_REFERENCE_PARAMS)


def test_reference_rows_refuse_a_reference_of_unknown_kind():
    with pytest.raises(ValueError, match="unknown reference kind None of str"):
        reference_rows([CircleReference(), "circle"])


# --------------------------------------------------------------------------- samples


def test_a_fit_to_circle_samples_reproduces_the_circle(circle_fit):
    circle, path = circle_fit
    t = np.linspace(0.0, 20.0, 4001)
    want, got = circle(t), path(t)
    error = np.abs(got - want)
    error[:, THETA] = np.abs(heading_difference(got[:, THETA], want[:, THETA]))
    # measured: 1.7e-8 m, 6.2e-7 rad, 1.3e-7 m/s, 9.5e-6 rad/s, 2.9e-6 m/s^2, 6.2e-5 rad/s^2
    bounds = {X: 1e-7, Y: 1e-7, THETA: 3e-6, V: 1e-6, OMEGA: 5e-5, V_DOT: 2e-5, OMEGA_DOT: 3e-4}
    for column, bound in bounds.items():
        assert np.max(error[:, column]) < bound, (column, np.max(error[:, column]))
    assert path.duration == 20.0 and path.n_intervals == 40  # knots every 0.5 s


def test_a_fit_starts_its_time_at_the_first_sample():
    circle, t, table = circle_samples(start=5.0)
    path = PathReference.from_samples(t, table[:, X], table[:, Y])
    assert path.breakpoints[0] == 0.0 and path.duration == pytest.approx(20.0)
    np.testing.assert_allclose(path(0.0)[[X, Y]], circle(5.0)[[X, Y]], atol=1e-7)
    np.testing.assert_allclose(path(10.0)[[X, Y]], circle(15.0)[[X, Y]], atol=1e-7)


def test_sparse_samples_get_fewer_knots_and_are_still_followed_closely():
    """A planner's 15 samples over 10 s: every knot interval keeps at least 6 of them."""
    t = np.linspace(0.0, 10.0, 15)
    x, y = t, np.sin(0.4 * t)
    path = PathReference.from_samples(t, x, y)
    assert path.n_intervals <= 15 // 6
    np.testing.assert_allclose(path(t)[:, [X, Y]], np.column_stack([x, y]), atol=2e-3)


# --------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([(0, 0), (1, 0)], r"^a path needs at least 3 waypoints, got 2$"),
        ([(0, 0), (1, 0), (1, 0), (2, 1)], r"^waypoint 2 repeats waypoint 1"),
        ([(0, 0), (1, 0), (2, 0), (0, 0.1), (-1, 0.2)], r"turns back by 177\.\d deg at waypoint 2"),
        ([(0, 0), (1, 0), (2, 1), (math.nan, 1), (4, 0)], r"^waypoint 3 is not finite"),
        ([(0, 0), (1, math.inf), (2, 1)], r"^waypoint 1 is not finite"),
        ([(0, 0, 0), (1, 0, 0), (2, 1, 0)], r"must be an \(n, 2\) array"),
        ([("a", "b"), (1, 0), (2, 1)], r"^waypoints must be real numbers"),
    ],
)
def test_bad_waypoints_raise_value_error_naming_the_waypoint(points, message):
    with pytest.raises(ValueError, match=message):
        PathReference.from_waypoints(points, 1.0)


def test_a_turn_just_under_the_cusp_limit_is_accepted():
    turn = math.radians(165.0)
    PathReference.from_waypoints([(0, 0), (1, 0), (1 + math.cos(turn), math.sin(turn))], 1.0)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, math.inf])
def test_the_speed_must_be_finite_and_positive(speed):
    with pytest.raises(ValueError, match=r"^speed must be finite and > 0 m/s, got"):
        PathReference.from_waypoints(GENTLE, speed)


def _moving_samples():
    t = np.arange(100) / 10.0
    return t, t.copy(), np.sin(0.3 * t)


@pytest.mark.parametrize(
    ("spoil", "message"),
    [
        (lambda t, x, y: (t, x.__setitem__(7, math.nan), y), r"^sample 7 is not finite"),
        (lambda t, x, y: (t, x, y.__setitem__(3, -math.inf)), r"^sample 3 is not finite"),
        (lambda t, x, y: t.__setitem__(5, t[4]), r"t\[5\] = 0\.4 s follows t\[4\] = 0\.4 s"),
        (lambda t, x, y: t.__setitem__(9, 0.1), r"t\[9\] = 0\.1 s follows t\[8\] = 0\.8 s"),
    ],
)
def test_bad_samples_raise_value_error_naming_the_sample(spoil, message):
    t, x, y = _moving_samples()
    spoil(t, x, y)
    with pytest.raises(ValueError, match=message):
        PathReference.from_samples(t, x, y)


def test_too_few_or_mismatched_samples_are_refused():
    with pytest.raises(ValueError, match=r"^a path fit needs at least 6 samples .*got 5$"):
        PathReference.from_samples(range(5), range(5), range(5))
    with pytest.raises(ValueError, match=r"1-D and of one length"):
        PathReference.from_samples(range(8), range(8), range(7))
    with pytest.raises(ValueError, match=r"^knot_spacing must be finite and > 0 s"):
        PathReference.from_samples(*_moving_samples(), knot_spacing=0.0)


@pytest.mark.parametrize(
    ("x_of_t", "low", "high"),
    [
        (lambda t: np.minimum(t, 4.0) + np.maximum(t - 6.0, 0.0), 400, 600),  # stops 4-6 s
        (lambda t: 2.0 - np.abs(t - 5.0), 450, 550),  # reverses at 5 s
    ],
    ids=["stop", "reversal"],
)
def test_samples_that_stop_or_reverse_are_refused_near_the_stop(x_of_t, low, high):
    t = np.arange(1001) / 100.0
    with pytest.raises(ValueError, match=r"almost stops near sample (\d+)") as caught:
        PathReference.from_samples(t, x_of_t(t), np.zeros_like(t))
    index = int(caught.value.args[0].split("sample ")[1].split()[0])
    assert low <= index <= high


def test_a_direct_path_must_move_and_have_increasing_breakpoints():
    still = [[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]]
    with pytest.raises(ValueError, match=r"^the path almost stops at t = 0 s"):
        PathReference((0.0, 1.0), still, still)
    moving = [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]] * 2
    with pytest.raises(ValueError, match=r"breakpoint 2 \(1\.0 s\) follows 1\.0 s"):
        PathReference((0.0, 1.0, 1.0), moving, moving)
    with pytest.raises(ValueError, match=r"x coefficients must have shape \(1, 6\)"):
        PathReference((0.0, 1.0), [[0.0, 1.0]], moving[:1])
    with pytest.raises(ValueError, match=r"^y coefficient row 0 is not finite"):
        PathReference((0.0, 1.0), moving[:1], [[0.0, math.nan, 0, 0, 0, 0]])


# --------------------------------------------------------------------------- records


def test_a_path_round_trips_through_json_bit_for_bit(square):
    record = json.loads(json.dumps(square.to_dict()))
    assert record["kind"] == "path" and isinstance(record["breakpoints"][0], float)
    rebuilt = PathReference.from_dict(record)
    assert rebuilt.to_array().tobytes() == square.to_array().tobytes()
    assert rebuilt == square and hash(rebuilt) == hash(square)
    del record["kind"]  # a caller that dispatches on the kind may strip it
    assert PathReference.from_dict(record) == square


def test_a_scenario_holding_a_path_pickles_and_compares(square):
    scenario = Scenario("square", square, (0.0, -0.1, 0.0), duration=5.0)
    copy = pickle.loads(pickle.dumps(scenario))
    assert copy == scenario and copy.reference.to_array().tobytes() == square.to_array().tobytes()
    assert scenario != scenario.with_options(reference=PathReference.from_waypoints(SQUARE, 0.7))
    assert "PathReference(" in repr(scenario) and "intervals" in repr(square)


@pytest.mark.parametrize(
    "record",
    [
        {"kind": "circle", "breakpoints": [0, 1], "x_coefficients": [], "y_coefficients": []},
        {"breakpoints": [0.0, 1.0]},
        {"kind": "path", "breakpoints": [0, 1], "x_coefficients": [[0, 1]], "y_coefficients": []},
        [1, 2, 3],
    ],
)
def test_a_bad_path_record_is_refused(record):
    with pytest.raises(ValueError, match="path record"):
        PathReference.from_dict(record)


# --------------------------------------------------------------------------- feedforward torque


def test_a_straight_path_at_constant_speed_needs_no_torque(params):
    path = PathReference.from_waypoints([(0, 0), (1, 1), (2.5, 2.5), (3, 3)], 1.2)
    assert path.peak_feedforward_torque(params) < 1e-9


def test_the_peak_torque_of_a_circle_fit_is_the_analytic_one(params, circle_fit):
    """On a circle v_dot = omega_dot = 0, so eq. (9) asks u1 = tau_R + tau_L = -m r a omega^2 and
    u2 = tau_R - tau_L = 2 r m a v omega / L: the outer wheel needs m r a omega (omega + 2 v / L) / 2."""
    m, r, a, L = params.mass, params.wheel_radius, params.com_offset, params.track_width
    v, omega = 1.0, 1.0 / 2.0
    expected = m * r * a * omega * (omega + 2.0 * v / L) / 2.0
    _, path = circle_fit
    assert path.peak_feedforward_torque(params) == pytest.approx(expected, rel=1e-3)
    assert path.peak_feedforward_torque(params, step=0.5) == pytest.approx(expected, rel=1e-3)


def test_feedforward_torques_reproduce_the_reference_accelerations(params, design):
    """The independent model of conftest, driven by the torques on the reference's own (v, omega),
    gives back (v_r_dot, omega_r_dot): on a fit with varying speed and on an analytic reference."""
    eight = FigureEightReference(amplitude_x=2.0, amplitude_y=1.0, period=12.0)
    t = np.arange(0.0, 12.0, 0.05)
    fit = PathReference.from_samples(t, eight(t)[:, X], eight(t)[:, Y])
    for reference in (fit, eight):
        times = np.linspace(0.5, 11.0, 211)
        table = reference(times)
        tau_r, tau_l = feedforward_torques(reference, params, times)
        v_dot, omega_dot = design.velocity_rates(table[:, V], table[:, OMEGA], tau_r, tau_l)
        np.testing.assert_allclose(v_dot, table[:, V_DOT], atol=1e-12)
        np.testing.assert_allclose(omega_dot, table[:, OMEGA_DOT], atol=1e-9)
        assert np.ptp(table[:, V]) > 0.1  # the speed varies, so v_dot takes part


def test_the_peak_torque_needs_robot_parameters_and_a_positive_step(square, params):
    with pytest.raises(TypeError, match="params must be a RobotParams"):
        square.peak_feedforward_torque("paper")
    with pytest.raises(ValueError, match=r"^step must be finite and > 0 s"):
        square.peak_feedforward_torque(params, step=-0.01)
