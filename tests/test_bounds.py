"""The optimal open-loop bounds (wmr_gym.bounds): a closed-form minimum time, replay through the
kernel, and the bound below every controller the project has."""

from __future__ import annotations

import math

import numpy as np
import pytest

import wmr_gym

pytest.importorskip("casadi")

from wmr_gym import bounds  # noqa: E402

LIMIT = 0.3  # N m per wheel


def _ahead(distance: float, speed: float) -> wmr_gym.Scenario:
    """The robot at rest at the origin facing +x; the reference runs along +x at ``speed``
    [m/s] from ``distance`` [m] ahead."""
    line = wmr_gym.LineReference(heading=0.0, speed=speed, start=(distance, 0.0))
    return wmr_gym.Scenario("ahead", line, (0.0, 0.0, 0.0), duration=2.0)


def _max_acceleration(params: wmr_gym.RobotParams) -> float:
    """With theta = omega = 0, eq. (9) is v_dot = (tau_R + tau_L) / (m r): at most 2 L / (m r)."""
    return 2.0 * LIMIT / (params.mass * params.wheel_radius)


@pytest.fixture(scope="module")
def ahead():
    return _ahead(0.5, 0.5)


def test_minimum_time_to_the_band_is_full_acceleration_from_rest(ahead):
    # the gap D + V t - A t^2 / 2 closes to the 0.02 m band at t = (V + sqrt(V^2 + 2 A (D - 0.02))) / A
    A, D, V = _max_acceleration(ahead.plant), 0.5, 0.5
    expected = (V + math.sqrt(V * V + 2.0 * A * (D - 0.02))) / A
    b = bounds.minimum_time(ahead, LIMIT)
    assert b.value == pytest.approx(expected, rel=1e-4)
    assert b.residual.value == 0.0  # the kernel's replay ends inside the band
    assert b.residual.end_state < 1e-8
    tau = b.held_torques()
    assert np.all(np.abs(tau) <= LIMIT) and np.mean(np.abs(tau) > 0.99 * LIMIT) > 0.9


def test_minimum_time_onto_the_reference_is_bang_bang(ahead):
    # double integrator p'' = -a, |a| <= A, from (p, p') = (D, V) to rest at 0: accelerate, then
    # brake, T = (V + 2 sqrt(V^2 / 2 + A D)) / A
    A, D, V = _max_acceleration(ahead.plant), 0.5, 0.5
    expected = (V + 2.0 * math.sqrt(V * V / 2.0 + A * D)) / A
    b = bounds.minimum_time(ahead, LIMIT, exact=True)
    assert b.value == pytest.approx(expected, rel=1e-3)
    assert b.residual.value < 1e-6
    u1 = b.held_torques().sum(axis=1)
    first, last = u1[: len(u1) // 3], u1[-len(u1) // 4 :]
    assert np.all(first > 1.9 * LIMIT) and np.all(last < -1.9 * LIMIT)
    assert b.convergence["intervals"] == 2 * b.intervals
    assert b.convergence["relative_change"] < 1e-2


def test_torque_rows_hold_from_their_time_to_the_next_and_replay_through_simulate(ahead):
    b = bounds.minimum_time(ahead, LIMIT)
    t = b.torques[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(b.value)
    assert np.allclose(np.diff(t), b.step) and np.isnan(b.torques[-1, 1:]).all()
    tr = wmr_gym.simulate(ahead, "torque", torques=b.held_torques(), torque_limit=LIMIT, dt=b.step)
    np.testing.assert_array_equal(tr.data, b.residual.trajectory.data)
    assert tr.duration == pytest.approx(b.value)


def _scores(scenario: str, controllers):
    for label, controller, gains in controllers:
        tr = wmr_gym.simulate(scenario, controller, gains, torque_limit=LIMIT)
        yield label, tr.metrics, float(wmr_gym.cost_from_metrics(tr.metrics))


def test_a_short_window_cost_bound_is_below_every_controller_on_paper_origin(every_controller):
    b = bounds.minimum_cost("paper-origin", LIMIT, window=0.2)
    assert math.isfinite(b.value) and b.value > 0
    assert b.residual.value < 1e-4 and b.residual.end_state < 1e-8
    for label, _, cost in _scores("paper-origin", every_controller):
        assert b.value <= cost, label


@pytest.mark.slow
@pytest.mark.parametrize("scenario, window", [("paper-origin", None), ("circle", 2.0)])
def test_bounds_are_below_every_controller(scenario, window, every_controller):
    # circle: the optimum keeps e_p of a few mm on the curve (centre of mass ahead of the axle),
    # so its cost never settles and the window is given; any window's bound is a lower bound
    cost = bounds.minimum_cost(scenario, LIMIT, window=window)
    band = bounds.minimum_time(scenario, LIMIT, guess=cost.residual.trajectory)
    for b in (cost, band):
        assert math.isfinite(b.value) and b.value > 0
        assert b.residual.end_state < 1e-6
    assert cost.residual.value < 1e-4 and band.residual.value == 0.0
    assert cost.convergence["relative_change"] < 1e-3
    if window is None:
        assert abs(cost.convergence["window_change"]) < bounds.WINDOW_CHANGE
    else:  # doubling the window at least doubles the bound: the ITAE keeps growing
        assert cost.convergence["value_doubled"] > 2.0 * cost.value
    for label, metrics, c in _scores(scenario, every_controller):
        assert cost.value <= c, label
        assert band.value <= metrics["settling_time_tracking"], label


def test_bad_input_is_refused_with_the_value_named():
    with pytest.raises(ValueError, match="torque_limit"):
        bounds.minimum_time("paper-origin", -1.0)
    with pytest.raises(ValueError, match="finite torque_limit"):
        bounds.minimum_cost("paper-origin", None)
    with pytest.raises(ValueError, match="unknown scenario"):
        bounds.minimum_cost("nowhere", LIMIT)
    with pytest.raises(ValueError, match="window"):
        bounds.minimum_cost("paper-origin", LIMIT, window=30.0)


def test_the_parallel_2n_check_gives_the_serial_numbers():
    serial = bounds.minimum_cost("paper-origin", LIMIT, window=0.1)
    parallel = bounds.minimum_cost("paper-origin", LIMIT, window=0.1, parallel=True)
    assert parallel.value == serial.value
    for key in ("value", "value_doubled", "windows_tried", "window_rule"):
        assert parallel.convergence[key] == serial.convergence[key], key
