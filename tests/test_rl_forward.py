"""The machine-independent evaluation of trained policies (tune.rl.forward): the same actions as
SB3's own deterministic ``predict``, to float32 precision, for every algorithm and for the
committed models, with every dot product summed in index order."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC, TD3  # noqa: E402

from tune.rl.forward import DeterministicActor, dense  # noqa: E402
from tune.rl.policy import policy_from_files  # noqa: E402
from wmr_gym.sb3 import WMRVecEnv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = {"net_arch": [24, 16]}


def observations(space, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = rng.normal(0.0, 1.5, size=(count, *space.shape)).astype(np.float32)
    return np.clip(obs, space.low, space.high)


def spread_weights(model, seed: int) -> None:
    """Weights of size 1 instead of SB3's small initial ones, so that the actions fill the box,
    the squash and the clip are exercised."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.8)


@pytest.mark.parametrize(
    ("cls", "kwargs"),
    [
        (PPO, {"n_steps": 64, "batch_size": 64}),
        (PPO, {"n_steps": 64, "batch_size": 64, "use_sde": True}),
        (SAC, {}),
        (SAC, {"use_sde": True}),
        (TD3, {}),
    ],
    ids=["ppo", "ppo-gsde", "sac", "sac-gsde", "td3"],
)
def test_actions_equal_sb3s_deterministic_predict(cls, kwargs):
    env = WMRVecEnv(2, "torque", torque_limit=0.3)
    model = cls("MlpPolicy", env, policy_kwargs=dict(SMALL), seed=3, device="cpu", **kwargs)
    spread_weights(model, 4)
    actor = DeterministicActor.from_model(model)
    obs = observations(env.observation_space, 200, 5)
    expected, _ = model.predict(obs, deterministic=True)
    ours = np.stack([actor(o) for o in obs])
    np.testing.assert_array_equal(actor(obs), ours)  # a batch: each row as if alone
    assert np.all(np.abs(ours) <= 1.0)
    np.testing.assert_allclose(ours, expected, rtol=2e-5, atol=2e-5)
    near_edge = np.mean(np.abs(expected) > 0.9)
    assert 0.05 < near_edge < 0.95, "the test's actions reach the box's edge and its inside"


@pytest.mark.parametrize("mode", ["torque", "gains"])
def test_committed_models_act_as_their_sb3_predict(mode):
    policy, _ = policy_from_files(ROOT / "results" / "rl" / mode / "model.zip")
    obs = observations(policy.model.observation_space, 100, 6)
    expected, _ = policy.model.predict(obs, deterministic=True)
    ours = np.stack([policy.actor(o) for o in obs])
    np.testing.assert_allclose(ours, expected, rtol=1e-5, atol=1e-6)


def test_dense_sums_in_index_order():
    """Against plain Python floats summed left to right: the same bits."""
    rng = np.random.default_rng(8)
    weights = rng.normal(size=(7, 300)) * 10.0 ** rng.integers(-6, 6, size=(7, 300))
    bias = rng.normal(size=7)
    x = rng.normal(size=300)
    out = dense(np.ascontiguousarray(weights.T), bias, x[None])[0]
    for i in range(7):
        total = 0.0
        for j in range(300):
            total += float(weights[i, j]) * float(x[j])
        assert out[i] == total + float(bias[i])


def test_an_unknown_layer_is_named():
    env = WMRVecEnv(1, "torque", torque_limit=0.3)
    model = PPO("MlpPolicy", env, policy_kwargs={**SMALL, "activation_fn": torch.nn.ELU})
    with pytest.raises(ValueError, match="ELU"):
        DeterministicActor.from_model(model)
