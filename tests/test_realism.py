"""Realism options, each against an independent expectation: analytic solutions for a disturbance
and for viscous friction, the energy balance with friction and a disturbance, the speed limit,
the delay's exact shift, the noise statistics, mismatch in the plant alone, and seeded noise
that does not depend on the batch layout. With every option off nothing changes."""

from __future__ import annotations

import math

import conftest
import numpy as np
import pytest

from wmr_gym import RobotParams, get_scenario, kernel, rollout, simulate
from wmr_gym.controllers import BacksteppingGains, PIDGains
from wmr_gym.realism import STREAM, Realism
from wmr_gym.realism_kernel import normal_draw
from wmr_gym.simulation import build_batch

PAPER = RobotParams.paper()
J = PAPER.mass * PAPER.com_offset**2 + PAPER.inertia  # m a^2 + I


def paper_open_loop(realism, state0, torques, dt, n_steps):
    """The shared open-loop plant (``conftest``) of the paper's robot with these options."""
    return conftest.open_loop_states(PAPER, state0, torques, dt, n_steps, realism)


def test_default_realism_is_off_and_changes_no_bit():
    assert not Realism().active
    base = get_scenario("circle", duration=2.0)
    same = base.with_options(realism=Realism(smoothing=0.3, cutoff=5.0, seed=9))
    for controller in ("backstepping", "pid"):
        a = simulate(base, controller, torque_limit=0.3)
        b = simulate(same, controller, torque_limit=0.3)
        assert a.data.tobytes() == b.data.tobytes()


def test_constant_disturbance_on_a_robot_at_rest_gives_the_analytic_acceleration():
    """Equal disturbance torques d on both wheels, no command: v_dot = 2 d / (m r), omega stays
    0 (RK4 is exact on this linear motion); unequal ones start omega_dot = L (dR - dL) / (2 r J)."""
    d, dt, n = 0.01, 1e-3, 500
    realism = Realism(disturbance="constant", disturbance_torque=(d, d))
    states = paper_open_loop(realism, [0.0, 0.0, 0.4, 0.0, 0.0], np.zeros((n, 2)), dt, n)
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(
        states[:, 3], 2 * d / (PAPER.mass * PAPER.wheel_radius) * t, rtol=1e-12
    )
    np.testing.assert_array_equal(states[:, 4], 0.0)
    turning = Realism(disturbance="constant", disturbance_torque=(d, -d))
    states = paper_open_loop(turning, [0.0, 0.0, 0.0, 0.0, 0.0], np.zeros((1, 2)), 1e-6, 1)
    omega_dot = PAPER.track_width * 2 * d / (2 * PAPER.wheel_radius * J)
    assert states[1, 4] / 1e-6 == pytest.approx(omega_dot, rel=1e-6)


def test_a_step_disturbance_starts_at_its_step_time():
    d, dt, n = 0.01, 1e-3, 400
    realism = Realism(disturbance="step", disturbance_torque=(d, d), step_time=0.2)
    states = paper_open_loop(realism, [0.0, 0.0, 0.0, 0.0, 0.0], np.zeros((n, 2)), dt, n)
    t = np.arange(n + 1) * dt
    expected = 2 * d / (PAPER.mass * PAPER.wheel_radius) * np.maximum(t - 0.2, 0.0)
    np.testing.assert_allclose(states[:, 3], expected, rtol=1e-9, atol=1e-15)


def test_viscous_friction_alone_decays_the_speed_exponentially():
    """Straight motion (omega = 0), each wheel at v / r: v_dot = -2 b v / (m r^2)."""
    b, dt, n = 2e-4, 1e-3, 2000
    states = paper_open_loop(Realism(viscous=b), [0, 0, 0, 1.0, 0.0], np.zeros((n, 2)), dt, n)
    rate = 2 * b / (PAPER.mass * PAPER.wheel_radius**2)
    t = np.arange(n + 1) * dt
    np.testing.assert_allclose(states[:, 3], np.exp(-rate * t), rtol=1e-9)
    assert states[-1, 3] < 0.5  # the decay is exercised


def test_coulomb_friction_is_smoothed_by_tanh():
    """A wheel speed far above omega_s feels almost the full Coulomb torque c: the robot
    decelerates at about 2 c / (m r) at first."""
    c, dt = 1e-3, 1e-4
    states = paper_open_loop(
        Realism(coulomb=c, smoothing=0.1), [0, 0, 0, 1.0, 0.0], np.zeros((1, 2)), dt, 1
    )
    decel = (states[0, 3] - states[1, 3]) / dt
    expected = 2 * c * math.tanh(1.0 / PAPER.wheel_radius / 0.1) / (PAPER.mass * PAPER.wheel_radius)
    assert decel == pytest.approx(expected, rel=1e-6)


def test_the_speed_limit_caps_the_wheel_speed():
    """Full torque forward: without the limit the wheels pass omega_max within the run, with it
    they approach it from below (back-EMF)."""
    limit, dt, n = 50.0, 1e-3, 3000
    torques = np.full((n, 2), 0.05)
    free = paper_open_loop(Realism(), [0, 0, 0, 0, 0], torques, dt, n)
    capped = paper_open_loop(Realism(speed_limit=limit), [0, 0, 0, 0, 0], torques, dt, n)
    wheel = lambda s: s[:, 3] / PAPER.wheel_radius  # noqa: E731  (omega = 0: both wheels alike)
    assert wheel(free).max() > 2 * limit
    assert wheel(capped).max() < limit and wheel(capped)[-1] > 0.99 * limit


def test_the_delay_shifts_the_torque_sequence_by_exactly_d_samples():
    dt, n, d = 1e-3, 300, 7
    rng = np.random.default_rng(0)
    torques = rng.uniform(-0.05, 0.05, size=(n, 2))
    shifted = np.vstack([np.zeros((d, 2)), torques[:-d]])
    delayed = paper_open_loop(Realism(delay=d), [0.1, 0.2, 0.3, 0.5, 0.1], torques, dt, n)
    direct = paper_open_loop(Realism(), [0.1, 0.2, 0.3, 0.5, 0.1], shifted, dt, n)
    np.testing.assert_array_equal(delayed, direct)


def test_measurements_have_the_mean_and_spread_of_their_settings():
    sigma = (0.01, 0.02, 0.005, 0.03, 0.04)
    rz = Realism(sensor_noise=sigma, seed=5).to_array()
    state = (1.0, -2.0, 0.5, 1.4, 0.2)
    draws = np.array([kernel.measure(state, rz, np.uint64(5), k) for k in range(20000)])
    error = draws - np.array(state)
    assert np.all(np.abs(error.mean(axis=0)) < 4 * np.array(sigma) / math.sqrt(20000))
    np.testing.assert_allclose(error.std(axis=0), sigma, rtol=0.03)
    corr = np.corrcoef(error.T)
    assert np.max(np.abs(corr - np.eye(5))) < 0.05  # independent streams
    lag = np.corrcoef(error[:-1, 0], error[1:, 0])[0, 1]
    assert abs(lag) < 0.05  # white in time


def test_band_limited_disturbance_has_its_variance_and_correlation_time():
    """The AR(1) sequence: stationary std sigma, lag-one correlation exp(-2 pi f_c dt)."""
    sigma, cutoff, dt, n = 0.02, 2.0, 1e-3, 40000
    rz = Realism(disturbance="noise", disturbance_torque=(sigma, sigma), cutoff=cutoff).to_array()
    last = np.zeros(2)
    alpha = math.exp(-2 * math.pi * cutoff * dt)
    ar = kernel.disturbance_filter(rz, dt)  # computed once per member
    assert ar == (alpha, math.sqrt(1 - alpha * alpha))
    seq = np.array(
        [kernel.disturbance_torques(rz, np.uint64(3), k, dt, last, ar) for k in range(n)]
    )
    assert seq[:, 0].std() == pytest.approx(sigma, rel=0.15)
    assert np.corrcoef(seq[:-1, 0], seq[1:, 0])[0, 1] == pytest.approx(alpha, abs=2e-3)
    assert abs(np.corrcoef(seq[:, 0], seq[:, 1])[0, 1]) < 0.1


def test_the_controller_sees_measurements_and_the_metrics_the_true_state():
    noisy = get_scenario("paper-origin", duration=1.0).with_options(
        realism=Realism(sensor_noise=(0.01, 0.01, 0.01, 0.0, 0.0), seed=1)
    )
    clean = simulate(get_scenario("paper-origin", duration=1.0), "backstepping")
    traj = simulate(noisy, "backstepping")
    assert not np.array_equal(traj["tau_r"], clean["tau_r"])  # the control reacts to noise
    ref = noisy.reference(traj["t"])
    dx, dy = ref[:, 0] - traj["x"], ref[:, 1] - traj["y"]
    c, s = np.cos(traj["theta"]), np.sin(traj["theta"])
    np.testing.assert_allclose(traj["e1"], c * dx + s * dy, atol=1e-12)  # true, not measured
    np.testing.assert_allclose(traj["z1"], traj["v_c"] - traj["v"], atol=1e-12)


def test_mismatch_changes_the_plant_and_not_the_controller():
    f = (0.2, -0.1, 0.05, 0.1, -0.2)
    sc = get_scenario("circle").with_options(realism=Realism(mismatch=f))
    b = build_batch([sc], "backstepping", BacksteppingGains.paper().to_array()[None, :])
    built = RobotParams(
        mass=0.5 * 1.2, inertia=4.5e-4 * 0.9, wheel_radius=0.0194 * 1.05, track_width=0.25 * 1.1,
        com_offset=0.03 * 0.8,
    )  # fmt: skip
    np.testing.assert_allclose(b.members.plant[0], built.coefficients(), rtol=1e-15)
    np.testing.assert_array_equal(b.members.nominal[0], PAPER.coefficients())
    assert b.imperfections is None  # mismatch needs no realistic path
    mismatched = simulate(sc.with_options(duration=2.0), "backstepping")
    explicit = simulate(
        sc.with_options(duration=2.0, realism=Realism(), plant=built), "backstepping", nominal=PAPER
    )
    np.testing.assert_array_equal(mismatched.data, explicit.data)


def _energy(p, v, w):
    return 0.5 * p.mass * v**2 + 0.5 * (p.mass * p.com_offset**2 + p.inertia) * w**2


def _work_terms(traj, friction_of, disturbance):
    """(wheel work, friction work, disturbance work) [J] of a recorded run: held torques times
    the trapezoid mean of the wheel speeds over each interval, friction by the trapezoid rule."""
    dt, v, w = traj.dt, traj["v"], traj["omega"]
    r, half = PAPER.wheel_radius, 0.5 * PAPER.track_width
    wheels = np.stack([(v + half * w) / r, (v - half * w) / r])
    mean_speed = 0.5 * (wheels[:, :-1] + wheels[:, 1:])
    applied = np.stack([traj["tau_r"], traj["tau_l"]])[:, :-1]
    friction_power = np.sum(friction_of(wheels) * wheels, axis=0)
    return (
        dt * np.sum(applied * mean_speed),
        0.5 * dt * np.sum(friction_power[:-1] + friction_power[1:]),
        dt * np.sum(np.asarray(disturbance)[:, None] * mean_speed),
    )


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_energy_balance_with_friction_and_a_disturbance_converges_with_dt(controller):
    """E(t_N) - E(0) = wheel work - friction work + disturbance work; the residual of the
    quadratures shrinks as dt^2."""
    b, c, ws, d = 2e-4, 5e-4, 0.5, (0.004, -0.002)
    realism = Realism(
        viscous=b, coulomb=c, smoothing=ws, disturbance="constant", disturbance_torque=d
    )
    sc = get_scenario("circle", duration=1.0).with_options(realism=realism)
    residuals = []
    for dt in (1e-3, 5e-4):
        traj = simulate(sc, controller, torque_limit=0.3, dt=dt)
        assert not traj.diverged
        wheel, friction, disturbance = _work_terms(
            traj, lambda omega: b * omega + c * np.tanh(omega / ws), d
        )
        assert friction > 0 and abs(disturbance) > 0
        change = _energy(PAPER, traj["v"][-1], traj["omega"][-1]) - _energy(
            PAPER, traj["v"][0], traj["omega"][0]
        )
        residuals.append(abs(change - (wheel - friction + disturbance)))
        assert residuals[-1] < 1e-3 * (abs(wheel) + friction + abs(disturbance))
    assert 3 < residuals[0] / residuals[1] < 5  # dt^2


def test_seeded_noise_does_not_depend_on_batch_size_position_threads_or_build():
    realism = Realism(sensor_noise=(0.01, 0.01, 0.01, 0.02, 0.02), disturbance="noise",
                      disturbance_torque=(0.005, 0.005), seed=42)  # fmt: skip
    noisy = get_scenario("figure-eight", duration=1.0).with_options(realism=realism)
    gains = PIDGains.paper().to_array()
    alone = rollout(noisy, "pid", gains)
    others = [get_scenario("figure-eight", duration=1.0).with_options(
        realism=Realism(sensor_noise=(0.01,) * 5, seed=s)) for s in (1, 2, 3, 4)]  # fmt: skip
    batch = [*others[:2], noisy, *others[2:]]
    b = build_batch(batch, "pid", np.tile(gains, (len(batch), 1)))
    outs = []
    for run in (kernel.rollout_batch, kernel.rollout_batch_serial):
        out = kernel.RolloutOutput(
            np.empty((len(batch), kernel.N_METRICS)),
            np.zeros(len(batch), np.int64),
            np.empty((0, 0, kernel.N_COLUMNS)),
        )
        run(b.members, b.state0, b.horizon, out, b.imperfections)
        outs.append(out.metrics[2])
    for name, i in kernel.METRIC._asdict().items():
        assert outs[0][i] == outs[1][i] == float(alone[name][0]), name
    assert normal_draw(np.uint64(42), STREAM.x, 10) == normal_draw(np.uint64(42), STREAM.x, 10)
    assert normal_draw(np.uint64(42), STREAM.x, 10) != normal_draw(np.uint64(43), STREAM.x, 10)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"speed_limit": 0.0}, r"speed_limit must be finite and > 0 rad/s, got 0\.0"),
        ({"viscous": -1.0}, r"viscous must be finite and >= 0 N m s/rad, got -1\.0"),
        ({"disturbance": "gusts"}, r"unknown disturbance 'gusts'; allowed: none, constant"),
        ({"delay": 1.5}, r"delay must be a whole number of samples in \[0, 1000\], got 1\.5"),
        ({"delay": 5000}, r"delay must be a whole number .* got 5000"),
        ({"mismatch": (0.1, -1.0, 0, 0, 0)}, r"mismatch fractions must be > -1"),
        ({"sensor_noise": (0.1, 0.1)}, r"sensor_noise must be 5 numbers"),
        ({"sensor_noise": (0.1, -0.1, 0, 0, 0)}, r"sensor_noise must be 5 standard deviations"),
        ({"seed": -1}, r"seed must be an integer in \[0, 9223372036854775807\], got -1"),
        ({"disturbance": "noise", "disturbance_torque": (-0.1, 0.1)}, r"standard deviation"),
    ],
)
def test_bad_realism_options_raise_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Realism(**kwargs)


def test_the_ziggurat_strips_have_equal_areas_down_to_the_top():
    """Marsaglia and Tsang's construction: every strip of the normal density's right half has the
    same area, the base strip's taken with the tail beyond its edge."""
    from scipy import stats

    from wmr_gym.realism_kernel import AREA, DENSITY, EDGES, LAYERS, TAIL

    rectangles = EDGES[1:LAYERS] * (DENSITY[2:] - DENSITY[1:LAYERS])
    np.testing.assert_allclose(rectangles, AREA, rtol=1e-8)
    base = TAIL * math.exp(-0.5 * TAIL**2) + math.sqrt(2 * math.pi) * stats.norm.sf(TAIL)
    assert base == pytest.approx(AREA, rel=1e-8)
    assert EDGES[LAYERS] == 0.0 and DENSITY[LAYERS] == 1.0


def test_the_normal_draws_are_standard_normal_in_the_bulk_and_the_tail():
    from scipy import stats

    from wmr_gym.realism_kernel import TAIL

    n = 200_000
    draws = np.array([normal_draw(np.uint64(11), STREAM.v, k) for k in range(n)])
    assert stats.kstest(draws, "norm").pvalue > 1e-3  # fixed seed: a fixed verdict
    assert abs(draws.mean()) < 4 / math.sqrt(n)
    assert draws.var() == pytest.approx(1.0, abs=4 * math.sqrt(2 / n))
    for edge in (1.0, 2.0, TAIL, 4.0):  # the wedges and the tail carry their mass
        p = 2 * stats.norm.sf(edge)
        assert abs((np.abs(draws) > edge).mean() - p) < 4 * math.sqrt(p * (1 - p) / n), edge
    assert (draws > 0).mean() == pytest.approx(0.5, abs=4 * math.sqrt(0.25 / n))
