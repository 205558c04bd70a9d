"""Domain randomisation in the envs: each episode's variant drawn from a scenario set with the
env's seed, the realism options exactly those of the kernel's rollout, and the agent observing
the sensors' measurements."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import wmr_gym
from wmr_gym import ScenarioSet, kernel, rollout
from wmr_gym.controllers import gains_class
from wmr_gym.cost import cost_from_metrics
from wmr_gym.envs.observation import OBS

GAINS_ID, TORQUE_ID = "wmr_gym/WMRGains-v0", "wmr_gym/WMRTorque-v0"


@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_a_constant_gains_episode_on_a_realistic_variant_is_the_rollout_of_that_variant(controller):
    env = gym.make(GAINS_ID, controller=controller, scenario_set="realistic")
    env.reset(seed=3)
    variant = env.unwrapped.scenario
    assert variant.realism.active and variant.name.startswith("realistic-train-")
    action = np.linspace(-0.3, 0.4, len(gains_class(controller).names())).astype(np.float32)
    total, info = 0.0, {}
    while "metrics" not in info:
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
    expected = rollout(variant, controller, gains_class(controller).denormalize(action)[None, :])
    for name, value in info["metrics"].items():
        assert value == expected[name][0], name
    assert total == pytest.approx(-float(cost_from_metrics(expected)[0]), rel=1e-9)


def test_variants_follow_the_env_seed_and_reset_options_switch_sets():
    a = gym.make(TORQUE_ID, scenario_set="nominal").unwrapped
    b = gym.make(TORQUE_ID, scenario_set="nominal").unwrapped
    a.reset(seed=5)
    b.reset(seed=5)
    assert a.scenario == b.scenario
    first = a.scenario
    a.reset()
    assert a.scenario != first  # a new variant every episode
    b.reset(seed=6)
    assert b.scenario != first
    a.reset(options={"scenario": "circle"})
    assert a.scenario.name == "circle" and a.scenario_set is None
    a.reset()
    assert a.scenario.name == "circle"
    a.reset(seed=1, options={"scenario_set": ScenarioSet("mismatch-20", "held_out", seed=2)})
    assert a.scenario.name.startswith("mismatch-20-held_out-")


def test_the_agent_observes_the_measurement_the_controller_would_see():
    env = gym.make(TORQUE_ID, scenario_set="realistic").unwrapped
    obs, _ = env.reset(seed=0)
    sc = env.scenario
    rz, seed = sc.realism.to_array(), np.uint64(sc.realism.seed)
    x, y, th, v, w = kernel.measure(tuple(env.state), rz, seed, 0)
    x_r, y_r, th_r = sc.reference(0.0)[:3]
    e1 = math.cos(th) * (x_r - x) + math.sin(th) * (y_r - y)
    assert obs[OBS.e1] == np.float32(e1) and obs[OBS.v] == np.float32(v)
    assert obs[OBS.v] != np.float32(env.state[3])  # not the true speed (0 at rest)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ([1, 2], r"options must be a dict of reset options \(scenario, scenario_set, initial_posture\), got \[1, 2\]"),
        ({"wind": 1}, r"unknown reset option\(s\) wind; allowed: scenario, scenario_set"),
        ({"scenario": "circle", "scenario_set": "nominal"}, r"exclude each other"),
        ({"scenario_set": 3}, r"scenario_set must be a set name, a ScenarioSet or None, got 3"),
        ({"scenario_set": "windy"}, r"unknown scenario set 'windy'"),
    ],
)  # fmt: skip
def test_bad_reset_options_raise_naming_them(options, message):
    for env in (gym.make(TORQUE_ID).unwrapped, wmr_gym.envs.WMRVectorEnv(2)):
        with pytest.raises(ValueError, match=message):
            env.reset(seed=0, options=options)
