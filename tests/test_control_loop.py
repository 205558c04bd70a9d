"""wmr_gym.Controller is the kernel's own law: its torques on a simulate trajectory's states are
that trajectory's torques, sample for sample; and the control period holds torques between
samples while the physics integrates at dt."""

import math
import time

import numpy as np
import pytest

import wmr_gym
from wmr_gym import Controller, PathReference
from wmr_gym.kernel import COLUMN

REFERENCE_SCENARIOS = ("paper-offset", "circle", "figure-eight", "sinusoid")


def _waypoint_scenario() -> wmr_gym.Scenario:
    points = [(0.0, 0.0), (2.0, 0.5), (4.0, 0.0), (5.0, 2.0), (3.0, 4.0)]
    reference = PathReference.from_waypoints(points, 0.5)
    x, y, theta = reference(0.0)[:3]
    return wmr_gym.Scenario(
        "waypoints", reference, (float(x) - 0.2, float(y) + 0.1, float(theta)), duration=10.0
    )


def _scenarios():
    return [wmr_gym.get_scenario(n, duration=10.0) for n in REFERENCE_SCENARIOS] + [
        _waypoint_scenario()
    ]


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
@pytest.mark.parametrize("period", [1e-3, 1e-2])
def test_controller_reproduces_the_kernel_torques(controller, period):
    for scenario in _scenarios():
        traj = wmr_gym.simulate(
            scenario, controller, "paper", torque_limit=0.3, dt=1e-3, control_period=period
        )
        c = Controller(
            controller,
            "paper",
            params=scenario.plant,
            reference=scenario.reference,
            torque_limit=0.3,
            dt=period,
        )
        rows = traj.data
        got = np.array(
            [
                c.torques(
                    *(
                        float(r[i])
                        for i in (
                            COLUMN.t,
                            COLUMN.x,
                            COLUMN.y,
                            COLUMN.theta,
                            COLUMN.v,
                            COLUMN.omega,
                        )
                    )
                )
                for r in rows
            ]
        )
        want = rows[:, [COLUMN.tau_r, COLUMN.tau_l]]
        # the last sample's torque is recorded but never applied; it is computed all the same
        assert np.array_equal(got, want), (scenario.name, np.abs(got - want).max())
        assert np.abs(want).max() > 0.1  # the comparison covers real torques, saturated ones too


def test_reset_forgets_the_pid_memory():
    scenario = wmr_gym.get_scenario("paper-offset")
    c = Controller("pid", torque_limit=None, dt=1e-3, reference=scenario.reference)
    state = (*scenario.initial_posture, 0.0, 0.0)
    first = c.torques(0.0, *state)
    for k in range(1, 50):
        c.torques(k * 1e-3, *state)
    assert c.torques(50e-3, *state) != first  # the integral has grown
    c.reset()
    assert c.torques(0.0, *state) == first


def test_controller_refuses_bad_input():
    with pytest.raises(ValueError, match="controller"):
        Controller("torque")
    with pytest.raises(ValueError, match="dt"):
        Controller("pid", dt=0.0)
    c = Controller("backstepping")
    with pytest.raises(ValueError, match="theta must be a finite number"):
        c.torques(0.0, 0.0, 0.0, math.nan, 0.0, 0.0)


def test_one_call_takes_microseconds():
    c = Controller("backstepping")
    c.torques(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # compiled
    n = 2000
    t0 = time.perf_counter()
    for k in range(n):
        c.torques(k * 1e-3, 0.01, 0.0, 0.0, 0.1, 0.0)
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 1e-3  # a generous ceiling; docs/performance.md has the measured figure


def test_control_period_holds_the_torques_between_samples():
    """A 10 ms controller with 1 ms physics: the torques are piecewise constant over 10 steps, and
    the same run replayed open loop at dt = 1 ms with each torque repeated 10 times lands on the
    same state (an independent path through the kernel's replay)."""
    traj = wmr_gym.simulate(
        "circle", "backstepping", torque_limit=0.3, dt=1e-3, control_period=0.01
    )
    assert traj.dt == 0.01 and traj.substeps == 10
    tau = traj.data[:-1, [COLUMN.tau_r, COLUMN.tau_l]]
    replay = wmr_gym.replay_torques("circle", np.repeat(tau, 10, axis=0), torque_limit=0.3, dt=1e-3)
    end = replay.data[-1]
    # replay's last row is the state at the start of the last 1 ms step; integrate nothing more
    # and compare the state 1 ms before the end with the closed loop's at the same time
    closed = wmr_gym.simulate(
        "circle", "backstepping", torque_limit=0.3, dt=1e-3, control_period=0.01
    )
    assert np.array_equal(closed.data, traj.data)  # deterministic
    k = replay.data.shape[0] - 1  # = 10 * (n_samples - 1) - ... rows of 1 ms
    assert replay.data.shape[0] == 10 * tau.shape[0] + 1
    np.testing.assert_allclose(
        end[[COLUMN.x, COLUMN.y, COLUMN.theta, COLUMN.v, COLUMN.omega]],
        traj.data[-1, [COLUMN.x, COLUMN.y, COLUMN.theta, COLUMN.v, COLUMN.omega]],
        rtol=0,
        atol=1e-12,
    )
    assert k > 0


def test_a_coarser_control_period_tracks_a_little_worse():
    fine = wmr_gym.simulate("circle", "backstepping", torque_limit=0.3).metrics
    coarse = wmr_gym.simulate(
        "circle", "backstepping", torque_limit=0.3, control_period=0.02
    ).metrics
    assert not coarse["diverged"]
    assert coarse["itae_position"] > fine["itae_position"]
    assert coarse["itae_position"] < 2 * fine["itae_position"]


def test_control_period_must_be_a_whole_number_of_steps():
    with pytest.raises(ValueError, match="control_period"):
        wmr_gym.simulate("circle", "pid", dt=1e-3, control_period=0.0015)
