"""Metrics: definitions on hand-made trajectories with known answers, on simulated runs against a
numpy transcription of the definitions, divergence and torque limits; the cost built on them."""

import math
import re

import numpy as np
import pytest

import wmr_gym.metrics
from wmr_gym import (
    CostWeights,
    Trajectory,
    compute_metrics,
    cost_from_metrics,
    get_scenario,
    rollout,
    simulate,
)
from wmr_gym.kernel import METRIC_NAMES, TRAJECTORY_COLUMNS


def synthetic(dt, n_steps, diverged=False, **columns):
    """A Trajectory of n_steps + 1 samples t_k = k dt; columns given as functions of t or
    constants, the others zero."""
    t = np.arange(n_steps + 1) * dt
    data = np.zeros((n_steps + 1, len(TRAJECTORY_COLUMNS)))
    data[:, 0] = t
    for name, value in columns.items():
        data[:, TRAJECTORY_COLUMNS.index(name)] = value(t) if callable(value) else value
    return Trajectory(
        scenario="synthetic",
        controller="backstepping",
        gains={},
        dt=dt,
        n_steps=n_steps,
        diverged=diverged,
        data=data,
    )


def first_grid_time_at_or_after(t, dt):
    return math.ceil(t / dt) * dt


# --- settling times -------------------------------------------------------------------------------


def test_tracking_settling_time_of_an_exponentially_decaying_position_error():
    dt, rate, e0 = 0.01, 2.0, 1.0
    decay = lambda t: e0 * np.exp(-rate * t)  # noqa: E731
    traj = synthetic(dt, 500, e1=lambda t: 0.6 * decay(t), e2=lambda t: -0.8 * decay(t))
    expected = first_grid_time_at_or_after(math.log(e0 / 0.02) / rate, dt)  # 1.96 s
    assert compute_metrics(traj)["settling_time_tracking"] == pytest.approx(expected, abs=1e-9)


def test_tracking_settling_waits_for_the_slower_of_position_and_heading():
    dt = 0.01
    traj = synthetic(dt, 500, e1=lambda t: np.exp(-2.0 * t), e3=lambda t: -0.5 * np.exp(-1.0 * t))
    expected = first_grid_time_at_or_after(math.log(0.5 / 0.02) / 1.0, dt)  # 3.22 s
    assert compute_metrics(traj)["settling_time_tracking"] == pytest.approx(expected, abs=1e-9)


def test_velocity_settling_time_is_the_two_percent_time_of_the_slower_velocity_error():
    dt = 0.01
    traj = synthetic(
        dt, 500, z1=lambda t: 2.0 * np.exp(-3.0 * t), z2=lambda t: -0.4 * np.exp(-1.5 * t)
    )
    # 2% of each error's own peak, whatever its amplitude: t = ln(50) / rate
    expected = first_grid_time_at_or_after(math.log(50.0) / 1.5, dt)  # 2.61 s
    assert compute_metrics(traj)["settling_time_velocity"] == pytest.approx(expected, abs=1e-9)
    z1_only = synthetic(dt, 500, z1=lambda t: 2.0 * np.exp(-3.0 * t))
    assert compute_metrics(z1_only)["settling_time_velocity"] == pytest.approx(
        first_grid_time_at_or_after(math.log(50.0) / 3.0, dt), abs=1e-9
    )


def test_a_late_excursion_resets_the_settling_time():
    dt = 0.01
    bump = lambda t: np.where(np.abs(t - 3.0) < 1e-9, 0.5, 0.0)  # noqa: E731
    traj = synthetic(dt, 500, e2=bump, z1=lambda t: 1.0 * (t == 0) + bump(t))
    m = compute_metrics(traj)
    assert m["settling_time_tracking"] == pytest.approx(3.01, abs=1e-9)
    assert m["settling_time_velocity"] == pytest.approx(3.01, abs=1e-9)


def test_errors_that_never_settle_give_the_whole_duration():
    traj = synthetic(0.01, 300, e1=0.5, z1=1.0, z2=lambda t: np.cos(t))
    m = compute_metrics(traj)
    assert m["settling_time_tracking"] == pytest.approx(3.0)
    assert m["settling_time_velocity"] == pytest.approx(3.0)


def test_errors_within_tolerance_from_the_start_settle_at_zero():
    m = compute_metrics(synthetic(0.01, 300, e1=0.01, e3=-0.015))
    assert m["settling_time_tracking"] == 0.0
    assert m["settling_time_velocity"] == 0.0  # z identically zero


def test_a_diverged_run_reports_the_whole_duration_as_settling_time():
    m = compute_metrics(synthetic(0.01, 300, diverged=True))
    assert m["diverged"] is True
    assert m["settling_time_tracking"] == pytest.approx(3.0)
    assert m["settling_time_velocity"] == pytest.approx(3.0)


# --- integrals, peaks, final values --------------------------------------------------------------


def test_iae_and_itae_of_constant_errors():
    T, e, h = 4.0, 0.3, 0.2
    m = compute_metrics(synthetic(0.01, 400, e1=e, e3=-h))
    assert m["iae_position"] == pytest.approx(e * T, rel=1e-12)
    assert m["itae_position"] == pytest.approx(e * T**2 / 2, rel=1e-12)
    assert m["iae_heading"] == pytest.approx(h * T, rel=1e-12)
    assert m["itae_heading"] == pytest.approx(h * T**2 / 2, rel=1e-12)


def test_itae_of_an_exponential_error_matches_its_integral():
    # integral of t e0 exp(-t/tau) over [0, T] = e0 tau^2 (1 - (1 + T/tau) exp(-T/tau))
    dt, T, e0, tau = 1e-3, 3.0, 0.7, 0.5
    m = compute_metrics(synthetic(dt, 3000, e2=lambda t: e0 * np.exp(-t / tau)))
    x = T / tau
    assert m["itae_position"] == pytest.approx(e0 * tau**2 * (1 - (1 + x) * math.exp(-x)), rel=1e-6)
    assert m["iae_position"] == pytest.approx(e0 * tau * (1 - math.exp(-x)), rel=1e-6)


def test_energy_of_constant_torques_counts_the_held_intervals_only():
    T, tau = 2.0, 0.4
    traj = synthetic(0.01, 200, tau_r=tau, tau_l=tau)
    assert compute_metrics(traj)["energy"] == pytest.approx(2 * tau**2 * T, rel=1e-12)
    # the last sample's torque would act after the horizon: it adds no energy
    traj.data[-1, TRAJECTORY_COLUMNS.index("tau_r")] = 1e3
    assert compute_metrics(traj)["energy"] == pytest.approx(2 * tau**2 * T, rel=1e-12)
    unequal = synthetic(0.01, 200, tau_r=0.3, tau_l=-0.1)
    assert compute_metrics(unequal)["energy"] == pytest.approx((0.09 + 0.01) * T, rel=1e-12)


def test_peak_torque_is_the_largest_magnitude_on_either_wheel():
    traj = synthetic(
        0.01, 100, tau_r=lambda t: 0.5 * np.sin(t), tau_l=lambda t: np.where(t == 0.5, -3.0, 0.1)
    )
    assert compute_metrics(traj)["peak_torque"] == pytest.approx(3.0)


def test_final_errors_are_the_last_sample_magnitudes():
    traj = synthetic(0.01, 100, e1=lambda t: 0.3 * t, e2=lambda t: -0.4 * t, e3=lambda t: -0.1 * t)
    m = compute_metrics(traj)
    assert m["final_position_error"] == pytest.approx(0.5)
    assert m["final_heading_error"] == pytest.approx(0.1)


def test_trajectory_metrics_property_gives_the_closed_form_values_in_the_documented_order():
    """1 s of e1 = exp(-t) [m], z2 = exp(-t) [rad/s] and tau_R = 0.2 N m held, at dt = 10 ms."""
    dt, decay = 0.01, lambda t: np.exp(-t)  # noqa: E731
    m = synthetic(dt, 100, e1=decay, tau_r=0.2, z2=decay).metrics
    bullets = re.findall(r"^- .*?(?=^- |\Z)", wmr_gym.metrics.__doc__, re.M | re.S)
    documented = [n for b in bullets for n in re.findall(r"``([a-z_]+)``", b) if n != "diverged"]
    assert list(m) == [*documented, "diverged"]  # the module docstring's order, diverged last
    # trapezoid rule on smooth integrands: error O(dt^2), below 1e-4 relative here
    assert m["iae_position"] == pytest.approx(1 - math.exp(-1), rel=1e-4)
    assert m["itae_position"] == pytest.approx(1 - 2 * math.exp(-1), rel=1e-4)
    assert m["iae_heading"] == m["itae_heading"] == 0.0
    assert m["energy"] == pytest.approx(0.2**2 * 1.0, rel=1e-12)
    assert m["peak_torque"] == pytest.approx(0.2, rel=1e-15)
    assert m["final_position_error"] == pytest.approx(math.exp(-1), rel=1e-12)
    assert m["final_heading_error"] == 0.0
    # e_p = exp(-t) > 0.02 m and |z2| > 2% of its peak (exp(-t) > 0.02) all through: unsettled
    assert m["settling_time_tracking"] == pytest.approx(1.0)
    assert m["settling_time_velocity"] == pytest.approx(1.0)
    assert m["diverged"] is False


@pytest.mark.parametrize(
    ("name", "controller"), [("paper-origin", "backstepping"), ("sinusoid", "pid")]
)
def test_metrics_of_a_simulated_run_match_their_definitions(name, controller):
    traj = simulate(get_scenario(name, duration=4.0), controller, dt=1e-3)
    m = compute_metrics(traj)
    t, dt = traj["t"], traj.dt
    e_p = np.hypot(traj["e1"], traj["e2"])
    e_h = np.abs(traj["e3"])
    assert m["iae_position"] == pytest.approx(np.trapezoid(e_p, t), rel=1e-10)
    assert m["itae_position"] == pytest.approx(np.trapezoid(t * e_p, t), rel=1e-10)
    assert m["iae_heading"] == pytest.approx(np.trapezoid(e_h, t), rel=1e-10)
    assert m["itae_heading"] == pytest.approx(np.trapezoid(t * e_h, t), rel=1e-10)
    held = slice(0, -1)
    energy = np.sum((traj["tau_r"][held] ** 2 + traj["tau_l"][held] ** 2) * dt)
    assert m["energy"] == pytest.approx(energy, rel=1e-10)
    assert m["peak_torque"] == pytest.approx(
        max(np.max(np.abs(traj["tau_r"])), np.max(np.abs(traj["tau_l"]))), rel=1e-15
    )
    assert m["final_position_error"] == pytest.approx(e_p[-1], rel=1e-12, abs=1e-15)
    assert m["final_heading_error"] == pytest.approx(e_h[-1], rel=1e-12, abs=1e-15)

    def settling(unsettled):
        late = np.flatnonzero(unsettled)
        return min((late[-1] + 1) * dt, traj.duration) if late.size else 0.0

    assert m["settling_time_tracking"] == pytest.approx(settling((e_p > 0.02) | (e_h > 0.02)))
    z1, z2 = np.abs(traj["z1"]), np.abs(traj["z2"])
    velocity_unsettled = (z1 > 0.02 * z1.max()) | (z2 > 0.02 * z2.max())
    assert m["settling_time_velocity"] == pytest.approx(settling(velocity_unsettled))


# --- divergence and torque limits ------------------------------------------------------------------


def test_a_diverging_run_is_flagged_with_finite_metrics_and_full_duration_settling():
    """The paper's gains on paper-offset with unbounded torque at dt = 1 ms (omega_dot =
    -c v omega is stiff at the commanded v ~ -500 m/s)."""
    traj = simulate("paper-offset", "backstepping", dt=1e-3)
    assert traj.diverged
    assert traj.data.shape[0] < traj.n_steps + 1  # stopped at the last finite sample
    assert np.all(np.isfinite(traj.data))
    for metrics in (
        compute_metrics(traj),
        {
            k: v[0]
            for k, v in rollout("paper-offset", "backstepping", [[45, 20, 50, 200, 60]]).items()
        },
    ):
        assert metrics["diverged"]
        assert metrics["settling_time_velocity"] == pytest.approx(20.0)
        assert metrics["settling_time_tracking"] == pytest.approx(20.0)
        values = np.array([metrics[k] for k in METRIC_NAMES], dtype=float)
        assert np.all(np.isfinite(values))


def test_the_same_run_converges_with_a_ten_times_smaller_step():
    traj = simulate(get_scenario("paper-offset", duration=6.0), "backstepping", dt=1e-4)
    assert not traj.diverged
    assert traj.metrics["settling_time_tracking"] < 6.0
    assert traj.metrics["final_position_error"] < 0.02


@pytest.mark.parametrize(("name", "limit"), [("paper-origin", 0.5), ("paper-offset", 1.0)])
def test_torque_limit_is_respected_and_active(name, limit):
    scenario = get_scenario(name, duration=3.0)
    free = simulate(scenario, "backstepping", dt=1e-3)
    assert free.metrics["peak_torque"] > limit
    traj = simulate(scenario, "backstepping", dt=1e-3, torque_limit=limit)
    assert np.max(np.abs(traj.data[:, [6, 7]])) <= limit
    assert traj.metrics["peak_torque"] == pytest.approx(limit, rel=1e-15)
    batch = rollout(
        scenario,
        "backstepping",
        np.array([[45, 20, 50, 200, 60], [5, 5, 5, 50, 50]]),
        torque_limit=limit,
    )
    assert np.all(batch["peak_torque"] <= limit)


# --- the tuning cost -----------------------------------------------------------------------------


def test_cost_is_the_weighted_sum_capped_below_the_divergence_penalty():
    w = CostWeights(position=1.0, heading=0.5, energy=0.1, diverged_penalty=100.0)
    metrics = {
        "itae_position": np.array([1.0, 1.0, 1e3, 1.0]),
        "itae_heading": np.array([2.0, 2.0, 0.0, 2.0]),
        "energy": np.array([10.0, 10.0, 0.0, 10.0]),
        "diverged": np.array([False, True, False, False]),
    }
    cost = cost_from_metrics(metrics, w)
    np.testing.assert_allclose(cost, [1.0 + 1.0 + 1.0, 100.0, 50.0, 3.0])
    assert np.all(cost[~metrics["diverged"]] < w.diverged_penalty)


@pytest.mark.parametrize("field", ["position", "heading", "energy", "diverged_penalty"])
def test_invalid_cost_weights_raise_value_error_naming_them(field):
    with pytest.raises(ValueError, match=rf"^cost weight {field} must be .*, got -1\.0$"):
        CostWeights(**{field: -1.0})
