"""The gain schedule of the position error (tune.rl.schedule, ``python -m tune rl schedule``): with
no schedule it is the fixed-gain controller, its blend is its formula, the fit returns what it
scored, and the committed schedule reproduces the numbers listed for it. No extra needed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import wmr_gym
from tune import commands as cli
from tune.rl import config
from tune.rl.schedule import ErrorSchedule, fit_schedule, load_schedule, schedule_costs, schedule_of
from wmr_gym.envs.observation import OBS
from wmr_gym.policies import FixedGains, run_policies

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results" / "rl"
TUNED = RESULTS / "tuned-backstepping" / "best_gains.json"
LIMIT = {"torque_limit": config.PAPER_TORQUE_LIMIT}


def _tuned():
    return wmr_gym.BacksteppingGains(**json.loads(TUNED.read_text())["gains"])


def test_no_schedule_is_the_fixed_gain_controller_sample_for_sample():
    tuned = _tuned()
    none = schedule_of(np.zeros(11), tuned)
    scenarios = ["paper-origin", *wmr_gym.ScenarioSet("nominal", "train", 3).draw(3)]
    ours = run_policies(none, scenarios, "backstepping", record=True, **LIMIT)
    fixed = run_policies(FixedGains(tuned), scenarios, "backstepping", record=True, **LIMIT)
    for a, b in zip(ours, fixed, strict=True):
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
        assert a.metrics == b.metrics


def test_the_blend_is_tanh_of_the_position_error_over_the_band():
    centre = np.array([0.1, 0.9, -0.2, 0.0, 0.3])
    far = np.array([0.2, 0.2, 0.3, -0.1, 0.0])
    near = np.array([-0.1, 0.3, -0.3, 0.1, 0.05])
    schedule = ErrorSchedule("backstepping", centre, far, near, 0.005)
    obs = np.zeros((3, len(OBS)))
    obs[1, OBS.e1], obs[1, OBS.e2] = 0.003, -0.004  # e_p = 5 mm, one band
    obs[2, OBS.e2] = 10.0
    action, _ = schedule.predict(obs)
    s = np.tanh(1.0)
    np.testing.assert_allclose(action[0], np.clip(centre + near, -1, 1))
    np.testing.assert_allclose(action[1], np.clip(centre + s * far + (1 - s) * near, -1, 1))
    np.testing.assert_allclose(action[2], np.clip(centre + far, -1, 1))  # k2 held at its bound
    assert action[2, 1] == 1.0
    single, _ = schedule.predict(obs[1])
    np.testing.assert_array_equal(single, action[1])
    gains = schedule.gains_at(0.0)
    assert list(gains.values()) == pytest.approx(
        wmr_gym.BacksteppingGains.denormalize(centre + near).tolist()
    )
    again = ErrorSchedule.from_dict(json.loads(json.dumps(schedule.to_dict())))
    np.testing.assert_array_equal(again.predict(obs)[0], action)
    with pytest.raises(ValueError, match="band must be a positive"):
        ErrorSchedule("backstepping", centre, far, near, 0.0)
    with pytest.raises(ValueError, match="backstepping has 5 gains"):
        ErrorSchedule.from_dict({**schedule.to_dict(), "centre": [0.0], "far": [0], "near": [0]})


def test_the_fit_returns_a_schedule_no_worse_than_the_centre_at_the_cost_it_reports():
    tuned = _tuned()
    variants = wmr_gym.ScenarioSet("nominal", "train", 0).draw(4)
    seen = []
    result = fit_schedule(tuned, variants, 20, 0, lambda n, b: seen.append((n, b)))
    assert result.evaluations == seen[-1][0] >= 20  # whole generations
    assert [b for _, b in seen] == sorted((b for _, b in seen), reverse=True)
    assert result.cost <= result.centre_cost
    (again,) = schedule_costs([result.schedule], variants)
    assert again == result.cost
    (centre,) = schedule_costs([schedule_of(np.zeros(11), tuned)], variants)
    assert centre == result.centre_cost


def test_rl_schedule_writes_a_finite_schedule_file_and_compare_scores_it(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["rl", "schedule", "--centre-gains", str(TUNED), "--evaluations", "12", "--seed", "1"]
    assert cli.main([*argv, "--variants", "2", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "schedule.json").read_text())
    assert doc["train"]["mean_cost"] <= doc["train"]["centre_mean_cost"]
    schedule = load_schedule(str(out / "schedule.json"))
    assert doc["gains_near"] == schedule.gains_at(0.0)
    capsys.readouterr()
    compare = ["rl", "compare", "--schedule", str(out / "schedule.json"), "--held-out", "2"]
    assert cli.main([*compare, "--tuned-gains", str(TUNED), "--out", str(tmp_path / "c")]) == 0
    rows = json.loads((tmp_path / "c" / "metrics.json").read_text())["rows"]
    assert list(rows) == ["error schedule", "tuned gains", "paper gains"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--evaluations", "0", "--seed", "0"],
            "--evaluations must be an integer in [1, 1000000], got 0",
        ),
        (["--evaluations", "5", "--seed", "-1"], "--seed must be an integer in"),
        (["--evaluations", "5", "--seed", "0", "--variants", "x"], "--variants must be an integer"),
    ],
)
def test_rl_schedule_bad_input_exits_2_with_one_line_and_writes_nothing(
    argv, message, tmp_path, capsys
):
    out = tmp_path / "o"
    base = ["rl", "schedule", "--centre-gains", str(TUNED), "--out", str(out)]
    assert cli.main([*base, *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not out.exists()


def test_compare_rejects_a_file_that_is_not_a_schedule(tmp_path, capsys):
    bad = tmp_path / "schedule.json"
    bad.write_text(json.dumps({"format": 1, "schedule": {"kind": "other"}}))
    argv = ["rl", "compare", "--schedule", str(bad), "--tuned-gains", str(TUNED)]
    assert cli.main([*argv, "--out", str(tmp_path / "c")]) == 2
    assert "not an error schedule" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_committed_schedule_reproduces_its_listed_metrics_and_training_cost():
    doc = json.loads((RESULTS / "metrics.json").read_text())
    path = doc["settings"]["schedule"]
    schedule = load_schedule(str(ROOT / path))
    fitted = json.loads((ROOT / path).read_text())
    train = fitted["train"]
    variants = wmr_gym.ScenarioSet(train["scenario_set"], "train", train["set_seed"]).draw(
        train["variants"]
    )
    (cost,) = schedule_costs([schedule], variants)
    assert cost == pytest.approx(train["mean_cost"], rel=1e-9)
    row = doc["rows"]["error schedule"]
    settings = doc["settings"]
    held_out = wmr_gym.ScenarioSet(settings["scenario_set"], "held_out", settings["set_seed"])
    named = list(row["scenarios"])
    runs = run_policies(schedule, [*named, *held_out.draw(3)], "backstepping", **LIMIT)
    for scenario, run in zip(named, runs, strict=False):
        for name, value in row["scenarios"][scenario].items():
            assert run.metrics[name] == pytest.approx(value, rel=1e-6, abs=1e-9), (scenario, name)
    for i, run in enumerate(runs[len(named) :]):
        for name, values in row["held_out"]["per_variant"].items():
            assert run.metrics[name] == pytest.approx(values[i], rel=1e-6, abs=1e-9), (i, name)
