"""A robot and a path of one's own, from the command line and from Python: robot files and path
CSVs refused with one line, scenarios recorded as data and resumed bit for bit, the search box's
overrides and its edge report, gains read from any search output, a path fitted to samples
tracking like the analytic curve it samples."""

import json
import math

import numpy as np
import pytest

import tune
import wmr_gym
from tune.commands import main
from tune.search.checkpoint import CHECKPOINT
from tune.search.sweep_spec import expand
from wmr_gym import PathReference, RobotParams, Scenario
from wmr_gym.scenario_records import scenario_from_dict, scenario_to_dict

ROBOT = """[robot]
mass = 2.0
inertia = 0.02
wheel_radius = 0.05
track_width = 0.30
com_offset = 0.05
torque_limit = 1.0
"""
WAYPOINTS = "x,y\n0,0\n2,0.5\n4,0\n5,2\n3,4\n"
OWN = RobotParams(mass=2.0, inertia=0.02, wheel_radius=0.05, track_width=0.3, com_offset=0.05)


def one_line(capsys) -> str:
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1, captured.err
    return captured.err


@pytest.fixture
def files(tmp_path):
    (tmp_path / "robot.toml").write_text(ROBOT)
    (tmp_path / "waypoints.csv").write_text(WAYPOINTS)
    return tmp_path


def _path_scenario() -> Scenario:
    reference = PathReference.from_waypoints([(0, 0), (2, 0.5), (4, 0), (5, 2), (3, 4)], 0.5)
    x, y, theta = reference(0.0)[:3]
    return Scenario("own-path", reference, (float(x), float(y) - 0.2, float(theta)), duration=12.0,
                    plant=OWN)  # fmt: skip


# --- bad input: one line, exit 2, nothing written ---------------------------------------------------


@pytest.mark.parametrize(
    "robot, fragment",
    [
        (ROBOT.replace("mass = 2.0\n", ""), "mass"),
        (ROBOT.replace("mass = 2.0", "mass = -2.0"), "mass must be"),
        (ROBOT.replace("inertia = 0.02", "inertia = nan"), "inertia"),
        (ROBOT + "colour = 1\n", "colour"),
        (ROBOT.replace("torque_limit = 1.0", 'torque_limit = "lots"'), "torque_limit"),
        (ROBOT + "[realism]\nfriction = 1\n", "friction"),
    ],
)
def test_a_bad_robot_file_is_one_line_naming_the_key(files, capsys, robot, fragment):
    (files / "robot.toml").write_text(robot)
    out = files / "out"
    args = ["tune", "--controller", "pid", "--robot", str(files / "robot.toml"), "--out", str(out)]
    assert main(args) == 2
    assert fragment in one_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize(
    "csv, fragment",
    [
        ("x,y\n0,0\n1,1\n", "at least 3"),
        ("x,y\n0,0\n1,nan\n2,2\n3,3\n", "line 3"),
        ("x,y\n0,0\n1,one\n2,2\n", "line 3, column y is 'one', not a number"),
        ("t,x,y\n0,0,0\n1,1,0\n1,2,0\n2,3,0\n", "line 4, t = 1.0 s does not increase"),
        ("x,y\n0,0\n1,1\n1,1\n2,2\n", "line 4 repeats the point"),
        ("a,b\n0,0\n1,1\n2,2\n", "the header must be x,y or t,x,y"),
        ("x,y\n0,0\n1,0\n0,0.001\n", "waypoint 1 (line 3)"),  # a cusp: it turns back
    ],
)
def test_a_bad_path_file_is_one_line_naming_its_row(files, capsys, csv, fragment):
    (files / "path.csv").write_text(csv)
    out = files / "out"
    args = ["tune", "--controller", "pid", "--path", str(files / "path.csv"), "--speed", "0.5",
            "--out", str(out)]  # fmt: skip
    assert main(args) == 2
    assert fragment in one_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("speed", ["0", "-1", "nan"])
def test_a_bad_speed_is_refused(files, capsys, speed):
    args = ["evaluate", "--controller", "pid", "--path", str(files / "waypoints.csv"), "--speed",
            speed]  # fmt: skip
    assert main(args) == 2
    assert "--speed" in one_line(capsys)


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["--speed", "0.5"], "--speed goes with --path"),
        (["--control-period", "0.0015"], "control_period"),
        (["--bounds", "k2=1:x"], "--bounds must be NAME=LO:HI"),
        (["--bounds", "k9=1:2"], "unknown backstepping gain 'k9'"),
        (["--bounds", "k2=3:2"], "0 < low < high"),
    ],
)
def test_bad_tune_options_are_one_line(tmp_path, capsys, extra, fragment):
    out = tmp_path / "out"
    assert main(["tune", "--controller", "backstepping", "--out", str(out), *extra]) == 2
    assert fragment in one_line(capsys)
    assert not out.exists()


# --- the command line on one's own robot and path ---------------------------------------------------


def test_evaluate_reproduces_the_cost_tune_recorded_with_a_control_period(files, capsys):
    out = files / "out"
    task = ["--robot", str(files / "robot.toml"), "--path", str(files / "waypoints.csv"),
            "--speed", "0.5", "--control-period", "0.01"]  # fmt: skip
    rc = main(["tune", "--controller", "pid", "--budget", "60", "--no-progress", "--out", str(out),
               "--json", *task])  # fmt: skip
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["control_period"] == 0.01
    assert summary["settings"]["torque_limit"] == 1.0
    capsys.readouterr()
    rc = main(["evaluate", "--controller", "pid", "--gains", str(out / "summary.json"), "--json",
               *task])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cost"] == summary["best"]["metrics"]["cost"]
    assert (
        doc["metrics"]["itae_position"]
        == (summary["best"]["metrics"]["scenarios"]["waypoints"]["itae_position"])
    )


def test_torque_limit_option_wins_over_the_robot_file(files, capsys):
    rc = main(["evaluate", "--controller", "pid", "--robot", str(files / "robot.toml"),
               "--torque-limit", "0.2", "--json"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["torque_limit"] == 0.2 and doc["metrics"]["peak_torque"] <= 0.2
    scenario = wmr_gym.get_scenario("paper-origin").with_options(plant=OWN)
    expected = wmr_gym.simulate(scenario, "pid", torque_limit=0.2).metrics
    assert doc["metrics"]["itae_position"] == expected["itae_position"]


def test_evaluate_reads_a_sweep_cell_and_a_summary(tmp_path, capsys):
    cell = {"settings": {"controller": "backstepping"},
            "best_gains": {"k1": 3.0, "k2": 40.0, "k3": 5.0, "k4": 30.0, "k5": 20.0}}  # fmt: skip
    summary = {"settings": {"controller": "backstepping"}, "best": {"gains": cell["best_gains"]}}
    for doc in (cell, summary):
        path = tmp_path / "record.json"
        path.write_text(json.dumps(doc))
        assert (
            main(["evaluate", "--controller", "backstepping", "--gains", str(path), "--json"]) == 0
        )
        assert json.loads(capsys.readouterr().out)["gains"] == cell["best_gains"]
    path.write_text(json.dumps({"settings": {"controller": "pid"}, "best": summary["best"]}))
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path)]) == 2
    assert "is for controller 'pid'" in one_line(capsys)


def test_the_search_box_overrides_and_the_edge_report(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["tune", "--controller", "backstepping", "--budget", "100", "--no-progress",
               "--scenario", "paper-origin", "--bounds", "k1=0.1:0.2,k5=1:2000", "--out",
               str(out)])  # fmt: skip
    assert rc == 0
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    box = summary["settings"]["bounds"]
    assert box["k1"] == [0.1, 0.2] and box["k5"] == [1.0, 2000.0] and box["k2"] == [0.1, 300.0]
    best = summary["best"]["gains"]
    assert all(box[g][0] <= v <= box[g][1] for g, v in best.items())
    # the edge report, recomputed from its definition: within 1 % of the box's log width
    expected = []
    for gain, value in best.items():
        low, high = box[gain]
        x = 2 * (math.log(value) - math.log(low)) / (math.log(high) - math.log(low)) - 1
        if abs(x) >= 0.98:
            expected.append((gain, "high" if x > 0 else "low"))
    assert [(e["gain"], e["edge"]) for e in summary["at_bounds"]] == expected
    assert expected  # this short search leaves k2 and k3 at the top of the default box
    for gain, edge in expected:
        assert f"warning: tuned {gain} = " in err and f"at the {edge} edge" in err


# --- from Python ------------------------------------------------------------------------------------


def test_a_scenario_record_rebuilds_the_scenario_exactly():
    for scenario in (_path_scenario(), wmr_gym.get_scenario("circle"),
                     wmr_gym.scenario_set("realistic", 1)[0]):  # fmt: skip
        doc = json.loads(json.dumps(scenario_to_dict(scenario)))
        rebuilt = scenario_from_dict(doc)
        assert rebuilt == scenario
        assert np.array_equal(rebuilt.reference.to_array(), scenario.reference.to_array())


def test_run_with_custom_scenarios_writes_its_outputs_and_resumes_bit_for_bit(tmp_path):
    scenarios = [_path_scenario(), wmr_gym.get_scenario("circle").with_options(plant=OWN)]
    settings = {"controller": "backstepping", "budget": 80, "torque_limit": 1.0}
    whole = tune.run(scenarios, out=tmp_path / "whole", **settings)
    assert whole.status == "complete"
    for name in ("best_gains.json", "summary.json", "history.csv", CHECKPOINT):
        assert (tmp_path / "whole" / name).is_file()
    recorded = json.loads((tmp_path / "whole" / "summary.json").read_text())["settings"]
    assert [scenario_from_dict(s) for s in recorded["scenarios"]] == scenarios
    part = tune.run(scenarios, out=tmp_path / "part", should_stop=lambda s: s.generation >= 3,
                    **settings)  # fmt: skip
    assert part.status == "interrupted"
    with pytest.raises(ValueError, match="holds the checkpoint"):
        tune.run(scenarios, out=tmp_path / "part", **settings)
    resumed = tune.run(scenarios, out=tmp_path / "part", resume=True, **settings)
    assert resumed.status == "complete"
    assert resumed.best == whole.best

    def timeless(history):
        return [{k: v for k, v in h.items() if k != "wall_time_s"} for h in history]

    assert timeless(resumed.state.history) == timeless(whole.state.history)
    # another path is other settings: refused
    other = [_path_scenario().with_options(duration=11.0), scenarios[1]]
    with pytest.raises(ValueError, match="settings"):
        tune.run(other, out=tmp_path / "part", resume=True, **settings)


def test_a_path_fitted_to_samples_of_the_circle_tracks_like_the_circle():
    circle = wmr_gym.get_scenario("circle")
    t = np.arange(0.0, circle.duration + 1e-9, 0.01)  # 100 Hz
    xy = circle.reference(t)[:, :2]
    fitted = circle.with_options(reference=PathReference.from_samples(t, xy[:, 0], xy[:, 1]))
    # The PID at 0.3 N m is left out: saturated, its integrators make this run chaotic (a circle
    # of radius 2 (1 + 1e-9) m moves its ITAE by 8 %), so no fit can be judged by it.
    for controller, limit in (("backstepping", 0.3), ("backstepping", None), ("pid", None)):
        want = wmr_gym.simulate(circle, controller, torque_limit=limit).metrics["itae_position"]
        got = wmr_gym.simulate(fitted, controller, torque_limit=limit).metrics["itae_position"]
        assert got == pytest.approx(want, rel=0.01)


def test_a_sweep_cell_on_a_robot_file_and_a_path(files):
    (cell,) = expand({"controller": "backstepping", "robot": "robot.toml",
                      "path": "waypoints.csv", "speed": 0.5}, files)  # fmt: skip
    (scenario,) = cell.config.tasks()
    assert scenario.name == "waypoints" and scenario.plant == OWN
    assert isinstance(scenario.reference, PathReference)
    assert cell.config.torque_limit == 1.0
    assert cell.config.robot == OWN


def test_a_bound_of_ones_own_task_is_cached_apart_from_the_built_in_one(tmp_path):
    from tune.files.bound_cache import cache_path

    built_in = cache_path("paper-origin", 0.3, tmp_path)
    assert built_in.name == "paper-origin-0.3Nm.json"  # the committed cache's names stay
    assert cache_path(wmr_gym.get_scenario("paper-origin"), 0.3, tmp_path) == built_in
    own = wmr_gym.get_scenario("paper-origin").with_options(plant=OWN)
    tagged = cache_path(own, 0.3, tmp_path)
    assert tagged.name.startswith("paper-origin-task") and tagged != built_in
    assert cache_path(_path_scenario(), 1.0, tmp_path).name.startswith("own-path-task")


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["bound"], "give one of --scenario and --path"),
        (["bound", "--scenario", "circle", "--path", "p.csv", "--speed", "1"], "give one of"),
        (["robustness", "--robot", "missing.toml"], "--robot"),
        (
            [
                "evaluate",
                "--controller",
                "pid",
                "--scenario",
                "circle",
                "--path",
                "waypoints.csv",
                "--speed",
                "0.5",
            ],
            "--scenario and --path exclude each other",
        ),  # fmt: skip
        (
            [
                "tune",
                "--controller",
                "pid",
                "--scenario-set",
                "nominal",
                "--path",
                "waypoints.csv",
                "--speed",
                "0.5",
            ],
            "--path and --scenario-set exclude each other",
        ),  # fmt: skip
        (["evaluate", "--controller", "pid", "--path", "waypoints.csv"], "give a speed"),
    ],
)
def test_robot_and_path_options_refuse_what_does_not_go_together(files, capsys, monkeypatch,
                                                                   args, fragment):  # fmt: skip
    monkeypatch.chdir(files)
    (files / "p.csv").write_text(WAYPOINTS)
    assert main(args) == 2
    assert fragment in one_line(capsys)
    assert sorted(p.name for p in files.iterdir()) == ["p.csv", "robot.toml", "waypoints.csv"]
