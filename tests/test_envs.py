"""The Gymnasium environments: API conformance, equivalence with simulate/rollout and the tuner's
cost, the native vector env against single envs, input checks, wrappers and rendering."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import RecordEpisodeStatistics, TimeLimit
from scipy.integrate import solve_ivp

import wmr_gym
from wmr_gym import (
    BacksteppingGains,
    CostWeights,
    PIDGains,
    cost_from_metrics,
    rollout,
    simulate,
)
from wmr_gym.envs import ENV_IDS, GAINS_ID, TORQUE_ID, WMREnv, WMRVectorEnv
from wmr_gym.kernel import METRIC_NAMES, TRAJECTORY_COLUMNS

ENV_CASES = [
    (TORQUE_ID, {}),
    (GAINS_ID, {}),
    (GAINS_ID, {"controller": "pid"}),
]
GAINS_CLASSES = {"backstepping": BacksteppingGains, "pid": PIDGains}
# check_env's notes on unbounded observation entries (errors and speeds have no natural bound)
EXPECTED_WARNINGS = ("observation space minimum value is -infinity", "maximum value is infinity")


def run_episode(env, action):
    """Observations, rewards and the last step's flags and info of one episode, constant action."""
    obs, _ = env.reset(seed=0)
    observations, rewards = [obs], []
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            return np.array(observations), np.array(rewards), terminated, truncated, info


def test_both_ids_are_registered_with_a_vector_entry_point_and_the_horizon_as_time_limit():
    assert gym.spec(TORQUE_ID).max_episode_steps == 2000  # 20 s at 10 ms
    assert gym.spec(GAINS_ID).max_episode_steps == 200  # 20 s at 0.1 s
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.vector_entry_point is not None
        env = gym.make(env_id)
        assert env.unwrapped.episode_steps == spec.max_episode_steps
        env.close()


@pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES)
def test_gymnasium_check_env_passes(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    unexpected = [
        str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)
    ]
    assert unexpected == []
    env.close()


@pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES)
def test_stable_baselines3_check_env_passes(env_id, kwargs):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id, **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_checker.check_env(env.unwrapped, warn=True)
    unexpected = [
        str(w.message) for w in caught if not any(e in str(w.message) for e in EXPECTED_WARNINGS)
    ]
    assert unexpected == []
    env.close()


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_constant_gains_episode_reproduces_simulate_step_for_step(controller):
    cls = GAINS_CLASSES[controller]
    action = np.linspace(-0.6, 0.7, len(cls.names())).astype(np.float32)
    gains = cls.denormalize(action)
    traj = simulate("paper-origin", controller, gains)
    env = gym.make(GAINS_ID, controller=controller)
    obs, info = env.reset(seed=0)
    states, observations, rewards = [env.unwrapped.state], [obs], []
    while True:
        obs, reward, terminated, truncated, info = env.step(action)
        states.append(env.unwrapped.state)
        observations.append(obs)
        rewards.append(reward)
        assert info["gains"] == dict(zip(cls.names(), gains.tolist(), strict=True))
        if terminated or truncated:
            break
    assert len(rewards) == 200 and truncated and not terminated

    # the decision times are every 100th sample, the last one included
    rows = traj.data[::100]
    assert len(rows) == len(states) == 201
    col = TRAJECTORY_COLUMNS.index
    np.testing.assert_array_equal(np.array(states), rows[:, col("x") : col("omega") + 1])
    observations = np.array(observations)
    exact = {0: "e1", 1: "e2", 4: "v", 5: "omega", 8: "z1", 9: "z2"}
    for i, name in exact.items():
        start = 1 if name in ("z1", "z2") else 0  # at reset the gains in force are the box centre
        np.testing.assert_array_equal(
            observations[start:, i], rows[start:, col(name)].astype(np.float32)
        )
    e3 = rows[:, col("e3")]
    np.testing.assert_allclose(observations[:, 2], np.sin(e3), atol=1e-6)
    np.testing.assert_allclose(observations[:, 3], np.cos(e3), atol=1e-6)
    reference = wmr_gym.get_scenario("paper-origin").reference(rows[:, col("t")])
    np.testing.assert_allclose(observations[:, 6], reference[:, 3], rtol=1e-6)
    np.testing.assert_allclose(observations[:, 7], reference[:, 4], atol=1e-6)

    expected = rollout("paper-origin", controller, gains[None, :])
    assert set(info["metrics"]) == set(METRIC_NAMES)
    for name in METRIC_NAMES:
        assert info["metrics"][name] == expected[name][0], name
    cost = float(cost_from_metrics(expected)[0])
    assert sum(rewards) == pytest.approx(-cost, rel=1e-9)
    assert all(r <= 0.0 for r in rewards)


def test_return_is_minus_the_cost_on_every_scenario_with_constant_gains():
    action = np.full(5, 0.2, dtype=np.float32)
    gains = BacksteppingGains.denormalize(action)
    for name in wmr_gym.SCENARIOS:
        env = WMREnv("backstepping", name)
        _, rewards, terminated, _, info = run_episode(env, action)
        expected = cost_from_metrics(rollout(name, "backstepping", gains[None, :]))[0]
        assert rewards.sum() == pytest.approx(-expected, rel=1e-9), name
        assert rewards.sum() == pytest.approx(-cost_from_metrics(info["metrics"]), rel=1e-9)
        assert terminated == info["metrics"]["diverged"]


def test_a_horizon_that_is_not_a_whole_number_of_periods_ends_with_a_shorter_decision():
    scenario = wmr_gym.get_scenario("sinusoid", duration=1.05)
    action = np.full(9, -0.3, dtype=np.float32)
    gains = PIDGains.denormalize(action)
    env = WMREnv("pid", scenario, torque_limit=0.3)
    assert env.episode_steps == 11
    _, rewards, terminated, truncated, info = run_episode(env, action)
    assert len(rewards) == 11 and truncated and not terminated
    expected = rollout(scenario, "pid", gains[None, :], torque_limit=0.3)
    for name in METRIC_NAMES:
        assert info["metrics"][name] == expected[name][0], name
    assert rewards.sum() == pytest.approx(-cost_from_metrics(expected)[0], rel=1e-9)
    assert env.time == 1.05


def test_lost_robot_terminates_with_the_divergence_penalty():
    # paper-offset starts 18 m from the reference
    env = WMREnv("backstepping", "paper-offset", max_position_error=5.0)
    obs, rewards, terminated, truncated, info = run_episode(env, np.zeros(5, np.float32))
    assert terminated and not truncated and len(rewards) == 1
    assert info["diverged"] and info["metrics"]["diverged"]
    assert rewards.sum() == -CostWeights().diverged_penalty
    assert rewards.sum() == -cost_from_metrics(info["metrics"])


def test_kernel_divergence_terminates_with_finite_observation_and_the_penalty():
    # k4 = 1000 /s with a 2 ms step: the sampled velocity loop is unstable
    env = WMREnv("backstepping", dt=2e-3)
    obs, rewards, terminated, _, info = run_episode(env, np.ones(5, np.float32))
    assert terminated and info["diverged"] and info["metrics"]["diverged"]
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))
    assert np.all(np.isfinite(env.state))
    assert rewards.sum() == -CostWeights().diverged_penalty


def test_capped_cost_stops_the_penalties_at_the_cap():
    weights = CostWeights(diverged_penalty=1e-3)  # cap = 5e-4, below this run's cost
    env = WMREnv("backstepping", "circle", cost_weights=weights)
    _, rewards, terminated, truncated, info = run_episode(env, np.zeros(5, np.float32))
    assert truncated and not terminated
    assert rewards.sum() == pytest.approx(-weights.cap, rel=1e-12)
    assert rewards[-1] == 0.0 and np.all(rewards <= 0.0)
    assert rewards.sum() == pytest.approx(-cost_from_metrics(info["metrics"], weights), rel=1e-12)


def test_torque_mode_holds_the_scaled_torque_for_the_whole_episode():
    # equal torques drive straight ahead, accelerating far past the reference (hence the bound)
    env = gym.make(TORQUE_ID, torque_limit=0.8, max_position_error=1e5)
    _, rewards, terminated, truncated, info = run_episode(env, np.array([0.5, 0.5], np.float32))
    assert len(rewards) == 2000 and truncated and not terminated
    metrics = info["metrics"]
    assert metrics["peak_torque"] == 0.4
    assert metrics["energy"] == pytest.approx(20.0 * 2 * 0.4**2, rel=1e-9)
    assert rewards.sum() == pytest.approx(-cost_from_metrics(metrics), rel=1e-9)


def test_torque_mode_step_is_the_model_under_the_scaled_held_torques(design):
    """Action (0.2, -0.2) with torque_limit 0.5 N m holds (0.1, -0.1) N m for 10 ms: the right wheel
    pushes harder, so the robot turns counter-clockwise, as a second integrator of eq. (9) says."""
    env = WMREnv("torque", torque_limit=0.5)
    env.reset(seed=0)
    start = env.state
    obs = env.step(np.array([0.2, -0.2], np.float32))[0]
    sol = solve_ivp(
        design.rhs(0.1, -0.1),
        (0.0, 0.01),
        start,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
    )
    np.testing.assert_allclose(env.state, sol.y[:, -1], rtol=1e-7, atol=1e-10)
    assert env.state[4] > 10.0 and obs[5] == np.float32(env.state[4])  # omega: counter-clockwise
    assert env.time == pytest.approx(0.01)


@pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES)
def test_out_of_range_actions_are_clipped(env_id, kwargs):
    inside, outside = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    k = inside.action_space.shape[0]
    big = np.where(np.arange(k) % 2 == 0, 7.0, -3.0).astype(np.float32)
    inside.reset(seed=0)
    outside.reset(seed=0)
    for _ in range(3):
        a = inside.step(np.clip(big, -1.0, 1.0))
        b = outside.step(big)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        if a[2] or a[3]:
            break


@pytest.mark.parametrize(("env_id", "kwargs"), ENV_CASES)
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises_value_error(env_id, kwargs, bad):
    env = gym.make(env_id, **kwargs).unwrapped
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)
    action[-1] = bad
    index = action.size - 1
    with pytest.raises(ValueError, match=rf"action must be finite; got {bad} at index {index}$"):
        env.step(action)
    # nothing was advanced: the episode goes on from where it was
    obs, *_ = env.step(np.zeros_like(action))
    fresh = gym.make(env_id, **kwargs).unwrapped
    fresh.reset(seed=0)
    np.testing.assert_array_equal(obs, fresh.step(np.zeros_like(action))[0])


def test_wrong_action_shape_and_stepping_an_ended_episode_raise():
    env = WMREnv("torque")
    with pytest.raises(RuntimeError, match=r"never started\); call reset\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(2,\), got \(3,\)"):
        env.step(np.zeros(3))
    lost = WMREnv("torque", "paper-offset", max_position_error=1.0)
    lost.reset(seed=0)
    assert lost.step(np.zeros(2))[2]
    with pytest.raises(RuntimeError, match=r"the episode has ended .*; call reset\(\)"):
        lost.step(np.zeros(2))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"controller": "lqr"}, r"unknown controller 'lqr'; allowed: torque, backstepping, pid"),
        (
            {"controller": "torque", "torque_limit": None},
            r"torque mode needs a finite torque_limit",
        ),
        ({"controller": "torque", "torque_limit": -1.0}, r"torque_limit .*, got -1\.0"),
        (
            {"controller": "torque", "control_period": 0.0105},
            r"control_period 0\.0105 s is not a whole number of steps of dt = 0\.001 s",
        ),
        (
            {"controller": "torque", "decision_period": 0.1},
            r"decision_period is for the gains mode",
        ),
        (
            {"controller": "pid", "control_period": 0.01},
            r"control_period is for controller='torque'",
        ),
        ({"controller": "pid", "max_position_error": 0.0}, r"max_position_error .*, got 0\.0"),
        (
            {"controller": "pid", "initial_posture_noise": (0.1, -0.1, 0.0)},
            r"initial_posture_noise must be .* >= 0 .*, got \(0\.1, -0\.1, 0\.0\)",
        ),
        ({"controller": "torque", "scenario": "nowhere"}, r"unknown scenario 'nowhere'"),
        ({"controller": "torque", "render_mode": "ascii"}, r"render_mode .*, got 'ascii'"),
    ],
)
def test_bad_constructor_arguments_raise_value_error_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        WMREnv(**kwargs)


def test_seeded_resets_are_deterministic():
    def episode(seed):
        env = gym.make(TORQUE_ID, initial_posture_noise=(0.3, 0.3, 0.2))
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(50):
            out.append(env.step(rng.uniform(-1, 1, 2).astype(np.float32))[0])
        return np.array(out)

    np.testing.assert_array_equal(episode(5), episode(5))
    assert not np.array_equal(episode(5)[0], episode(6)[0])
    # without noise the start is the scenario's, whatever the seed
    env = WMREnv("torque")
    np.testing.assert_array_equal(env.reset(seed=1)[0], env.reset(seed=2)[0])


def test_reset_options_set_the_scenario_and_a_one_off_initial_posture():
    env = WMREnv("torque")
    env.reset(seed=0, options={"scenario": "circle", "initial_posture": (1.0, 2.0, 0.5)})
    assert env.scenario.name == "circle"
    np.testing.assert_array_equal(env.state[:3], [1.0, 2.0, 0.5])
    env.reset(seed=0)
    assert env.scenario.name == "circle"
    np.testing.assert_array_equal(env.state[:3], wmr_gym.get_scenario("circle").initial_posture)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) posture; allowed: scenario"):
        env.reset(options={"posture": (0, 0, 0)})
    with pytest.raises(ValueError, match=r"initial_posture.*\(0\.0, nan, 0\.0\)"):
        env.reset(options={"initial_posture": (0.0, np.nan, 0.0)})
    short = wmr_gym.get_scenario("sinusoid", duration=1.0)
    env.reset(options={"scenario": short})
    assert env.episode_steps == 100


def test_gains_info_reports_the_gains_in_force():
    env = gym.make(GAINS_ID, controller="pid")
    _, info = env.reset(seed=0)
    assert info["gains"] == dict(
        zip(PIDGains.names(), PIDGains.denormalize(np.zeros(9)), strict=True)
    )
    action = np.linspace(-1, 1, 9).astype(np.float32)
    _, _, _, _, info = env.step(action)
    assert list(info["gains"]) == list(PIDGains.names())
    np.testing.assert_array_equal(list(info["gains"].values()), PIDGains.denormalize(action))


def test_make_vec_returns_the_native_vector_env():
    for env_id in ENV_IDS:
        envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
        assert isinstance(envs, WMRVectorEnv)
        assert envs.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
        single = gym.make(env_id)
        assert envs.single_observation_space == single.observation_space
        assert envs.single_action_space == single.action_space
        assert envs.observation_space.shape == (3, *single.observation_space.shape)
        assert envs.action_space.shape == (3, *single.action_space.shape)
        assert envs.max_episode_steps == gym.spec(env_id).max_episode_steps
        obs, _ = envs.reset(seed=0)
        assert obs.shape == envs.observation_space.shape and obs.dtype == np.float32
        envs.close()


@pytest.mark.parametrize(
    ("env_id", "kwargs", "steps"),
    [
        # the lost bound and the start noise end episodes at different steps
        (
            GAINS_ID,
            {
                "scenario": "paper-offset",
                "max_position_error": 18.5,
                "initial_posture_noise": (1, 1, 0.2),
            },
            60,
        ),
        (GAINS_ID, {"controller": "pid", "max_episode_steps": 7}, 30),
        (TORQUE_ID, {"scenario": "circle", "max_episode_steps": 25}, 80),
        (TORQUE_ID, {"scenario_set": "realistic", "max_episode_steps": 25}, 80),
        (
            GAINS_ID,
            {"controller": "pid", "scenario_set": "mismatch-20", "max_episode_steps": 7},
            30,
        ),
    ],
)
def test_vector_env_matches_single_envs_step_for_step_with_autoreset(env_id, kwargs, steps):
    n = 3
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    singles = [gym.make(env_id, **kwargs) for _ in range(n)]
    obs, _ = envs.reset(seed=11)
    np.testing.assert_array_equal(obs, [env.reset(seed=11 + i)[0] for i, env in enumerate(singles)])
    rng = np.random.default_rng(0)
    done = [False] * n
    ended = 0
    for _ in range(steps):
        actions = rng.uniform(-1.2, 1.2, envs.action_space.shape).astype(np.float32)
        obs, rewards, terminated, truncated, info = envs.step(actions)
        for i, env in enumerate(singles):
            if done[i]:  # next-step autoreset: reset observation, reward 0, action ignored
                expected = (env.reset()[0], 0.0, False, False)
                single_info = {}
            else:
                *expected, single_info = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], expected[0])
            assert rewards[i] == expected[1]
            assert (terminated[i], truncated[i]) == (expected[2], expected[3])
            if "metrics" in single_info:
                assert info["_metrics"][i]
                for name, value in single_info["metrics"].items():
                    assert info["metrics"][name][i] == value
            done[i] = expected[2] or expected[3]
            ended += done[i]
    assert ended >= n  # every member went through at least one autoreset
    envs.close()


def test_vector_env_rejects_non_finite_actions_and_bad_shapes():
    envs = WMRVectorEnv(2, "torque")
    envs.reset(seed=0)
    actions = np.zeros((2, 2))
    actions[1, 0] = np.nan
    with pytest.raises(ValueError, match=r"finite; got nan at index 0 of environment 1"):
        envs.step(actions)
    with pytest.raises(ValueError, match=r"shape \(2, 2\), got \(3, 2\)"):
        envs.step(np.zeros((3, 2)))


def test_step_all_is_same_step_autoreset_and_refuses_while_a_member_waits_for_its_restart():
    # 1 N m per wheel: member 0's full push loses it before the idle member 1 falls behind
    lean = WMRVectorEnv(2, "torque", torque_limit=1.0, max_position_error=0.05)
    gym_style = WMRVectorEnv(2, "torque", torque_limit=1.0, max_position_error=0.05)
    lean.reset(seed=0)
    gym_style.reset(seed=0)
    push = np.array([[1.0, 1.0], [0.0, 0.0]])  # member 0 drives off and is lost
    for _ in range(50):
        obs, rewards, dones = lean.step_all(push)
        obs_g, rewards_g, terminated, truncated, _ = gym_style.step(push)
        np.testing.assert_array_equal(obs, obs_g)
        np.testing.assert_array_equal(rewards, rewards_g.astype(np.float32))
        assert rewards.dtype == np.float32
        np.testing.assert_array_equal(dones, terminated | truncated)
        if lean.restart_pending:
            break
    assert dones.tolist() == [True, False]
    assert [f.tolist() for f in lean.ended_flags()] == [[True, False], [False, False]]
    assert list(lean.ended_metrics()) == [0] and lean.ended_metrics()[0]["diverged"]
    with pytest.raises(RuntimeError, match="restart_ended"):
        lean.step_all(push)
    assert lean.restart_ended().tolist() == [0] and not lean.restart_pending
    gym_style.step(push)  # its next step restarts member 0 (and steps member 1)
    np.testing.assert_array_equal(lean.observations[0], gym_style.observations[0])
    with pytest.raises(ValueError, match=r"shape \(2, 2\), got \(3, 2\)"):
        lean.step_all(np.zeros((3, 2)))


def test_record_episode_statistics_and_time_limit_wrappers():
    env = RecordEpisodeStatistics(TimeLimit(WMREnv("backstepping"), max_episode_steps=30))
    env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        _, reward, terminated, truncated, info = env.step(np.zeros(5, np.float32))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert steps == 30 and truncated and not terminated
    assert info["episode"]["l"] == 30
    assert info["episode"]["r"] == pytest.approx(total)
    assert "metrics" not in info  # the horizon is not reached


BODY_RGB = (255, 127, 14)  # the body's fill, matplotlib's tab:orange
REFERENCE_RGB = (140, 140, 140)  # the reference path, grey 0.55


def pixels_of(frame, rgb, tol):
    """(rows, cols) of the pixels within ``tol`` of colour ``rgb`` on every channel."""
    return np.nonzero(np.abs(frame.astype(int) - np.array(rgb)).max(axis=2) < tol)


def fit_circle(rows, cols):
    """(centre col, centre row, radius) [pixels] of the circle through most of the points
    (algebraic fit, refitted without the points more than 4 pixels off it)."""
    rows, cols = rows.astype(float), cols.astype(float)
    for _ in range(3):
        A = np.column_stack([cols, rows, np.ones_like(cols)])
        (p, q, c), *_ = np.linalg.lstsq(A, cols**2 + rows**2, rcond=None)
        cc, rc = p / 2, q / 2
        radius = math.sqrt(c + cc**2 + rc**2)
        keep = np.abs(np.hypot(cols - cc, rows - rc) - radius) < 4
        rows, cols = rows[keep], cols[keep]
    return cc, rc, radius


def rendered_frame(env, posture):
    env.reset(seed=0, options={"initial_posture": posture})
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    return frame


def body_centre(frame):
    rows, cols = pixels_of(frame, BODY_RGB, 40)
    assert rows.size > 100  # the body is drawn, not a speck
    return np.array([cols.mean(), rows.mean()])


def test_render_draws_the_robot_where_it_is_on_the_reference():
    """Frames of the circle scenario (radius 2 m about the origin) with the robot placed at known
    postures inside it, so that the view stays the same: the drawn body moves with the state, at
    one scale in x and y (rows grow downwards), and sits where the state is relative to the drawn
    reference circle."""
    env = gym.make(TORQUE_ID, scenario="circle", render_mode="rgb_array")
    postures = [(-1.0, 0.5, 0.0), (1.0, 0.5, 0.0), (1.0, -0.5, 0.0)]
    frames = [rendered_frame(env, p) for p in postures]
    assert not np.array_equal(frames[0], frames[1])
    c = [body_centre(f) for f in frames]
    # +2 m in x: to the right only; then -1 m in y: downwards only
    per_metre_x = (c[1][0] - c[0][0]) / 2.0
    per_metre_y = (c[2][1] - c[1][1]) / 1.0
    assert abs(c[1][1] - c[0][1]) < 1.0 and abs(c[2][0] - c[1][0]) < 1.0
    assert 40 < per_metre_x < 200
    assert per_metre_y == pytest.approx(per_metre_x, rel=0.02)
    # against the reference drawn in the same frame
    for posture, frame, centre in zip(postures, frames, c, strict=True):
        col0, row0, radius = fit_circle(*pixels_of(frame, REFERENCE_RGB, 25))
        assert radius / 2.0 == pytest.approx(per_metre_x, rel=0.1)
        drawn = np.array([(centre[0] - col0), (row0 - centre[1])]) / per_metre_x
        np.testing.assert_allclose(drawn, posture[:2], atol=0.15)
    # a quarter turn turns the body: along +x it is longer than wide, along +y the other way
    turned = rendered_frame(env, (1.0, -0.5, math.pi / 2))
    rows_x, cols_x = np.ptp(pixels_of(frames[2], BODY_RGB, 40), axis=1)
    rows_y, cols_y = np.ptp(pixels_of(turned, BODY_RGB, 40), axis=1)
    assert cols_x > rows_x and rows_y > cols_y
    assert abs(rows_y - cols_x) <= 1 and abs(cols_y - rows_x) <= 1
    env.close()


def test_vector_render_returns_one_frame_per_member_drawn_like_the_single_env():
    postures = np.array([[-1.0, 0.5, 0.0], [1.0, -0.5, 0.0]])
    envs = WMRVectorEnv(2, "torque", scenario="circle", render_mode="rgb_array")
    envs.reset(seed=0, options={"initial_posture": postures})
    frames = envs.render()
    assert isinstance(frames, tuple) and len(frames) == 2
    assert all(f.shape == (480, 480, 3) and f.dtype == np.uint8 for f in frames)
    single = gym.make(TORQUE_ID, scenario="circle", render_mode="rgb_array")
    for frame, posture in zip(frames, postures, strict=True):
        np.testing.assert_allclose(
            body_centre(frame), body_centre(rendered_frame(single, posture)), atol=0.5
        )
    assert not np.array_equal(frames[0], frames[1])
    single.close()
    envs.close()


def test_vector_env_rejects_scenarios_of_different_durations_naming_them():
    """The docstring: a sequence of scenarios must share one duration (one horizon per batch)."""
    short = wmr_gym.get_scenario("circle", duration=1.0)
    long = wmr_gym.get_scenario("sinusoid", duration=2.0)
    message = r"one duration, got \[1\.0, 2\.0\]"
    with pytest.raises(ValueError, match=message):
        WMRVectorEnv(2, "torque", scenario=[short, long])
    with pytest.raises(ValueError, match=message):
        gym.make_vec(
            TORQUE_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario=[short, long]
        )
    envs = WMRVectorEnv(2, "torque", scenario=[short, short])
    envs.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        envs.reset(options={"scenario": [long, short]})
    # the rejected reset changed nothing: the members still run their 1 s scenarios
    assert envs.scenarios == [short, short]
    envs.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = envs.step(np.zeros((2, 2)))
        steps += 1
        if np.all(terminated | truncated):
            break
    assert steps == 100  # 1 s at the 10 ms control period
    envs.close()


def test_vector_env_members_on_different_scenarios_of_one_duration_follow_their_single_envs():
    scenarios = [
        wmr_gym.get_scenario(name, duration=0.5) for name in ("circle", "sinusoid", "paper-offset")
    ]
    envs = WMRVectorEnv(3, "backstepping", scenario=scenarios)
    singles = [WMREnv("backstepping", sc) for sc in scenarios]
    obs, _ = envs.reset(seed=0)
    np.testing.assert_array_equal(obs, [env.reset(seed=i)[0] for i, env in enumerate(singles)])
    rng = np.random.default_rng(3)
    for _ in range(5):  # 0.5 s at the 0.1 s decision period
        actions = rng.uniform(-0.3, 0.3, envs.action_space.shape)  # gains that do not diverge
        obs, rewards, terminated, truncated, info = envs.step(actions)
        last = [env.step(actions[i]) for i, env in enumerate(singles)]
        for i, (o, r, term, trunc, _) in enumerate(last):
            np.testing.assert_array_equal(obs[i], o)
            assert rewards[i] == r and (terminated[i], truncated[i]) == (term, trunc)
    # every member reached its own scenario's horizon, with that scenario's metrics
    assert np.all(truncated) and not np.any(terminated)
    for i, (env, (*_, single_info)) in enumerate(zip(singles, last, strict=True)):
        assert env.time == 0.5
        assert info["_metrics"][i] and set(single_info["metrics"]) <= set(info["metrics"])
        for name, value in single_info["metrics"].items():
            assert info["metrics"][name][i] == value, (i, name)
    envs.close()


def test_training_without_rendering_does_not_import_matplotlib():
    code = (
        "import sys, numpy as np, gymnasium as gym, wmr_gym\n"
        "env = gym.make('wmr_gym/WMRTorque-v0'); env.reset(seed=0); env.step(np.zeros(2, np.float32))\n"
        "envs = gym.make_vec('wmr_gym/WMRGains-v0', num_envs=2); envs.reset(seed=0)\n"
        "envs.step(np.zeros((2, 5)))\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_threaded_and_single_threaded_vector_envs_agree():
    kwargs = {"scenario": "figure-eight", "initial_posture_noise": (0.2, 0.2, 0.1)}
    threaded = WMRVectorEnv(5, "pid", parallel=True, **kwargs)
    serial = WMRVectorEnv(5, "pid", parallel=False, **kwargs)
    np.testing.assert_array_equal(threaded.reset(seed=3)[0], serial.reset(seed=3)[0])
    rng = np.random.default_rng(2)
    for _ in range(20):
        actions = rng.uniform(-1, 1, threaded.action_space.shape)
        a, b = threaded.step(actions), serial.step(actions)
        for x, y in zip(a[:4], b[:4], strict=True):
            np.testing.assert_array_equal(x, y)
