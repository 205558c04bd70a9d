"""examples/README.md's commands, run as written in a copy of the folder: the tuned cost on the
example robot and path is below the paper gains' and ``evaluate`` reproduces it."""

import json
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _commands() -> list[list[str]]:
    text = (EXAMPLES / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1)
    return [shlex.split(line) for line in block.splitlines() if line.strip()]


def test_the_example_tunes_and_evaluates_the_robot_on_its_path(tmp_path):
    work = tmp_path / "examples"
    shutil.copytree(EXAMPLES, work)
    commands = _commands()
    assert [c[:4] for c in commands] == [
        ["python", "-m", "tune", "tune"],
        ["python", "-m", "tune", "evaluate"],
    ]
    runs = []
    for command in commands:
        proc = subprocess.run(
            [sys.executable, *command[1:]], cwd=work, capture_output=True, text=True, timeout=600
        )
        assert proc.returncode == 0, proc.stderr
        runs.append(proc)
    summary = json.loads((work / "own-robot" / "summary.json").read_text())
    tuned = summary["best"]["metrics"]["cost"]
    paper = summary["hand_tuned"]["metrics"]["cost"]
    assert tuned < paper
    assert summary["settings"]["torque_limit"] == 1.0  # the robot file's
    (scenario,) = summary["settings"]["scenarios"]
    assert scenario["name"] == "waypoints" and scenario["reference"]["kind"] == "path"
    assert scenario["plant"]["mass"] == 2.0
    # tune printed the tuned cost; evaluate prints the same one
    printed = re.search(r"tuned ([0-9.e+-]+)\n", runs[0].stdout).group(1)
    shown = re.search(r"cost: ([0-9.e+-]+) ", runs[1].stdout).group(1)
    assert float(printed) == float(f"{tuned:.4g}")
    assert float(shown) == float(f"{tuned:.6g}")
    header = (work / "own-robot" / "trajectory.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(work / "own-robot" / "trajectory.csv", delimiter=",", skiprows=1)
    col = {name: data[:, i] for i, name in enumerate(header)}
    # the path starts on the robot, heading along the path; the robot ends on the last waypoint
    assert np.hypot(col["x"][0] - 0.0, col["y"][0] - 0.0) < 1e-12
    assert np.hypot(col["x_r"][-1] - 3.0, col["y_r"][-1] - 4.0) < 0.01
    assert np.hypot(col["x"][-1] - col["x_r"][-1], col["y"][-1] - col["y_r"][-1]) < 0.05
