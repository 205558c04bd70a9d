"""The RL baseline: each algorithm trains briefly on the batch VecEnv and is scored by the one
evaluation path; the ``rl`` commands' contract (bad input, missing extra, interrupts, outputs)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import wmr_gym

pytest.importorskip("stable_baselines3")

from tune import commands as cli  # noqa: E402
from tune.rl import config, outputs  # noqa: E402
from tune.rl.policy import policy_from_files  # noqa: E402
from wmr_gym.policies import run_policy  # noqa: E402

SMALL = {"net_arch": [32, 32]}
SHORT = {  # a few thousand steps: small networks, the warm-up and rollouts shortened to fit
    "ppo": {"n_steps": 256, "batch_size": 256, "n_epochs": 2, "policy_kwargs": SMALL},
    "sac": {"learning_starts": 1000, "gradient_steps": 1, "policy_kwargs": SMALL},
    "td3": {"learning_starts": 1000, "gradient_steps": 1, "policy_kwargs": SMALL},
}


@pytest.mark.parametrize(("algo", "env"), [("ppo", "torque"), ("sac", "gains"), ("td3", "torque")])
def test_each_algorithm_trains_on_the_batch_vec_env_and_is_scored(algo, env, tmp_path, monkeypatch):
    from tune.rl import train as train_module

    real = train_module.train
    monkeypatch.setattr(
        train_module, "train", lambda *a, **k: real(*a, **{**k, "overrides": SHORT[algo]})
    )
    out = tmp_path / "run"
    argv = ["rl", "train", "--algo", algo, "--env", env, "--timesteps", "2000", "--seed", "1"]
    argv += ["--n-envs", "4", "--validation-variants", "2", "--out", str(out), "--no-progress"]
    assert cli.main(argv) == 0
    chosen = (outputs.VALIDATION_FILE,) if config.EVAL_EVERY[env] else ()
    assert sorted(p.name for p in out.iterdir()) == sorted((*outputs.OUTPUTS, *chosen))

    with open(out / "train.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows, "episodes ended during training"
    for row in rows:  # every number finite; the metrics the kernel's
        assert all(np.isfinite(float(v)) for v in row.values())
        assert 0 < int(row["timesteps"]) <= 2000 + 4 * 256
        assert float(row["final_position_error"]) >= 0 and row["diverged"] in ("0", "1")

    policy, doc = policy_from_files(out / "model.zip")
    assert doc["algo"] == algo and doc["env"] == env and doc["seed"] == 1
    assert doc["eval_kwargs"] == {"torque_limit": 0.3}
    run = run_policy(policy, "circle", doc["controller"], **doc["eval_kwargs"])
    assert all(np.isfinite(float(v)) for v in run.metrics.values())
    # the command prints the same metrics as the library path
    trajectory = tmp_path / "traj.csv"
    argv = ["rl", "evaluate", str(out / "model.zip"), "--scenario", "circle", "--json"]
    assert cli.main([*argv, "--save-trajectory", str(trajectory)]) == 0


def test_rl_evaluate_prints_run_policys_metrics(tmp_path, capsys):
    from tune.rl.train import train

    result = train(
        "ppo",
        "gains",
        controller="backstepping",
        scenario_set="nominal",
        timesteps=512,
        seed=0,
        n_envs=2,
        centre=wmr_gym.BacksteppingGains.paper(),
        progress=False,
        overrides=SHORT["ppo"],
    )
    outputs.write_outputs(tmp_path, result)
    capsys.readouterr()
    argv = ["rl", "evaluate", str(tmp_path / "model.zip"), "--scenario", "figure-eight"]
    assert cli.main([*argv, "--json", "--save-trajectory", str(tmp_path / "t.csv")]) == 0
    printed = json.loads(capsys.readouterr().out)
    policy, doc = policy_from_files(tmp_path / "model.zip")
    expected = run_policy(policy, "figure-eight", "backstepping", torque_limit=0.3).metrics
    assert printed["metrics"] == expected
    with open(tmp_path / "t.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0][:2] == ["t", "x"] and len(rows) == 1 + 200  # 20 s of 0.1 s decisions


def test_gains_policy_starts_as_the_centre_gains_and_the_best_validation_checkpoint_is_saved(
    tmp_path,
):
    from tune.rl.train import train
    from wmr_gym.policies import FixedGains

    centre = wmr_gym.BacksteppingGains.paper()
    result = train(
        "ppo",
        "gains",
        controller="backstepping",
        scenario_set="nominal",
        timesteps=1024,
        seed=0,
        n_envs=2,
        centre=centre,
        progress=False,
        overrides={**SHORT["ppo"], "learning_rate": 3e-3},  # large steps: the policy moves
        eval_every=512,
        validation_variants=2,
    )
    rows = result.validation_rows
    assert [r[0] for r in rows] == [0, 512, 1024]  # the initial policy is scored too
    variants = wmr_gym.ScenarioSet("nominal", "train", config.VALIDATION_SET_SEED).draw(2)
    fixed = [run_policy(FixedGains(centre), v, "backstepping", torque_limit=0.3) for v in variants]
    # the zero action head: the initial schedule is exactly the centre's fixed gains
    assert rows[0][1] == float(np.median([r.metrics["itae_position"] for r in fixed]))
    assert len({r[1] for r in rows}) > 1  # training moved the policy
    selection = result.policy_doc["selection"]
    best = min(rows, key=lambda r: (r[3], r[1]))
    assert selection["best_timesteps"] == best[0] and [r[4] for r in rows][0] == 1
    assert selection["best_median_itae_position"] == best[1]
    assert selection["initial_median_itae_position"] == rows[0][1]
    outputs.write_outputs(tmp_path, result)
    assert (tmp_path / outputs.VALIDATION_FILE).exists()
    policy, _ = policy_from_files(tmp_path / "model.zip")  # the saved model is the best one
    again = [run_policy(policy, v, "backstepping", torque_limit=0.3) for v in variants]
    assert float(np.median([r.metrics["itae_position"] for r in again])) == best[1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "gains", "--centre-gains", "nope.json"], "nope.json"),
        (["--env", "torque", "--centre-gains", "paper"], "--centre-gains is for --env gains"),
        (["--env", "gains", "--controller", "pid"], "kd1, kd2 are not positive"),
        (["--env", "torque", "--seed", "-1"], "--seed must be an integer in"),
        (["--env", "torque", "--n-envs", "0"], "--n-envs must be an integer in"),
        (["--env", "torque", "--timesteps", "1e3"], "--timesteps must be an integer"),
    ],
)
def test_rl_train_bad_input_exits_2_with_one_line_and_writes_nothing(
    argv, message, tmp_path, capsys
):
    out = tmp_path / "out"
    base = ["rl", "train", "--algo", "ppo", "--timesteps", "100", "--seed", "0", "--out", str(out)]
    assert cli.main(base + argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_rl_commands_without_the_extra_say_how_to_install_it(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name == "stable_baselines3" else real(name, *a),
    )
    argv = ["rl", "train", "--algo", "sac", "--env", "torque", "--timesteps", "10", "--seed", "0"]
    assert cli.main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err == (
        'error: the rl commands need stable-baselines3 and torch: pip install "wmr-gym[rl]"\n'
    )
    assert not (tmp_path / "o").exists()


def test_rl_train_interrupted_exits_130_and_leaves_no_output(monkeypatch, tmp_path, capsys):
    from tune.rl.callbacks import TrainLog

    def interrupt(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(TrainLog, "_on_step", interrupt)
    out = tmp_path / "out"
    argv = ["rl", "train", "--algo", "ppo", "--env", "torque", "--timesteps", "100", "--seed", "0"]
    assert cli.main([*argv, "--out", str(out), "--no-progress"]) == 130
    assert capsys.readouterr().err == "interrupted\n"
    assert [p.name for p in out.iterdir()] == []  # neither outputs nor the lock


def _probe_action(obs):
    return 0.5 * np.tanh([obs[0] + obs[9], obs[1] - obs[8]])


class _Recorder:
    """An actor of a batch of one observation: its action is :func:`_probe_action` of the
    observation, which it keeps."""

    def __init__(self):
        self.seen = []

    def __call__(self, obs):
        (row,) = obs
        self.seen.append(np.array(row))
        return _probe_action(row)[None]


def test_torque_features_are_the_same_in_training_and_evaluation_and_mean_what_they_say():
    from tune.rl.features import FEATURE_NAMES, ReferenceRates
    from tune.rl.policy import SB3Policy
    from tune.rl.wrappers import ExtendedObservations
    from wmr_gym.sb3 import WMRVecEnv

    model = _Recorder()
    scenario = wmr_gym.ScenarioSet("nominal", "train", 0).variant(1)  # a sinusoid or a line
    run_policy(SB3Policy(None, features=ReferenceRates(1, 0.01), actor=model), scenario, "torque")
    venv = ExtendedObservations(WMRVecEnv(1, "torque", scenario=scenario), ReferenceRates(1, 0.01))
    obs = venv.reset()
    for seen in model.seen:  # the batch, stepped with the same actions, observes the same
        np.testing.assert_array_equal(obs[0], seen)
        venv.step_async(_probe_action(seen)[None])
        obs, _, dones, infos = venv.step_wait()
    width = 8 + len(FEATURE_NAMES)
    assert dones[0] and infos[0]["terminal_observation"].shape == obs[0].shape == (width,)
    assert np.all(obs[0][8 + np.array([2, 3])] == 0)  # the next episode: no predecessor yet
    seen = np.array(model.seen)
    e1, e2, s3, c3, v, w, v_r, w_r = seen[:, :8].T
    named = dict(zip(FEATURE_NAMES, seen[:, 8:].T, strict=True))
    np.testing.assert_allclose(named["v_error"], v_r - v, atol=1e-6)
    np.testing.assert_allclose(named["omega_error"], w_r - w, atol=1e-6)
    np.testing.assert_allclose(named["e3"], np.arctan2(s3, c3), atol=1e-6)
    np.testing.assert_allclose(named["e1_fine"], np.tanh(e1 / 0.05), atol=1e-6)
    np.testing.assert_allclose(named["e2_fine"], np.tanh(e2 / 0.05), atol=1e-6)
    # backward differences over 10 ms: the derivative 5 ms earlier, to float32 rounding
    exact = scenario.reference(0.01 * np.arange(1, len(seen)) - 0.005)[:, 5:7]
    assert named["v_r_dot"][0] == named["omega_r_dot"][0] == 0
    assert np.ptp(exact[:, 1]) > 0.1  # the reference turns
    np.testing.assert_allclose(named["v_r_dot"][1:], exact[:, 0], atol=1e-3)
    np.testing.assert_allclose(named["omega_r_dot"][1:], exact[:, 1], atol=1e-3)


def test_feature_records_round_trip_and_subsets_keep_their_order():
    from tune.rl.features import ReferenceRates, features_from_dict

    rates = ReferenceRates(1, 0.01, ("v_error", "e3"))
    again = features_from_dict(json.loads(json.dumps(rates.to_dict())))
    obs = np.array([[0.1, -0.2, 0.0, 1.0, 0.5, 0.0, 1.0, 0.2]])
    start = np.ones(1, dtype=bool)
    np.testing.assert_array_equal(again(obs, start), rates(obs, start))
    assert again(obs, start).shape == (1, 10) and again.names == ("v_error", "e3")
    with pytest.raises(ValueError, match="subsequence"):
        ReferenceRates(1, 0.01, ("e3", "v_error"))
    with pytest.raises(ValueError, match="unknown observation features"):
        features_from_dict({"kind": "other"})


def test_the_gains_policy_observes_the_tracking_errors_and_fine_errors_without_velocities():
    from tune.rl import config
    from tune.rl.features import ReferenceRates, features_from_dict
    from tune.rl.policy import SB3Policy
    from tune.rl.wrappers import ExtendedObservations
    from wmr_gym.envs import WMREnv
    from wmr_gym.envs.observation import GAINS_NAMES
    from wmr_gym.sb3 import WMRVecEnv

    rates = config.OBSERVATION["gains"].rates(1, 0.1)
    rates = features_from_dict(json.loads(json.dumps(rates.to_dict())))
    scenario = wmr_gym.ScenarioSet("nominal", "train", 0).variant(1)
    seen = []

    def actor(obs):  # fixed gains: the action 0, the centre of the gains' box
        seen.append(np.array(obs[0]))
        return np.zeros((1, 5))

    run_policy(SB3Policy(None, features=rates, actor=actor), scenario, "backstepping")
    seen = np.array(seen)
    kept = ("e1", "e2", "sin_e3", "cos_e3", "z1", "z2")
    assert seen.shape[1] == len(kept) + 2
    env = WMREnv("backstepping", scenario=scenario)
    obs, _ = env.reset(seed=0)
    first = dict(zip(GAINS_NAMES, obs.astype(np.float64), strict=True))
    np.testing.assert_array_equal(seen[0, :6], [first[name] for name in kept])
    np.testing.assert_allclose(seen[:, 6:], np.tanh(seen[:, :2] / 0.005), atol=1e-6)
    assert np.ptp(seen[:, 6]) > 1  # the errors cross the fine scale: the features resolve them
    venv = ExtendedObservations(WMRVecEnv(1, "backstepping", scenario=scenario), rates)
    assert venv.observation_space.shape == (8,) and venv.reset().shape == (1, 8)
    with pytest.raises(ValueError, match="dropped entries must be among"):
        ReferenceRates(1, 0.1, (), 0.005, ("speed",))


def test_tracking_reward_is_its_formula_and_charges_a_lost_robot_to_the_horizon():
    """Against the reward's formula by hand (math.tanh), on two robots: one tracking, one
    spinning in place until it is lost at a 0.5 m bound."""
    import math

    from tune.rl.reward import TrackingReward, position_cost
    from wmr_gym.sb3 import WMRVecEnv

    def cost(e):
        return e + 9.0 * 0.05 * math.tanh(e / 0.05)

    assert position_cost(1e-6) == pytest.approx(1e-5, rel=1e-6)  # 10 times as steep near 0
    assert position_cost(2.0) == pytest.approx(2.45, rel=1e-9)  # like e far out, plus 0.45 m
    gamma, bound = 0.99, 0.5
    venv = TrackingReward(
        WMRVecEnv(2, "torque", torque_limit=0.3, max_position_error=bound), bound, gamma
    )
    obs = venv.reset()
    actions = np.array([[0.3, 0.3], [1.0, -1.0]])  # the second spins in place
    lost_at = None
    for step in range(1, 200):
        obs, rewards, dones, infos = venv.step(actions)
        seen = infos[1]["terminal_observation"] if dones[1] else obs[1]
        e1, e2, s3, c3 = (float(x) for x in seen[:4])
        error = math.hypot(e1, e2)
        expected = -(
            cost(error) + 0.2 * abs(math.atan2(s3, c3)) + 0.01 * float(np.sum(actions[1] ** 2))
        )
        if dones[1]:
            assert infos[1]["diverged"]
            left = venv.horizon - step
            expected -= cost(bound) * (1 - gamma**left) / (1 - gamma)
            lost_at = step
        assert rewards[1] == pytest.approx(expected, rel=1e-6)
        if lost_at:
            break
    assert lost_at is not None and not dones[0]
