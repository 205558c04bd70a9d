"""wmr_gym.policies: the one evaluation path. A fixed-gain controller rolled through the gains
env as a predictor gives the metrics of ``wmr_gym.simulate`` (an independent path: a recorded
trajectory and ``compute_metrics``)."""

from __future__ import annotations

import numpy as np
import pytest

import wmr_gym
from wmr_gym.cost import cost_from_metrics
from wmr_gym.envs import WMREnv
from wmr_gym.policies import FixedGains, run_policies, run_policy


@pytest.mark.parametrize("scenario", ["paper-origin", "circle"])
def test_fixed_gains_through_run_policy_give_simulates_metrics(scenario):
    gains = wmr_gym.BacksteppingGains.paper()
    run = run_policy(FixedGains(gains), scenario, "backstepping", torque_limit=0.3, record=True)
    expected = wmr_gym.simulate(scenario, "backstepping", gains, torque_limit=0.3).metrics
    assert run.metrics.keys() == expected.keys()
    for name, value in expected.items():
        assert run.metrics[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
    assert run.episode_return == pytest.approx(-cost_from_metrics(expected), rel=1e-12)
    # one row per decision of 0.1 s over the 20 s horizon, the actions all the constant one
    assert run.trajectory.shape == (200, len(run.columns))
    actions = run.trajectory[:, run.columns.index("action_0") : run.columns.index("reward")]
    np.testing.assert_array_equal(actions, np.tile(FixedGains(gains).action, (200, 1)))
    np.testing.assert_allclose(run.trajectory[:, 0], np.arange(200) * 0.1, atol=1e-12)


def test_fixed_gains_refuse_gains_a_gains_mode_action_cannot_express():
    with pytest.raises(ValueError, match="kd1, kd2 are not positive"):
        FixedGains(wmr_gym.PIDGains.paper())  # the paper's PID has no D term
    bounds = wmr_gym.BacksteppingGains.bounds()
    outside = wmr_gym.BacksteppingGains(*(bounds[:, 1] * 2))
    with pytest.raises(ValueError, match="outside the backstepping bounds"):
        FixedGains(outside)


def test_fixed_gains_answer_a_batch_of_observations():
    policy = FixedGains(wmr_gym.BacksteppingGains.paper())
    actions, state = policy.predict(np.zeros((3, 10), dtype=np.float32))
    assert actions.shape == (3, 5) and state is None
    np.testing.assert_array_equal(actions[1], policy.action)


class _Feedback:
    """A torque predictor acting on each observation row alone (e1, e2 and the heading)."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        action = np.clip(np.column_stack([obs[:, 0] + obs[:, 2], obs[:, 0] - obs[:, 2]]), -1, 1)
        return (action[0] if np.ndim(observation) == 1 else action), state


def _single_env_episode(predictor, scenario, **env_kwargs):
    """The episode by hand through the single env: (metrics, return, trajectory rows)."""
    env = WMREnv("torque", scenario, **env_kwargs)
    obs, _ = env.reset(seed=0)
    total, rows = 0.0, []
    while True:
        action, _ = predictor.predict(obs)
        t, true_state = env.time, env.state
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward
        rows.append([t, *true_state, *action, reward])
        if terminated or truncated:
            return info["metrics"], total, np.array(rows)


def test_a_batch_of_scenarios_runs_each_as_the_single_env_does():
    """Two durations (the 20-s named scenarios and 10-s variants of a set), robots lost at a
    1 m bound at different steps and others not: each run is its single-env episode, bit for
    bit."""
    variants = wmr_gym.ScenarioSet("nominal", "train", 0).draw(6)
    scenarios = ["paper-origin", "circle", "figure-eight", *variants]
    kwargs = {"torque_limit": 0.3, "max_position_error": 1.0}
    runs = run_policies(_Feedback(), scenarios, "torque", record=True, **kwargs)
    lengths = set()
    for scenario, run in zip(scenarios, runs, strict=True):
        metrics, total, rows = _single_env_episode(_Feedback(), scenario, **kwargs)
        assert run.metrics == metrics
        assert run.episode_return == total
        np.testing.assert_array_equal(run.trajectory, rows)
        lengths.add(len(rows))
    assert len(lengths) > 4, "the episodes end at different steps"
    assert any(run.metrics["diverged"] for run in runs)
    assert not all(run.metrics["diverged"] for run in runs)
