"""The evaluate and perf commands: output shapes, gains files, and one-line errors with status 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import wmr_gym
from tune.commands import main

HEADER = "t,x,y,theta,v,omega,tau_r,tau_l,e1,e2,e3,z1,z2,v_c,omega_c,x_r,y_r,theta_r,v_r,omega_r"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tune", *args], capture_output=True, text=True, timeout=300
    )


def test_evaluate_json_is_the_design_pid_run_and_its_csv_reproduces_the_metrics(tmp_path, capsys):
    csv = tmp_path / "traj.csv"
    rc = main(["evaluate", "--controller", "pid", "--gains", "design", "--scenario", "circle",
               "--torque-limit", "0.5", "--save-trajectory", str(csv), "--json"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"controller", "scenario", "gains", "metrics", "cost", "torque_limit", "dt",
                        "control_period", "robot"}  # fmt: skip
    assert (doc["controller"], doc["scenario"]) == ("pid", "circle")
    assert (doc["torque_limit"], doc["dt"], doc["control_period"], doc["robot"]) == (
        0.5, 1e-3, 1e-3, None)  # fmt: skip
    # --gains design is eq. (15)-(16) in the README's sign convention
    expected_gains = {"k1": 45.0, "k2": 20.0, "k3": 50.0, "kp1": 2 / 103, "ki1": 1.5625 / 103,
                      "kd1": 0.0, "kp2": -(23.33 - 2) / 7159, "ki2": 1.5625 / 7159, "kd2": 0.0}  # fmt: skip
    assert doc["gains"] == pytest.approx(expected_gains, rel=1e-3)
    assert csv.read_text().splitlines()[0] == HEADER
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (20_001, len(HEADER.split(",")))  # circle: 20 s at dt = 1 ms
    col = {name: data[:, i] for i, name in enumerate(HEADER.split(","))}
    np.testing.assert_allclose(col["t"], np.arange(20_001) * 1e-3, rtol=1e-12, atol=1e-12)
    # the JSON metrics are the metric definitions applied to the CSV's samples
    m = doc["metrics"]
    e_p, e_h, t = np.hypot(col["e1"], col["e2"]), np.abs(col["e3"]), col["t"]
    assert m["itae_position"] == pytest.approx(np.trapezoid(t * e_p, t), rel=1e-9)
    assert m["iae_heading"] == pytest.approx(np.trapezoid(e_h, t), rel=1e-9)
    held = (col["tau_r"] ** 2 + col["tau_l"] ** 2)[:-1]  # the last sample's torque is not applied
    assert m["energy"] == pytest.approx(np.sum(held) * 1e-3, rel=1e-9)
    assert m["final_position_error"] == pytest.approx(e_p[-1], rel=1e-9)
    # row k holds the torque applied over [t_k, t_k + dt): the 0.5 N m limit is reached, not passed
    assert np.abs(data[:, 6:8]).max() == m["peak_torque"] == 0.5
    assert not m["diverged"]
    # the cost is the tuning cost's definition (docs/model.md) applied to the printed metrics
    w = wmr_gym.CostWeights()
    expected_cost = (w.position * m["itae_position"] + w.heading * m["itae_heading"]
                     + w.energy * m["energy"])  # fmt: skip
    assert doc["cost"] == pytest.approx(min(expected_cost, w.cap), rel=1e-12)
    # the reference columns are the circle's reference at each row's time
    ref = wmr_gym.get_scenario("circle").reference(col["t"])
    for i, name in enumerate(("x_r", "y_r", "theta_r", "v_r", "omega_r")):
        np.testing.assert_array_equal(col[name], ref[:, i])


def test_evaluate_reads_a_gains_file(tmp_path, capsys):
    gains = wmr_gym.BacksteppingGains(10.0, 5.0, 8.0, 100.0, 50.0)
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"controller": "backstepping", "gains": gains.to_dict()}))
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["gains"] == gains.to_dict()
    assert doc["torque_limit"] == 0.3  # the one default, the paper's
    expected = wmr_gym.simulate("paper-origin", "backstepping", gains, torque_limit=0.3).metrics
    assert doc["metrics"]["itae_position"] == pytest.approx(expected["itae_position"], rel=1e-12)


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("{not json", "is not valid JSON: Expecting property name"),
        ('{"controller": "backstepping", "gains": {"k1": 1}}',
         "missing backstepping gain(s): k2, k3, k4, k5"),
        ('{"controller": "backstepping", "gains": {"k1": 1, "k2": 1, "k3": 1, "k4": 1, '
         '"k5": 1, "k9": 2}}', "unknown backstepping gain(s) k9"),
        ('{"controller": "backstepping", "gains": {"k1": NaN, "k2": 1, "k3": 1, "k4": 1, '
         '"k5": 1}}', "gain 'k1' is NaN, not a finite number"),
        ('{"controller": "pid", "gains": {}}', "is for controller 'pid', not 'backstepping'"),
    ],
)  # fmt: skip
def test_bad_gains_file_is_one_line_and_status_2(tmp_path, capsys, content, fragment):
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err
    assert str(path) in err


GOOD = '"k2": 1, "k3": 1, "k4": 1, "k5": 1'


@pytest.mark.parametrize(
    "data, fragment",
    [
        ('{"controller": "backstepping"}'.encode("utf-16"), "is UTF-16 text; save it as UTF-8"),
        ('{"controller": "backstepping"}'.encode("utf-16-le"), "is UTF-16 text; save it as UTF-8"),
        (b'{"controller": "backstepping\xff"}', "is not UTF-8 text (byte 0xff at offset 28)"),
        (f'{{"controller": "backstepping", "gains": {{"k1": {"9" * 400}, {GOOD}}}}}'.encode(),
         "gain 'k1' is an integer of 400 digits, beyond a float's range"),
        (f'{{"controller": "backstepping", "gains": {{"k1": {"1" * 5000}, {GOOD}}}}}'.encode(),
         "gain 'k1' is an integer of 5000 digits, beyond a float's range"),
        (f'{{"controller": "backstepping", "gains": {{"k1": -1e400, {GOOD}}}}}'.encode(),
         "gain 'k1' is -1e400, beyond a float's range"),
        (f'{{"controller": "backstepping", "gains": {{"k1": Infinity, {GOOD}}}}}'.encode(),
         "gain 'k1' is Infinity, not a finite number"),
        (f'{{"controller": "backstepping", "gains": {{"k1": -Infinity, {GOOD}}}}}'.encode(),
         "gain 'k1' is -Infinity, not a finite number"),
        (b"[" * 100_000 + b"]" * 100_000, "is nested too deeply to be a gains file"),
        (b'{"controller": [1], "gains": {}}', "is for controller 'list', not 'backstepping'"),
        (b" " * 1_000_001, "is larger than 1000000 bytes"),
    ],
)  # fmt: skip
def test_gains_files_of_any_bytes_are_one_line_errors_naming_the_problem(
    tmp_path, capsys, data, fragment
):
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert (
        captured.err == f"error: gains file {str(path)!r}{captured.err.split(repr(str(path)))[1]}"
    )
    assert captured.err.count("\n") == 1 and fragment in captured.err


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--controller", "lqr"], "--controller: invalid choice: 'lqr'"),
        (["--controller", "pid", "--scenario", "moon"], "--scenario: invalid choice: 'moon'"),
        (["--controller", "pid", "--dt", "-0.001"], "--dt must be finite and > 0, got '-0.001'"),
        (["--controller", "pid", "--dt", "nan"], "--dt must be finite and > 0, got 'nan'"),
        (["--controller", "pid", "--dt", "-1e-3"], "--dt must be finite and > 0, got '-1e-3'"),
        (["--controller", "pid", "--dt", "-inf"], "--dt must be finite and > 0, got '-inf'"),
        (["--controller", "pid", "--dt", "1e-12"],
         "--dt 1e-12 s gives 2e+13 steps over paper-origin's 20 s (memory 2.6e+06 GB); "
         "at most 2000000 steps, so --dt >= 1e-05 s"),
        (["--controller", "pid", "--dt", "5e-324"], "gives inf steps"),
        (["--controller", "pid", "--dt", "1e-6"], "gives 2e+07 steps"),
        (["--controller", "pid", "--dt", "0.003"],
         "duration 20.0 s is not a whole number of steps of dt = 0.003 s"),
        (["--controller", "pid", "--torque-limit", "0"],
         "--torque-limit must be finite and > 0, got '0'"),
        (["--controller", "backstepping", "--gains", "design"],
         "--gains design is the pole-placement PID"),
    ],
)  # fmt: skip
def test_bad_arguments_are_one_line_and_status_2(tmp_path, capsys, args, fragment):
    out = tmp_path / "t.csv"
    assert main(["evaluate", *args, "--save-trajectory", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err
    assert not out.exists()


def test_module_entry_point_reports_errors_with_status_2():
    proc = run_cli("evaluate", "--controller", "nope")
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "--controller: invalid choice: 'nope'" in lines[0]


@pytest.mark.parametrize("repeats", ["0", "1001", "-1"])
def test_perf_rejects_repeats_outside_its_range_with_status_2(capsys, repeats):
    assert main(["perf", "--repeats", repeats]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (
        "error: python -m tune perf: argument --repeats: --repeats must be an integer in "
        f"[1, 1000], got {repeats}\n"
    )


PERF_KEYS = {"rollout_robot_steps_per_s", "simulate_paper_origin_s", "simulate_steps", "envs"}
PERF_ENV_KEYS = {
    "cartpole_step_us",
    "wmr_torque_step_us",
    "step_ratio",
    "step_ratio_target",
    "physics_steps_per_env_step",
    "vector_num_envs",
    "vector_env_steps_per_s",
    "vector_physics_steps_per_s",
    "vector_target_env_steps_per_s",
    "sb3",
}
PERF_SB3_KEYS = {
    "num_envs",
    "dummy_vec_env_steps_per_s",
    "wmr_vec_env_steps_per_s",
    "ratio",
    "ratio_target",
    "compiled_decision_env_steps_per_s",
    "ratio_ceiling",
}


@pytest.mark.slow  # 2-6 s of timed loops (CartPole and WMRTorque 40,000 steps each, 256 envs)
def test_perf_json_reports_every_figure_as_a_finite_positive_number(capsys):
    assert main(["perf", "--json", "--repeats", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == PERF_KEYS and set(doc["envs"]) == PERF_ENV_KEYS
    rates = doc["rollout_robot_steps_per_s"]
    assert set(rates) == {"1", "16", "256"}
    sb3 = doc["envs"].pop("sb3")  # None without the rl extra
    numbers = [*rates.values(), doc["simulate_paper_origin_s"], *doc["envs"].values()]
    if sb3 is not None:
        assert set(sb3) == PERF_SB3_KEYS and sb3["num_envs"] == 8 and sb3["ratio_target"] == 5.0
        numbers += sb3.values()
        dummy = sb3["dummy_vec_env_steps_per_s"]
        assert sb3["ratio"] == pytest.approx(sb3["wmr_vec_env_steps_per_s"] / dummy, rel=1e-12)
        assert sb3["ratio_ceiling"] == pytest.approx(
            sb3["compiled_decision_env_steps_per_s"] / dummy, rel=1e-12
        )
    assert all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in numbers)
    # what the figures are about, from the README: paper-origin is 20 s at dt = 1 ms; an env step
    # is 10 physics steps of 1 ms; the vector env runs 256 envs; the README's targets
    assert doc["simulate_steps"] == 20_000
    envs = doc["envs"]
    assert envs["physics_steps_per_env_step"] == 10 and envs["vector_num_envs"] == 256
    assert envs["step_ratio_target"] == 1.0 and envs["vector_target_env_steps_per_s"] == 1e6
    assert envs["step_ratio"] == pytest.approx(
        envs["wmr_torque_step_us"] / envs["cartpole_step_us"], rel=1e-12
    )
    assert envs["vector_physics_steps_per_s"] == pytest.approx(
        10 * envs["vector_env_steps_per_s"], rel=1e-12
    )
