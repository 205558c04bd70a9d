"""wmr_gym.sb3.WMRVecEnv: SB3's VecEnv contract, and step-for-step agreement with SB3's own
DummyVecEnv over the single Gymnasium env (the independent implementation of the same contract)."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecMonitor,
    VecNormalize,
)

from wmr_gym.envs import GAINS_ID, TORQUE_ID  # noqa: E402
from wmr_gym.sb3 import WMRVecEnv  # noqa: E402

N = 4


def _pair(env_id: str, controller: str, max_steps: int, **kwargs):
    batch = WMRVecEnv(N, controller, max_episode_steps=max_steps, **kwargs)
    dummy = DummyVecEnv(
        [
            lambda: gym.make(env_id, controller=controller, max_episode_steps=max_steps, **kwargs)
            for _ in range(N)
        ]
    )
    return batch, dummy


def _assert_same_info(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key, value in b.items():
        if key == "terminal_observation":
            np.testing.assert_array_equal(a[key], value)
            assert a[key].dtype == value.dtype
        else:
            assert a[key] == value, key


@pytest.mark.parametrize(
    ("env_id", "controller", "max_steps", "kwargs"),
    [
        # a tight lost bound and a time limit: both terminations and truncations, posture draws
        (
            TORQUE_ID,
            "torque",
            40,
            {"max_position_error": 1.0, "initial_posture_noise": (0.3, 0.3, 0.2)},
        ),
        # a variant of the nominal set per episode, drawn from each member's generator
        (GAINS_ID, "pid", 15, {"scenario_set": "nominal", "torque_limit": 0.3}),
    ],
)
def test_transitions_equal_dummy_vec_env_over_the_single_env(env_id, controller, max_steps, kwargs):
    batch, dummy = _pair(env_id, controller, max_steps, **kwargs)
    assert batch.seed(7) == dummy.seed(7)
    np.testing.assert_array_equal(batch.reset(), dummy.reset())
    for a, b in zip(batch.reset_infos, dummy.reset_infos, strict=True):
        _assert_same_info(a, b)
    rng = np.random.default_rng(1)
    seen = {"terminated": 0, "truncated": 0}
    for _ in range(3 * max_steps):
        actions = rng.uniform(-1, 1, (N, batch.action_space.shape[0])).astype(np.float32)
        obs, rewards, dones, infos = batch.step(actions)
        obs_d, rewards_d, dones_d, infos_d = dummy.step(actions)
        np.testing.assert_array_equal(obs, obs_d)
        np.testing.assert_array_equal(rewards, rewards_d)
        assert rewards.dtype == rewards_d.dtype
        np.testing.assert_array_equal(dones, dones_d)
        for a, b in zip(infos, infos_d, strict=True):
            _assert_same_info(a, b)
            if "terminal_observation" in b:
                seen["truncated" if b["TimeLimit.truncated"] else "terminated"] += 1
        for a, b in zip(batch.reset_infos, dummy.reset_infos, strict=True):
            _assert_same_info(a, b)
    assert seen["truncated"] > 0
    if controller == "torque":
        assert seen["terminated"] > 0


def test_vec_env_contract():
    """What SB3's tests ask of every VecEnv (tests/test_vec_envs.py there): spaces, shapes and
    dtypes of reset and step, one info dict per env, terminal observations in the space, seeding
    reproducible, the attribute and method calls, and SB3's wrappers on top."""
    env = WMRVecEnv(3, max_position_error=0.5, max_episode_steps=10)
    assert env.num_envs == 3
    assert env.observation_space == gym.make(TORQUE_ID).observation_space
    assert env.seed(0) == [0, 1, 2]
    obs = env.reset()
    assert obs.shape == (3, *env.observation_space.shape) and obs.dtype == np.float32
    actions = np.array([env.action_space.sample() for _ in range(3)])
    first = None
    for _ in range(25):
        obs, rewards, dones, infos = env.step(actions)
        first = obs if first is None else first
        assert obs.shape == (3, 8) and rewards.shape == (3,) and dones.shape == (3,)
        assert dones.dtype == np.bool_ and len(infos) == 3
        assert all(env.observation_space.contains(o) for o in obs)
        for done, info in zip(dones, infos, strict=True):
            assert done == ("terminal_observation" in info)
            if done:
                assert env.observation_space.contains(info["terminal_observation"])
                # metrics come with an episode's end (here: lost), not with a time limit's cut
                assert ("metrics" in info) == (not info["TimeLimit.truncated"])
    env.seed(0)
    env.reset()
    np.testing.assert_array_equal(env.step(actions)[0], first)
    assert env.get_attr("scenario") == env.venv.scenarios
    assert env.get_attr("scenario", indices=[1]) == [env.venv.scenarios[1]]
    assert env.get_attr("observation_names", indices=0) == [env.venv.observation_names]
    assert env.has_attr("config") and not env.has_attr("no_such_attribute")
    env.set_attr("render_fps_hint", 5)
    assert env.get_attr("render_fps_hint") == [5, 5, 5]
    with pytest.raises(ValueError, match="whole batch"):
        env.set_attr("render_fps_hint", 1, indices=[0])
    assert env.env_method("restart_ended")[0].size == 0  # no episode ended on the last step
    assert env.env_is_wrapped(Monitor) == [False, False, False]
    env.set_options({"initial_posture": (0.5, -0.5, 0.1)})
    env.reset()
    np.testing.assert_array_equal(env.venv.states[:, :3], [[0.5, -0.5, 0.1]] * 3)
    normalised = VecNormalize(VecMonitor(env))
    normalised.reset()
    ended = []
    for _ in range(12):
        _, _, _, infos = normalised.step(actions)
        ended += [info["episode"]["l"] for info in infos if "episode" in info]
    assert ended and set(ended) <= set(range(1, 11))  # VecMonitor's episode lengths
    env.close()


def test_import_wmr_gym_does_not_import_stable_baselines3():
    code = (
        "import sys, wmr_gym, wmr_gym.envs\n"
        "assert 'stable_baselines3' not in sys.modules\n"
        "assert 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
