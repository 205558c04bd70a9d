"""Issue 13 on the library side: every number out of the kernel and the envs is finite, whatever
the input the checks let through, and out-of-range inputs are refused naming the value."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import wmr_gym
from wmr_gym import LineReference, Scenario


def test_huge_gains_or_torque_limits_diverge_with_finite_metrics():
    """A torque of 1e200 N m squares to infinity in the energy integral: the run is flagged
    diverged at that sample, before anything non-finite is accumulated."""
    huge = wmr_gym.PIDGains.paper().to_array() * 1e200
    for limit in (None, 1e300):
        m = wmr_gym.rollout("paper-offset", "pid", huge, torque_limit=limit)
        assert m["diverged"][0]
        assert all(np.all(np.isfinite(np.asarray(v, dtype=float))) for v in m.values())
    traj = wmr_gym.simulate("paper-offset", "pid", huge)
    assert traj.diverged and np.all(np.isfinite(traj.data))


def test_an_env_with_a_huge_torque_limit_reports_finite_metrics():
    env = gym.make("wmr_gym/WMRTorque-v0", torque_limit=1e300)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.ones(2, np.float32))
    assert terminated and np.isfinite(reward)
    assert all(np.isfinite(float(v)) for v in info["metrics"].values())


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: gym.make("wmr_gym/WMRTorque-v0").reset(options={"initial_posture": (1e39, 0, 0)}),
         r"options\['initial_posture'\] must lie within 1e\+06 m of the origin"),
        (lambda: gym.make("wmr_gym/WMRTorque-v0", initial_posture_noise=(1e300, 0, 0)),
         r"initial_posture_noise must be 3 finite .* the position ones <= 1e\+06 m, got \(1e\+300"),
        (lambda: Scenario("far", LineReference(), (0.0, 2e6, 0.0)),
         r"initial_posture must lie within 1e\+06 m .* got \(0\.0, 2000000\.0, 0\.0\)"),
        (lambda: wmr_gym.simulate("circle", "pid", dt=np.float32(0.0)), r"dt must be finite and > 0 s"),
        (lambda: gym.make("wmr_gym/WMRTorque-v0", control_period=0), r"control_period must be finite and > 0 s, got 0"),
        (lambda: wmr_gym.simulate("circle", "pid", dt=5e-324), r"duration 20\.0 s is inf steps of dt = 5e-324 s; at most 1e\+09"),
        (lambda: wmr_gym.rollout(wmr_gym.get_scenario("circle", duration=1e300), "pid", np.ones(9)), r"duration 1e\+300 s is 1e\+303 steps"),
        (lambda: wmr_gym.simulate("circle", "pid", dt=1e-7), r"200000001 samples needs 22\.4 GiB; at most 4 GiB \(use rollout"),
        (lambda: gym.make_vec("wmr_gym/WMRTorque-v0", num_envs=10**9, vectorization_mode="vector_entry_point"), r"num_envs must be an integer in \[1, 10000000\], got 1000000000"),
        (lambda: gym.make_vec("wmr_gym/WMRTorque-v0", num_envs=20_000, vectorization_mode="vector_entry_point"), r"20000 robots over 20000 steps need 6\.0 GiB of kernel state"),
        (lambda: wmr_gym.linearize(wmr_gym.RobotParams.paper(), v=float("nan")), r"v must be a finite number m/s, got nan"),
        (lambda: wmr_gym.rollout("circle", "pid", np.ones((0, 9))), r"pid gains must have at least one row, got shape \(0, 9\)"),
        (lambda: wmr_gym.rollout_many(["circle"] * 2, "pid", np.broadcast_to(np.ones(9), (5_000_001, 9))), r"5000001 gain rows x 2 scenarios is more than the 10000000 members"),
    ],
)  # fmt: skip
def test_out_of_range_inputs_are_refused_naming_them(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_float32_inputs_are_accepted_like_float64():
    """dt = 2^-10 s is exact in float32, so the 2 s horizon is a whole number of its steps."""
    sc = wmr_gym.get_scenario("circle", duration=2.0)
    a = wmr_gym.simulate(sc, "pid", dt=np.float32(2**-10), torque_limit=np.float32(0.5))
    b = wmr_gym.simulate(sc, "pid", dt=2**-10, torque_limit=0.5)
    np.testing.assert_array_equal(a.data, b.data)


def test_complex_actions_are_refused():
    env = gym.make("wmr_gym/WMRTorque-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must be real numbers, got array\(\[0\.1\+1\.j"):
        env.step(np.array([0.1 + 1j, 0.0]))


def test_a_nominal_model_that_is_not_robot_params_is_refused():
    with pytest.raises(TypeError, match="nominal must be a RobotParams or None, got 'x'"):
        wmr_gym.simulate("circle", "pid", nominal="x")
