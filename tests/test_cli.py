"""The evaluate and perf commands: output shapes, gains files, and one-line errors with status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import wmr_gym
from tune.cli import main

HEADER = "t,x,y,theta,v,omega,tau_r,tau_l,e1,e2,e3,z1,z2,v_c,omega_c"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tune", *args], capture_output=True, text=True, timeout=300
    )


def test_evaluate_json_matches_simulate_and_writes_trajectory(tmp_path, capsys):
    csv = tmp_path / "traj.csv"
    rc = main(["evaluate", "--controller", "pid", "--gains", "design", "--scenario", "circle",
               "--torque-limit", "0.5", "--save-trajectory", str(csv), "--json"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"controller", "scenario", "gains", "metrics"}
    expected = wmr_gym.simulate("circle", "pid", wmr_gym.design_pid(wmr_gym.RobotParams.paper()),
                                torque_limit=0.5)  # fmt: skip
    assert doc["gains"] == expected.gains
    assert doc["metrics"] == pytest.approx(expected.metrics, rel=1e-12)
    assert csv.read_text().splitlines()[0] == HEADER
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == expected.data.shape
    # row k holds the torque applied over [t_k, t_k + dt): it respects the limit
    assert np.abs(data[:, 6:8]).max() <= 0.5


def test_evaluate_reads_a_gains_file(tmp_path, capsys):
    gains = wmr_gym.BacksteppingGains(10.0, 5.0, 8.0, 100.0, 50.0)
    path = tmp_path / "g.json"
    path.write_text(json.dumps({"controller": "backstepping", "gains": gains.to_dict()}))
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["gains"] == gains.to_dict()
    expected = wmr_gym.simulate("paper-origin", "backstepping", gains).metrics
    assert doc["metrics"]["itae_position"] == pytest.approx(expected["itae_position"], rel=1e-12)


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("{not json", "not valid JSON"),
        ('{"controller": "backstepping", "gains": {"k1": 1}}', "missing"),
        ('{"controller": "backstepping", "gains": {"k1": 1, "k2": 1, "k3": 1, "k4": 1, '
         '"k5": 1, "k9": 2}}', "unknown"),
        ('{"controller": "backstepping", "gains": {"k1": NaN, "k2": 1, "k3": 1, "k4": 1, '
         '"k5": 1}}', "finite"),
        ('{"controller": "pid", "gains": {}}', "is for controller"),
    ],
)  # fmt: skip
def test_bad_gains_file_is_one_line_and_status_2(tmp_path, capsys, content, fragment):
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["evaluate", "--controller", "backstepping", "--gains", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--controller", "lqr"], "lqr"),
        (["--controller", "pid", "--scenario", "moon"], "moon"),
        (["--controller", "pid", "--dt", "-0.001"], "--dt"),
        (["--controller", "pid", "--dt", "nan"], "--dt"),
        (["--controller", "pid", "--dt", "0.003"], "whole number"),
        (["--controller", "pid", "--torque-limit", "0"], "--torque-limit"),
        (["--controller", "backstepping", "--gains", "design"], "design"),
    ],
)
def test_bad_arguments_are_one_line_and_status_2(tmp_path, capsys, args, fragment):
    out = tmp_path / "t.csv"
    assert main(["evaluate", *args, "--save-trajectory", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err
    assert not out.exists()


def test_module_entry_point_reports_errors_with_status_2():
    proc = run_cli("evaluate", "--controller", "nope")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


def test_perf_json_reports_every_figure(capsys):
    assert main(["perf", "--json", "--repeats", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["rollout_robot_steps_per_s"]) == {"1", "16", "256"}
    assert all(v > 0 for v in doc["rollout_robot_steps_per_s"].values())
    assert doc["simulate_paper_origin_s"] > 0
