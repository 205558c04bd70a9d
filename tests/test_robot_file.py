"""Robot files: parsing and refusals (one line naming the file and the key), the JSON record,
scenario sets around a robot, and the envs' ``robot`` argument reaching the kernel's batch."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wmr_gym
from wmr_gym import Realism, RobotParams, ScenarioSet, scenario_set
from wmr_gym.envs import GAINS_ID, TORQUE_ID, WMREnv, WMRVectorEnv
from wmr_gym.envs.core import DEFAULT_TORQUE_LIMIT
from wmr_gym.robot_file import Robot, load_robot

ROBOT = """\
[robot]
mass = 2.0          # kg
inertia = 0.02      # kg m^2
wheel_radius = 0.05 # m
track_width = 0.30  # m
com_offset = 0.05   # m
torque_limit = 1.0  # N m
"""
REALISM = """\
[realism]
viscous = 1e-5
sensor_noise = [0.004, 0.004, 0.01, 0.02, 0.04]
disturbance = "constant"
disturbance_torque = [0.01, -0.01]
speed_limit = "none"
delay = 2
"""
PARAMS = RobotParams(mass=2.0, inertia=0.02, wheel_radius=0.05, track_width=0.30, com_offset=0.05)


def write(tmp_path: Path, text: str, name: str = "robot.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_valid_file_gives_its_parameters_limit_and_realism(tmp_path):
    path = write(tmp_path, ROBOT + REALISM)
    robot = load_robot(path)
    assert robot.params == PARAMS
    assert robot.torque_limit == 1.0 and robot.torque_limit_given
    assert robot.realism == Realism(
        viscous=1e-5,
        sensor_noise=(0.004, 0.004, 0.01, 0.02, 0.04),
        disturbance="constant",
        disturbance_torque=(0.01, -0.01),
        delay=2,
    )
    assert robot.source == str(path) and robot.has_realism
    assert RobotParams.from_file(path) == PARAMS
    assert RobotParams.from_file(str(path)) == PARAMS


def test_the_record_round_trips_through_json(tmp_path):
    robot = load_robot(write(tmp_path, ROBOT + REALISM))
    record = json.loads(json.dumps(robot.to_dict()))
    assert Robot.from_dict(record) == robot
    assert record["params"]["mass"] == 2.0 and record["realism"]["sensor_noise"][4] == 0.04
    bare = load_robot(write(tmp_path, ROBOT.replace("torque_limit = 1.0  # N m\n", "")))
    assert Robot.from_dict(json.loads(json.dumps(bare.to_dict()))) == bare
    with pytest.raises(ValueError, match="keys source, params"):
        Robot.from_dict({**record, "extra": 1})
    with pytest.raises(ValueError, match="malformed robot record"):
        Robot.from_dict({**record, "params": {**record["params"], "weight": 1.0}})


def test_none_means_no_limit_and_absent_means_not_given(tmp_path):
    none = load_robot(write(tmp_path, ROBOT.replace("1.0  # N m", '"none"'), "none.toml"))
    assert none.torque_limit is None and none.torque_limit_given
    assert none.torque_limit_or(0.3) is None
    absent = load_robot(write(tmp_path, ROBOT.replace("torque_limit = 1.0  # N m\n", "")))
    assert absent.torque_limit is None and not absent.torque_limit_given
    assert absent.torque_limit_or(0.3) == 0.3
    assert absent.realism == Realism() and not absent.has_realism
    zero_offset = load_robot(write(tmp_path, ROBOT.replace("com_offset = 0.05", "com_offset = 0")))
    assert zero_offset.params.com_offset == 0.0


BAD = [
    # (what replaces what in ROBOT + REALISM, the key the message must name)
    (("inertia = 0.02      # kg m^2\n", ""), r"\[robot\] missing key inertia"),
    (("mass = 2.0", "mass = -2.0"), r"\[robot\] mass must be a finite number > 0 kg, got -2\.0"),
    (("mass = 2.0", "mass = nan"), r"\[robot\] mass must be a finite number > 0 kg, got nan"),
    (("mass = 2.0", "mass = inf"), r"\[robot\] mass .* got inf"),
    (("wheel_radius = 0.05", "wheel_radius = 0"), r"\[robot\] wheel_radius .*> 0 m, got 0"),
    (("com_offset = 0.05", "com_offset = -0.01"), r"\[robot\] com_offset .*>= 0 m, got -0\.01"),
    (("track_width = 0.30", 'track_width = "wide"'), r'\[robot\] track_width .*got "wide"'),
    (("inertia = 0.02", "inertia = true"), r"\[robot\] inertia .*kg m\^2, got true"),
    (("torque_limit = 1.0", "torque_limit = 0.0"), r'torque_limit .*> 0 N m or "none"'),
    (("torque_limit = 1.0", 'torque_limit = "None"'), r'torque_limit .*got "None"'),
    (("mass = 2.0", "mass = 2.0\nweight = 1.0"), r"\[robot\] unknown key weight; allowed: mass"),
    (("viscous = 1e-5", "viscous = 1e-5\nfriction = 1"), r"\[realism\] unknown key friction"),
    (("[realism]", "[wheels]"), r"unknown table \[wheels\]"),
    (("mass = 2.0", "mass = = 2.0"), r"invalid TOML: .*line 2"),
    (("viscous = 1e-5", "viscous = -1e-5"), r"\[realism\] viscous must be .*N m s/rad"),
    (("delay = 2", "delay = 2.5"), r"\[realism\] delay must be a whole number of samples"),
    (("delay = 2", 'delay = "two"'), r"\[realism\] delay .*got \"two\""),
    (("0.004, 0.004, 0.01", "0.004, 0.01"), r"\[realism\] sensor_noise must be 5 numbers .*\[m\]"),
    (('"constant"', '"wind"'), r"\[realism\] unknown disturbance 'wind'"),
    (('speed_limit = "none"', "speed_limit = -3.0"), r'\[realism\] speed_limit .*or "none"'),
]


@pytest.mark.parametrize(("change", "message"), BAD)
def test_each_bad_input_is_refused_in_one_line_naming_the_file_and_key(tmp_path, change, message):
    text = ROBOT + REALISM
    assert change[0] in text  # the case changes what it means to
    path = write(tmp_path, text.replace(*change, 1))
    with pytest.raises(ValueError, match=message) as caught:
        load_robot(path)
    assert str(caught.value).startswith(f"{path}: ") and "\n" not in str(caught.value)
    if r"\[realism\]" not in message:  # from_file refuses the rest alike
        with pytest.raises(ValueError, match=message):
            RobotParams.from_file(path)


def test_a_missing_file_a_missing_table_and_a_noise_disturbance_below_zero_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"nowhere\.toml: cannot read the robot file"):
        load_robot(tmp_path / "nowhere.toml")
    with pytest.raises(ValueError, match=r"missing the \[robot\] table \(keys mass \[kg\]"):
        load_robot(write(tmp_path, REALISM))
    with pytest.raises(ValueError, match=r"robot must be a table"):
        load_robot(write(tmp_path, "robot = 5\n"))
    noise = REALISM.replace('"constant"', '"noise"')
    with pytest.raises(ValueError, match=r"\[realism\] disturbance_torque of a noise"):
        load_robot(write(tmp_path, ROBOT + noise))


# --- scenario sets around a robot -------------------------------------------------------------


def test_a_set_around_a_robot_gives_its_variants_that_plant():
    for name in ("nominal", "mismatch-20", "realistic"):
        for s in ScenarioSet(name, "train", 3, plant=PARAMS).draw(5):
            assert s.plant == PARAMS
    assert all(s.plant == PARAMS for s in scenario_set("nominal", 4, plant=PARAMS))


def test_mismatch_perturbs_around_the_robot_within_twenty_percent():
    variants = ScenarioSet("mismatch-20", plant=PARAMS).draw(200)
    nominal = np.array([getattr(PARAMS, f) for f in wmr_gym.realism.MISMATCH_FIELDS])
    true = np.array(
        [
            [getattr(s.realism.plant(s.plant), f) for f in wmr_gym.realism.MISMATCH_FIELDS]
            for s in variants
        ]
    )
    ratio = true / nominal - 1.0
    assert np.all(np.abs(ratio) <= 0.2 + 1e-12)
    assert np.all(np.abs(ratio).max(axis=0) > 0.18)  # the whole band is used, around PARAMS


def test_the_paper_default_and_the_tasks_are_unchanged_by_the_plant():
    for name in ("nominal", "mismatch-20", "realistic"):
        for split in ("train", "held_out"):
            default = ScenarioSet(name, split, 7).variant(11)
            assert ScenarioSet(name, split, 7, plant=RobotParams.paper()).variant(11) == default
            assert scenario_set(name, 12, 7, split=split)[11] == default
            around = ScenarioSet(name, split, 7, plant=PARAMS).variant(11)
            assert around != default
            assert dataclasses.replace(around, plant=default.plant) == default
    with pytest.raises(ValueError, match="plant must be a RobotParams"):
        ScenarioSet("nominal", plant={"mass": 1.0})


# --- the envs' robot argument -----------------------------------------------------------------


def _plants(env) -> tuple[np.ndarray, np.ndarray]:
    members = env.unwrapped._robots.members
    return members.plant, members.nominal


def _speed_after_full_push(env) -> float:
    """v [m/s] after one 10 ms step of action (1, 1) from rest: omega stays 0, so
    v_dot = 2 tau_max / (m r) exactly."""
    env.reset(seed=0)
    env.step(np.ones(2, np.float32))
    return float(env.unwrapped.state[3])


def test_gym_make_with_a_robot_file_runs_that_robot_at_its_torque_limit(tmp_path):
    path = write(tmp_path, ROBOT)
    env = gym.make(TORQUE_ID, robot=path)
    plant, nominal = _plants(env)
    np.testing.assert_array_equal(plant[0], PARAMS.coefficients())
    np.testing.assert_array_equal(nominal[0], PARAMS.coefficients())
    assert env.unwrapped.scenario.plant == PARAMS
    assert _speed_after_full_push(env) == pytest.approx(2 * 1.0 / (2.0 * 0.05) * 0.01, rel=1e-9)
    # an explicit torque limit wins over the file's
    env = gym.make(TORQUE_ID, robot=str(path), torque_limit=0.5)
    assert _speed_after_full_push(env) == pytest.approx(2 * 0.5 / (2.0 * 0.05) * 0.01, rel=1e-9)
    env.reset(options={"scenario": "circle"})  # a scenario given later runs the robot too
    np.testing.assert_array_equal(_plants(env)[0][0], PARAMS.coefficients())


def test_the_torque_default_is_the_papers_limit_and_a_file_without_one_keeps_it(tmp_path):
    assert DEFAULT_TORQUE_LIMIT == 0.3
    paper = RobotParams.paper()
    expected = 2 * 0.3 / (paper.mass * paper.wheel_radius) * 0.01
    assert _speed_after_full_push(gym.make(TORQUE_ID)) == pytest.approx(expected, rel=1e-9)
    path = write(tmp_path, ROBOT.replace("torque_limit = 1.0  # N m\n", ""))
    env = gym.make(TORQUE_ID, robot=path)
    assert env.unwrapped.config.torque_limit == 0.3
    assert _speed_after_full_push(env) == pytest.approx(2 * 0.3 / 0.1 * 0.01, rel=1e-9)
    none = write(tmp_path, ROBOT.replace("1.0  # N m", '"none"'), "none.toml")
    with pytest.raises(ValueError, match=r'none\.toml sets torque_limit = "none"'):
        gym.make(TORQUE_ID, robot=none)
    assert gym.make(GAINS_ID, robot=none).unwrapped.config.torque_limit is None
    assert gym.make(GAINS_ID, robot=path).unwrapped.config.torque_limit is None
    assert gym.make(GAINS_ID, robot=write(tmp_path, ROBOT)).unwrapped.config.torque_limit == 1.0


def test_robot_params_replace_the_plant_of_named_scenarios_and_set_variants():
    env = WMREnv("backstepping", "paper-offset", robot=PARAMS)
    env.reset(seed=0)
    env.step(np.zeros(5, np.float32))
    np.testing.assert_array_equal(_plants(env)[1][0], PARAMS.coefficients())
    assert env.config.torque_limit is None  # RobotParams carry no limit: the mode's default
    vec = WMRVectorEnv(4, "torque", robot=PARAMS, scenario_set="mismatch-20")
    vec.reset(seed=1)
    plant, nominal = _plants(vec)
    np.testing.assert_array_equal(nominal, np.tile(PARAMS.coefficients(), (4, 1)))
    ratio = plant[:, :5] / PARAMS.coefficients()[:5] - 1.0
    assert np.all(np.abs(ratio) <= 0.2 + 1e-12) and np.any(ratio != 0.0)
    assert all(s.plant == PARAMS for s in vec.scenarios)
    with pytest.raises(ValueError, match="a robot record has the keys"):
        WMREnv("torque", robot={"mass": 2.0})  # a mapping is read as a Robot's record
    with pytest.raises(ValueError, match="robot must be a robot file's path"):
        WMREnv("torque", robot=2.0)
    record = Robot(PARAMS, torque_limit=0.5, torque_limit_given=True).to_dict()
    env = WMREnv("torque", robot=record)
    assert env.config.torque_limit == 0.5 and env.scenario.plant == PARAMS
    with pytest.raises(ValueError, match="cannot read the robot file"):
        WMREnv("torque", robot="no-such-robot.toml")


def test_a_files_realism_becomes_the_scenarios_and_excludes_an_imperfect_set(tmp_path):
    path = write(tmp_path, ROBOT + REALISM)
    robot = load_robot(path)
    env = WMREnv("torque", "circle", robot=path)
    assert env.scenario.realism == robot.realism and env.scenario.plant == PARAMS
    env.reset(seed=0)
    _, _, terminated, _, _ = env.step(np.zeros(2, np.float32))
    assert not terminated
    imperfections = env._robots.imperfections
    assert imperfections is not None
    np.testing.assert_array_equal(imperfections.realism[0], robot.realism.to_array())
    # the nominal set's variants take it, each with its own noise seed
    vec = WMRVectorEnv(3, "torque", robot=robot, scenario_set="nominal")
    vec.reset(seed=0)
    seeds = {s.realism.seed for s in vec.scenarios}
    assert len(seeds) == 3 and all(s.realism.viscous == 1e-5 for s in vec.scenarios)
    with pytest.raises(ValueError, match=r"realism options of its own .* give one of the two"):
        WMRVectorEnv(2, "torque", robot=robot, scenario_set="realistic")
    with pytest.raises(ValueError, match=r"give one of the two"):
        env.reset(options={"scenario_set": "mismatch-20"})


def test_the_robots_realism_seed_keys_a_named_scenario():
    robot = Robot(PARAMS, realism=Realism(sensor_noise=(0.01,) * 5, seed=5))
    env = WMREnv("torque", "circle", robot=robot)
    assert env.scenario.realism.seed == 5 and env.scenario.realism.noisy
    assert env.config.torque_limit == DEFAULT_TORQUE_LIMIT
    assert math.isclose(env.scenario.plant.mass, 2.0)
