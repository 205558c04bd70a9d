"""simulate, rollout and rollout_many: one kernel behind all of them, the trajectory record and
its CSV, and input validation."""

import math
import re

import numpy as np
import pytest

from wmr_gym import (
    BacksteppingGains,
    LineReference,
    PIDGains,
    RobotParams,
    Scenario,
    compute_metrics,
    get_scenario,
    kernel,
    rollout,
    rollout_many,
    simulate,
)
from wmr_gym.controllers import gains_class
from wmr_gym.kernel import METRIC_NAMES, TRAJECTORY_COLUMNS
from wmr_gym.simulation import build_batch


def random_gains(controller, n, seed=0):
    """n gain rows drawn log-uniformly within the record's bounds, then the paper's gains."""
    cls = gains_class(controller)
    rng = np.random.default_rng(seed)
    rows = cls.denormalize(rng.uniform(-1.0, 1.0, size=(n, len(cls.names()))))
    return np.vstack([rows, cls.paper().to_array()])


def metric_vector(metrics):
    return np.array([float(metrics[k]) for k in METRIC_NAMES])


# --- one kernel behind simulate and rollout ------------------------------------------------------


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
@pytest.mark.parametrize("torque_limit", [None, 5.0])
def test_rollout_equals_looping_simulate(controller, torque_limit):
    """Random gains on paper-offset at dt = 1 ms: some members diverge, some do not."""
    scenario = get_scenario("paper-offset", duration=2.0)
    gains = random_gains(controller, 7)
    batch = rollout(scenario, controller, gains, torque_limit=torque_limit, dt=1e-3)
    assert all(v.shape == (gains.shape[0],) for v in batch.values())
    assert batch["diverged"].dtype == bool
    assert np.any(batch["diverged"]) and not np.all(batch["diverged"])
    if torque_limit is None:
        assert batch["diverged"][-1]  # the paper's gains diverge here at dt = 1 ms
    else:
        assert np.all(batch["peak_torque"] <= torque_limit)
    for i, row in enumerate(gains):
        traj = simulate(scenario, controller, row, torque_limit=torque_limit, dt=1e-3)
        assert traj.diverged == batch["diverged"][i]
        expected = metric_vector(compute_metrics(traj))
        got = np.array([float(batch[k][i]) for k in METRIC_NAMES])
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)


def test_rollout_of_a_single_gain_vector_equals_simulate_metrics():
    g = BacksteppingGains.paper()
    batch = rollout("paper-origin", "backstepping", g.to_array())
    single = compute_metrics(simulate("paper-origin", "backstepping", g))
    np.testing.assert_allclose(
        [float(batch[k][0]) for k in METRIC_NAMES], metric_vector(single), rtol=1e-12, atol=0
    )


def test_rollout_many_equals_per_scenario_rollout():
    scenarios = [
        get_scenario("paper-origin", duration=2.0),
        get_scenario("sinusoid", duration=1.5),  # another duration: a separate kernel call
        get_scenario("circle", duration=2.0),
    ]
    gains = random_gains("backstepping", 3, seed=1)
    many = rollout_many(scenarios, "backstepping", gains, dt=1e-3)
    assert many["energy"].shape == (gains.shape[0], len(scenarios))
    for j, scenario in enumerate(scenarios):
        one = rollout(scenario, "backstepping", gains, dt=1e-3)
        for name in METRIC_NAMES:
            np.testing.assert_allclose(many[name][:, j], one[name], rtol=1e-12, atol=0)


def test_batched_env_path_in_chunks_equals_simulate():
    """advance_batch over samples [k0, k1) in chunks (the envs' path) against one simulate."""
    scenario = get_scenario("figure-eight", duration=1.0)
    gains = random_gains("pid", 2, seed=2)
    dt = 1e-3
    b = build_batch([scenario] * gains.shape[0], "pid", gains, dt=dt)
    ms = kernel.new_member_state(b.state0, b.n_steps, 0)
    trajs = [simulate(scenario, "pid", row, dt=dt) for row in gains]
    for k0 in range(0, b.n_steps + 1, 250):
        k1 = min(k0 + 250, b.n_steps + 1)
        ms.k0[:], ms.k1[:] = k0, k1
        kernel.advance_batch(b.members, ms, b.horizon, b.imperfections)
        for i, traj in enumerate(trajs):
            if k1 <= b.n_steps:  # state at sample k1, before its control
                np.testing.assert_array_equal(ms.state[i], traj.data[k1, 1:6])
    out = np.empty(kernel.N_METRICS)
    for i, traj in enumerate(trajs):
        kernel.finalize_metrics(ms.acc[i], ms.zbuf[i], b.horizon, out)
        np.testing.assert_allclose(out, metric_vector(compute_metrics(traj)), rtol=1e-12, atol=0)


def test_nominal_model_equal_to_the_plant_changes_nothing():
    base = simulate("sinusoid", "backstepping", dt=1e-3)
    same = simulate("sinusoid", "backstepping", dt=1e-3, nominal=RobotParams.paper())
    np.testing.assert_array_equal(base.data, same.data)


def test_controller_uses_the_nominal_model_and_the_plant_stays_the_scenarios():
    heavy = RobotParams(mass=0.6)
    base = simulate(get_scenario("paper-origin", duration=0.5), "backstepping", dt=1e-3)
    mismatched = simulate(
        get_scenario("paper-origin", duration=0.5), "backstepping", dt=1e-3, nominal=heavy
    )
    # at rest, u1 = m r (v_c_dot + K4 z1): the first command scales with the nominal mass
    u1 = lambda tr: tr["tau_r"][0] + tr["tau_l"][0]  # noqa: E731
    assert u1(mismatched) / u1(base) == pytest.approx(0.6 / 0.5, rel=1e-12)
    # the plant (m = 0.5 kg) responds to that torque: v after one step is u1 dt / (m r)
    p = RobotParams.paper()
    assert mismatched["v"][1] == pytest.approx(
        u1(mismatched) * 1e-3 / (p.mass * p.wheel_radius), rel=1e-3
    )


# --- the trajectory record -----------------------------------------------------------------------


def test_trajectory_rows_are_samples_k_dt_from_the_initial_state():
    scenario = get_scenario("paper-offset", duration=0.5)
    traj = simulate(scenario, "backstepping", dt=1e-4)
    assert traj.n_steps == 5000 and traj.data.shape == (5001, len(TRAJECTORY_COLUMNS))
    np.testing.assert_allclose(traj["t"], np.arange(5001) * 1e-4, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(traj.data[0, 1:6], scenario.initial_state())
    assert traj.duration == pytest.approx(0.5)
    assert traj.gains == BacksteppingGains.paper().to_dict()
    with pytest.raises(KeyError, match="speed"):
        traj["speed"]


def test_csv_has_the_column_header_and_reloads_to_the_same_data(tmp_path):
    traj = simulate(get_scenario("figure-eight", duration=0.5), "pid", dt=1e-3)
    path = tmp_path / "run.csv"
    traj.to_csv(path)
    with open(path) as f:
        header = f.readline().strip()
    assert header == (
        "t,x,y,theta,v,omega,tau_r,tau_l,e1,e2,e3,z1,z2,v_c,omega_c,x_r,y_r,theta_r,v_r,omega_r"
    )
    reloaded = np.loadtxt(path, delimiter=",", skiprows=1)
    assert reloaded.shape == (traj.data.shape[0], traj.data.shape[1] + 5)
    np.testing.assert_allclose(reloaded[:, :-5], traj.data, rtol=1e-9, atol=1e-300)
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary file left


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "bad"),
    [
        (lambda: get_scenario("paper-nowhere"), "paper-nowhere"),
        (lambda: simulate("paper-nowhere", "backstepping"), "paper-nowhere"),
        (lambda: rollout("paper-nowhere", "backstepping", [45, 20, 50, 200, 60]), "paper-nowhere"),
        (lambda: simulate("paper-origin", "lqr"), "lqr"),
        (lambda: rollout("paper-origin", "lqr", [1.0]), "lqr"),
        (lambda: simulate("paper-origin", "backstepping", dt=-1e-3), "-0.001"),
        (lambda: simulate("paper-origin", "backstepping", dt=0.0), "0.0"),
        (lambda: simulate("paper-origin", "backstepping", dt=float("nan")), "nan"),
        (lambda: rollout("paper-origin", "pid", PIDGains().to_array(), dt=-1.0), "-1.0"),
        (lambda: simulate(get_scenario("paper-origin", duration=1.0005), "pid"), "1.0005"),
        (lambda: simulate("paper-origin", "backstepping", dt=0.3), "0.3"),
        (lambda: simulate("paper-origin", "backstepping", torque_limit=0.0), "0.0"),
        (lambda: simulate("paper-origin", "backstepping", torque_limit=-1.0), "-1.0"),
        (lambda: simulate("paper-origin", "backstepping", torque_limit=math.inf), "inf"),
        (lambda: rollout("paper-origin", "pid", PIDGains().to_array(), torque_limit=-2.0), "-2.0"),
        (lambda: simulate("paper-origin", "pid", BacksteppingGains()), "BacksteppingGains"),
        (lambda: simulate("paper-origin", "pid", "tuned"), "tuned"),
        (lambda: rollout("paper-origin", "backstepping", np.ones((2, 4))), r"\(2, 4\)"),
        (lambda: rollout("paper-origin", "backstepping", [1, 1, math.nan, 1, 1]), "nan"),
        (lambda: Scenario("s", LineReference(), (0.0, 0.0, 0.0), duration=-1.0), "-1.0"),
        (lambda: Scenario("s", LineReference(), (0.0, 0.0)), r"\(0.0, 0.0\)"),
    ],
)
def test_bad_input_raises_value_error_naming_the_bad_value(call, bad):
    with pytest.raises(ValueError, match=bad):
        call()


@pytest.mark.parametrize(
    ("values", "bad"),
    [
        ({"k1": 1, "k2": 1, "k3": 1, "k4": 1, "k5": 1, "k9": 1}, "k9"),
        ({"k1": 1, "k2": 1, "k3": 1, "k4": 1}, "k5"),
        ({"k1": math.inf, "k2": 1, "k3": 1, "k4": 1, "k5": 1}, "k1"),
        ({"k1": 1, "k2": math.nan, "k3": 1, "k4": 1, "k5": 1}, "k2"),
        ({"k1": 1, "k2": 1, "k3": "fast", "k4": 1, "k5": 1}, "k3"),
    ],
)
def test_gains_from_dict_rejects_unknown_missing_and_non_finite_gains(values, bad):
    with pytest.raises(ValueError, match=bad):
        BacksteppingGains.from_dict(values)
    with pytest.raises(ValueError, match=bad):
        simulate("paper-origin", "backstepping", values)


def test_negative_mass_raises_value_error_naming_it():
    with pytest.raises(ValueError, match=r"mass.*-0\.5"):
        RobotParams(mass=-0.5)


@pytest.mark.parametrize("velocity", [(math.nan, 0.0), (1.0,), (1.0, 0.0, 5.0)])
def test_bad_initial_velocity_raises_value_error_naming_it(velocity):
    with pytest.raises(ValueError, match=r"initial_velocity.*" + re.escape(repr(velocity))):
        Scenario("s", LineReference(), (0.0, 0.0, 0.0), initial_velocity=velocity)


@pytest.mark.parametrize("record", [False, True])
def test_threaded_and_serial_rollout_builds_write_identical_outputs(record):
    """One loop, two builds: metrics, row counts and trajectories agree to the bit, including a
    member that diverges early (numba once dropped a store of the threaded build)."""
    scenario = get_scenario("paper-offset", duration=0.5)
    gains = random_gains("backstepping", 5, seed=4)
    b = build_batch([scenario] * gains.shape[0], "backstepping", gains)
    outs = []
    for run in (kernel.rollout_batch, kernel.rollout_batch_serial):
        rows = b.n_steps + 1 if record else 0
        out = kernel.RolloutOutput(
            np.full((b.size, kernel.N_METRICS), np.nan),
            np.full(b.size, -1, dtype=np.int64),
            np.full((b.size if record else 0, rows, kernel.N_COLUMNS), np.nan),
        )
        run(b.members, b.state0, b.horizon, out, b.imperfections)
        outs.append(out)
    threaded, serial = outs
    np.testing.assert_array_equal(threaded.metrics, serial.metrics)
    np.testing.assert_array_equal(threaded.samples, serial.samples)
    np.testing.assert_array_equal(threaded.traj, serial.traj)
    diverged = serial.metrics[:, kernel.METRIC.diverged] == 1.0
    assert np.all(serial.samples[~diverged] == b.n_steps + 1)
    assert np.any(diverged) and np.all(serial.samples[diverged] < b.n_steps + 1)


def test_replaying_a_closed_loops_torques_reproduces_it_bit_for_bit():
    import wmr_gym

    closed = wmr_gym.simulate("circle", "pid", "paper", torque_limit=0.3)
    tau = np.column_stack([closed["tau_r"], closed["tau_l"]])[:-1]
    replay = wmr_gym.simulate("circle", "torque", torques=tau, torque_limit=0.3)
    state = [closed.columns.index(c) for c in ("x", "y", "theta", "v", "omega", "e1", "e2", "e3")]
    np.testing.assert_array_equal(replay.data[:, state], closed.data[:, state])
    for name in ("itae_position", "itae_heading", "energy", "peak_torque"):
        assert replay.metrics[name] == closed.metrics[name]


def test_torque_mode_needs_an_n_by_2_finite_sequence():
    import pytest

    import wmr_gym

    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        wmr_gym.simulate("circle", "torque", torques=np.zeros((5, 3)))
    with pytest.raises(ValueError, match="row 1"):
        wmr_gym.replay_torques("circle", [[0.0, 0.0], [math.nan, 0.0]])
    with pytest.raises(ValueError, match="not 'pid'"):
        wmr_gym.simulate("circle", "pid", "paper", torques=np.zeros((5, 2)))
