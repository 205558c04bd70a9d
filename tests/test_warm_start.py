"""The gains policy warm-started from an error schedule (``rl train --warm-start``): the
demonstrations are the schedule's actions and the returns that follow them, the cloned policy
acts as the schedule does, and a schedule that the policy cannot express is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import wmr_gym

pytest.importorskip("stable_baselines3")

from tune import commands as cli  # noqa: E402
from tune.files.gains import resolve_gains_arg  # noqa: E402
from tune.rl import config, warm_start  # noqa: E402
from tune.rl.callbacks import validation_score  # noqa: E402
from tune.rl.schedule import (
    check_fits,  # noqa: E402
    load_schedule,  # noqa: E402
)
from tune.rl.train import train, training_stack  # noqa: E402
from wmr_gym.policies import FixedGains  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TUNED = ROOT / "results" / "rl" / "tuned-backstepping" / "best_gains.json"
SCHEDULE = ROOT / "results" / "rl" / "schedule" / "schedule.json"
DECISIONS_PER_EPISODE = 100  # 10-s training episodes, a decision every 0.1 s


def _centre():
    return resolve_gains_arg(str(TUNED), "backstepping")


def test_demonstrations_are_the_schedules_actions_and_the_rewards_that_follow():
    schedule = load_schedule(str(SCHEDULE))
    kwargs = config.env_kwargs("gains")
    stack = training_stack("gains", kwargs, 2, 0, 0.999, _centre())
    normalized = stack.normalized
    episodes: list[list[float]] = [[], []]
    step_wait = normalized.step_wait

    def recording_step_wait():
        out = step_wait()
        for i, info in enumerate(out[3]):
            if "episode" in info:
                episodes[i].append(info["episode"]["r"])  # VecMonitor's sum of raw rewards
        return out

    normalized.step_wait = recording_step_wait
    demos = warm_start.collect(
        normalized, schedule, stack.action_map, stack.error_columns(), 4 * 100, gamma=1.0
    )
    # two members, two whole episodes each (no divergence), rows in time order
    assert [len(e) for e in episodes] == [2, 2]
    assert demos.observations.shape[0] == 4 * DECISIONS_PER_EPISODE
    rms = normalized.obs_rms
    raw = demos.observations.astype(np.float64) * np.sqrt(rms.var + normalized.epsilon) + rms.mean
    e1, e2 = stack.error_columns()
    expected = schedule.action_at(np.hypot(raw[:, e1], raw[:, e2]))
    # in the policy's coordinates, which the action map takes back to the schedule's actions
    np.testing.assert_allclose(stack.action_map(demos.actions), expected, atol=1e-5)
    assert np.abs(demos.actions).max() <= 1.0
    scale = np.sqrt(normalized.ret_rms.var + normalized.epsilon)
    for member in (0, 1):  # gamma 1: an episode's first return is its normalised reward sum
        first = demos.returns[member]  # time-major rows: row i is member i's first decision
        assert first == pytest.approx(episodes[member][0] / scale, rel=1e-5)  # float32 rewards
        second = demos.returns[2 * DECISIONS_PER_EPISODE + member]
        assert second == pytest.approx(episodes[member][1] / scale, rel=1e-5)  # float32 rewards


def test_the_cloned_policy_acts_as_the_schedule_before_any_ppo_update(monkeypatch):
    monkeypatch.setattr(warm_start, "DECISIONS", 16 * 2 * DECISIONS_PER_EPISODE)
    schedule = load_schedule(str(SCHEDULE))
    centre = _centre()
    result = train(
        "ppo",
        "gains",
        controller="backstepping",
        scenario_set="nominal",
        timesteps=16 * 64,
        seed=0,
        n_envs=16,
        centre=centre,
        progress=False,
        overrides={"n_steps": 64, "batch_size": 256, "n_epochs": 1},
        eval_every=10**6,  # the cloned policy, and the last one
        validation_variants=16,
        warm_start=schedule,
    )
    cloned = result.validation_rows[0][1]  # before the first update
    variants = wmr_gym.ScenarioSet("nominal", "train", config.VALIDATION_SET_SEED).draw(16)
    limit = {"torque_limit": config.PAPER_TORQUE_LIMIT}
    own = validation_score(schedule, "backstepping", limit, variants)[0]
    tuned = validation_score(FixedGains(centre), "backstepping", limit, variants)[0]
    assert tuned > 1.1 * own  # the schedule is worth cloning on these variants
    assert cloned == pytest.approx(own, rel=0.03)
    record = result.policy_doc["warm_start"]
    assert record["decisions"] == 16 * 2 * DECISIONS_PER_EPISODE
    assert record["action_mse"] < 1e-3 and record["schedule"] == schedule.to_dict()


def test_a_schedule_the_policy_cannot_express_is_refused():
    schedule = load_schedule(str(SCHEDULE))
    centre = type(_centre()).normalize(_centre().to_array())
    check_fits(schedule, "backstepping", centre, config.GAINS_SCALE)  # the committed pair fits
    with pytest.raises(ValueError, match="the schedule is of 'backstepping'"):
        check_fits(schedule, "pid", centre, config.GAINS_SCALE)
    with pytest.raises(ValueError, match="centre is not the policy's"):
        check_fits(schedule, "backstepping", centre + 0.01, config.GAINS_SCALE)
    with pytest.raises(ValueError, match="beyond the policy's half-width 0.1"):
        check_fits(schedule, "backstepping", centre, 0.1)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "torque"], "--warm-start is for --algo ppo --env gains"),
        (["--env", "gains", "--algo", "sac"], "--warm-start is for --algo ppo --env gains"),
        (["--env", "gains"], "centre is not the policy's"),  # around the paper gains
        (["--env", "gains", "--centre-gains", str(TUNED), "--warm-start", "no.json"], "no.json"),
    ],
)
def test_rl_train_warm_start_bad_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    base = ["rl", "train", "--algo", "ppo", "--timesteps", "100", "--seed", "0", "--out", str(out)]
    argv = argv if "--warm-start" in argv else [*argv, "--warm-start", str(SCHEDULE)]
    assert cli.main(base + argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()
