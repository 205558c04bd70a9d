"""An audit of the reliability contract with hostile but realistic inputs (issue "reliability,
round two"), none of them the issue's own: ``python tests/audits/round_two.py`` from the
repository root prints one line per input that breaks the contract and the counts.

Command-line inputs run in this process through ``tune.commands.main``: a refusal must be status
2 and one stderr line, a success status 0; neither may raise (a traceback) or print a non-finite
number. Library inputs must raise ValueError or TypeError with a message, or succeed with finite
numbers."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import pickle
import re
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np

import wmr_gym
from tune.commands import main

ROOT = Path(__file__).resolve().parents[2]
T = Path(tempfile.mkdtemp(prefix="audit-"))
ROBOT = "[robot]\nmass = 2.0\ninertia = 0.02\nwheel_radius = 0.05\ntrack_width = 0.3\ncom_offset = 0.05\n"
NONFINITE = re.compile(r"\b(nan|inf|-inf|NaN|Infinity)\b")


DOUBLED_PREFIX = re.compile(r"error:\s*\w*(Error|error):")


def write(name: str, text: str | bytes) -> str:
    path = T / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return str(path)


def cli(argv: list[str]) -> tuple[int | str, str, str]:
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            status = main(argv)
    except BaseException as exc:  # noqa: BLE001 - what the audit looks for
        return f"raised {type(exc).__name__}: {exc}", out.getvalue(), err.getvalue()
    return status, out.getvalue(), err.getvalue()


def cli_ok(argv: list[str], expect: int) -> str | None:
    status, out, err = cli(argv)
    if isinstance(status, str):
        return status
    if status != expect:
        return f"status {status}, expected {expect}: {err.strip()[:200]}"
    if expect == 2 and err.count("\n") != 1:
        return f"{err.count(chr(10))} stderr lines: {err[:200]!r}"
    if "Traceback" in err:
        return "a traceback"
    if DOUBLED_PREFIX.search(err):
        return f"a doubled prefix: {err[:200]!r}"
    if NONFINITE.search(out):
        return f"a non-finite number in the output: {out[:200]!r}"
    return None


def lib_ok(fn) -> str | None:
    try:
        value = fn()
    except (ValueError, TypeError) as exc:
        return None if str(exc) else "an empty message"
    except BaseException as exc:  # noqa: BLE001
        return f"raised {type(exc).__name__}: {exc}"
    values = value.values() if isinstance(value, dict) else [value]
    for v in values:
        arr = np.asarray(v, dtype=float) if not isinstance(v, (str, bytes)) else np.zeros(1)
        if not np.all(np.isfinite(arr)):
            return f"returned a non-finite value {v!r}"
    return None


CASES: list[tuple[str, object]] = []


def case(name, check) -> None:
    CASES.append((name, check))


# --- robot files ---------------------------------------------------------------------------------
for label, text in [
    ("empty file", ""),
    ("no [robot]", "[robots]\nmass = 1\n"),
    ("mass = 0", ROBOT.replace("mass = 2.0", "mass = 0")),
    ("mass = -inf", ROBOT.replace("mass = 2.0", "mass = -inf")),
    ("mass as string", ROBOT.replace("mass = 2.0", 'mass = "2"')),
    ("mass as array", ROBOT.replace("mass = 2.0", "mass = [2.0]")),
    ("mass true", ROBOT.replace("mass = 2.0", "mass = true")),
    ("inertia 1e400", ROBOT.replace("inertia = 0.02", "inertia = 1e400")),
    ("com_offset negative", ROBOT.replace("com_offset = 0.05", "com_offset = -0.01")),
    ("duplicate key", ROBOT + "mass = 3.0\n"),
    ("torque_limit 0", ROBOT + "torque_limit = 0\n"),
    ("torque_limit NONE", ROBOT + 'torque_limit = "NONE!"\n'),
    ("realism delay float", ROBOT + "[realism]\ndelay = 1.5\n"),
    ("realism noise 3 values", ROBOT + "[realism]\nsensor_noise = [0.1, 0.1, 0.1]\n"),
    ("realism negative viscous", ROBOT + "[realism]\nviscous = -1.0\n"),
    ("extra table", ROBOT + "[motors]\nkv = 1\n"),
    ("binary junk", "\x00\x01\x02"),
    ("utf-16", "[robot]".encode("utf-16")),
]:
    f = write(f"robot-{len(CASES)}.toml", text)
    case(
        f"robot file: {label}",
        lambda f=f: cli_ok(["evaluate", "--controller", "pid", "--robot", f], 2),
    )
case(
    "robot file: a folder",
    lambda: cli_ok(["evaluate", "--controller", "pid", "--robot", str(T)], 2),
)
case(
    "robot file: missing",
    lambda: cli_ok(["tune", "--controller", "pid", "--robot", str(T / "no.toml")], 2),
)

# --- path files ----------------------------------------------------------------------------------
for label, text, extra in [
    ("header only", "x,y\n", ["--speed", "1"]),
    ("semicolons", "x;y\n0;0\n1;1\n2;0\n", ["--speed", "1"]),
    ("three columns without t", "x,y,z\n0,0,0\n1,1,1\n2,2,2\n", ["--speed", "1"]),
    ("ragged row", "x,y\n0,0\n1\n2,2\n", ["--speed", "1"]),
    ("inf cell", "x,y\n0,0\n1,inf\n2,0\n", ["--speed", "1"]),
    ("t decreasing", "t,x,y\n0,0,0\n2,1,0\n1,2,0\n3,3,0\n4,4,0\n5,5,0\n6,6,0\n", []),
    ("t with speed", "t,x,y\n0,0,0\n1,1,0\n2,2,0\n3,3,0\n4,4,0\n5,5,0\n", ["--speed", "1"]),
    ("waypoints without speed", "x,y\n0,0\n1,0\n2,1\n", []),
    ("reversal", "x,y\n0,0\n2,0\n1,0\n", ["--speed", "1"]),
    ("huge coordinate", "x,y\n0,0\n1e7,0\n2e7,1\n", ["--speed", "1"]),
    ("speed inf", "x,y\n0,0\n1,0\n2,1\n", ["--speed", "inf"]),
    ("speed text", "x,y\n0,0\n1,0\n2,1\n", ["--speed", "fast"]),
    ("start two numbers", "x,y\n0,0\n1,0\n2,1\n", ["--speed", "1", "--path-start", "0,0"]),
    ("start nan", "x,y\n0,0\n1,0\n2,1\n", ["--speed", "1", "--path-start", "0,nan,0"]),
    ("start far", "x,y\n0,0\n1,0\n2,1\n", ["--speed", "1", "--path-start", "1e9,0,0"]),
    (
        "samples standing still",
        "t,x,y\n0,0,0\n1,1,0\n2,1,0.0000001\n3,1,0\n4,1,0.0000001\n5,1,0\n6,1,0\n",
        [],
    ),
]:
    f = write(f"path-{len(CASES)}.csv", text)
    case(
        f"path file: {label}",
        lambda f=f, extra=extra: cli_ok(
            ["evaluate", "--controller", "backstepping", "--path", f, *extra], 2
        ),
    )
good_path = write("good.csv", "x,y\n0,0\n1,0.2\n2,0\n3,0.5\n")
case(
    "path file: valid waypoints evaluate",
    lambda: cli_ok(
        ["evaluate", "--controller", "backstepping", "--path", good_path, "--speed", "0.5"], 0
    ),
)

# --- option combinations -------------------------------------------------------------------------
for label, argv in [
    (
        "control period below dt",
        ["evaluate", "--controller", "pid", "--dt", "0.01", "--control-period", "0.001"],
    ),
    ("control period 0", ["evaluate", "--controller", "pid", "--control-period", "0"]),
    ("control period nan", ["evaluate", "--controller", "pid", "--control-period", "nan"]),
    ("control period huge", ["evaluate", "--controller", "pid", "--control-period", "1e12"]),
    ("bounds empty", ["tune", "--controller", "pid", "--bounds", ""]),
    ("bounds repeated", ["tune", "--controller", "pid", "--bounds", "k1=1:2,k1=1:3"]),
    ("bounds negative", ["tune", "--controller", "pid", "--bounds", "k1=-1:2"]),
    ("bounds inf", ["tune", "--controller", "pid", "--bounds", "k1=1:inf"]),
    ("bounds equal", ["tune", "--controller", "pid", "--bounds", "k1=2:2"]),
    ("gains is a folder", ["evaluate", "--controller", "pid", "--gains", str(T)]),
    (
        "trajectory into the gains file",
        [
            "evaluate",
            "--controller",
            "pid",
            "--gains",
            write(
                "g.json",
                json.dumps({"controller": "pid", "gains": wmr_gym.PIDGains.paper().to_dict()}),
            ),
            "--save-trajectory",
            str(T / "g.json"),
        ],
    ),
    ("trajectory is a folder", ["evaluate", "--controller", "pid", "--save-trajectory", str(T)]),
    (
        "trajectory to /dev/null",
        ["evaluate", "--controller", "pid", "--save-trajectory", "/dev/null"],
    ),
    (
        "trajectory into /proc",
        ["evaluate", "--controller", "pid", "--save-trajectory", "/proc/version"],
    ),
    ("out under a file", ["tune", "--controller", "pid", "--out", good_path + "/x"]),
    ("executor dask empty", ["tune", "--controller", "pid", "--executor", "dask="]),
    ("executor ray port 0", ["tune", "--controller", "pid", "--executor", "ray=127.0.0.1:0"]),
    ("executor unknown", ["tune", "--controller", "pid", "--executor", "mpi"]),
    (
        "executor dask bad port",
        ["tune", "--controller", "pid", "--executor", "dask=tcp://127.0.0.1:99999"],
    ),
    ("rl evaluate not a zip", ["rl", "evaluate", good_path, "--scenario", "circle"]),
    ("bound neither", ["bound"]),
    ("robustness out is a file", ["robustness", "--out", good_path]),
    ("sweep spec missing", ["sweep", str(T / "none.toml")]),
    ("sweep speed without path", ["sweep", write("s1.toml", 'controller = "pid"\nspeed = 1.0\n')]),
    (
        "sweep path missing",
        ["sweep", write("s2.toml", 'controller = "pid"\npath = "nowhere.csv"\nspeed = 1.0\n')],
    ),
    (
        "sweep robot bad",
        ["sweep", write("s3.toml", 'controller = "pid"\nrobot = "robot-0.toml"\n')],
    ),
    (
        "sweep robot list with a bad one",
        ["sweep", write("s4.toml", 'controller = "pid"\nrobot = ["robot-0.toml", 3]\n')],
    ),
    ("sweep nested table", ["sweep", write("s5.toml", "controller = {a = {b = 1}}\n")]),
    ("sweep huge grid", ["sweep", write("s6.toml", f"seed = {list(range(2000))}\n")]),
]:
    expect = 0 if label == "trajectory to /dev/null" else 2
    if label == "trajectory to /dev/null":
        expect = 2  # a character device is refused, not written through
    case(f"options: {label}", lambda argv=argv, expect=expect: cli_ok(argv, expect))

# --- tampered records ----------------------------------------------------------------------------
summary = T / "run"
cli(["tune", "--controller", "pid", "--budget", "40", "--no-progress", "--out", str(summary)])
doc = json.loads((summary / "summary.json").read_text())
for label, change in [
    ("best gain NaN", lambda d: d["best"]["gains"].__setitem__("k1", float("nan"))),
    ("best gain string", lambda d: d["best"]["gains"].__setitem__("k1", "4")),
    ("best gains missing one", lambda d: d["best"]["gains"].pop("k2")),
    ("controller swapped", lambda d: d["settings"].__setitem__("controller", "backstepping")),
    ("best is a list", lambda d: d.__setitem__("best", [1, 2])),
]:
    d = json.loads(json.dumps(doc))
    change(d)
    text = json.dumps(d).replace("NaN", "NaN")
    f = write(f"summary-{len(CASES)}.json", text)
    case(
        f"gains from a summary: {label}",
        lambda f=f: cli_ok(["evaluate", "--controller", "pid", "--gains", f], 2),
    )
for label, text in [
    ("truncated", '{"controller": "pid", "gains": {"k1"'),
    ("1e400 gain", '{"controller": "pid", "gains": {"k1": 1e400}}'),
    ("deep", "[" * 5000 + "]" * 5000),
]:
    f = write(f"gains-{len(CASES)}.json", text)
    case(
        f"gains file: {label}",
        lambda f=f: cli_ok(["evaluate", "--controller", "pid", "--gains", f], 2),
    )
case(
    "resume with another path",
    lambda: cli_ok(
        [
            "tune",
            "--controller",
            "pid",
            "--budget",
            "40",
            "--out",
            str(summary),
            "--resume",
            "--path",
            good_path,
            "--speed",
            "0.5",
        ],
        2,
    ),
)
case(
    "resume with another robot",
    lambda: cli_ok(
        [
            "tune",
            "--controller",
            "pid",
            "--budget",
            "40",
            "--out",
            str(summary),
            "--resume",
            "--robot",
            write("r.toml", ROBOT),
        ],
        2,
    ),
)
case(
    "fresh run into a folder with a checkpoint",
    lambda: cli_ok(["tune", "--controller", "pid", "--budget", "40", "--out", str(summary)], 2),
)

# a policy whose data carries a pickle in an unknown key
model = ROOT / "results" / "rl" / "torque" / "model.zip"
if model.exists():
    import base64

    class Boom:
        def __reduce__(self):
            return (Path.touch, (T / "PWNED",))

    bad = T / "pol"
    bad.mkdir()
    (bad / "policy.json").write_bytes((model.parent / "policy.json").read_bytes())
    with zipfile.ZipFile(model) as zin, zipfile.ZipFile(bad / "model.zip", "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "data":
                d = json.loads(data)
                d["my_extra"] = {
                    ":type:": "x",
                    ":serialized:": base64.b64encode(pickle.dumps(Boom())).decode(),
                }
                d["gamma"] = {":serialized:": base64.b64encode(pickle.dumps(Boom())).decode()}
                data = json.dumps(d).encode()
            zout.writestr(item, data)

    def no_code():
        status, out, err = cli(["rl", "evaluate", str(bad / "model.zip"), "--scenario", "sinusoid"])
        return (
            "a pickle ran"
            if (T / "PWNED").exists()
            else (None if status in (0, 2) else f"status {status}")
        )

    case("policy: a pickle in unknown and known data keys", no_code)
    pj = json.loads((model.parent / "policy.json").read_text())
    for label, change in [
        ("normalisation var as string", lambda d: d["normalization"].__setitem__("var", "big")),
        ("eval_kwargs dt zero", lambda d: d["eval_kwargs"].__setitem__("dt", 0)),
        ("algo unknown", lambda d: d.__setitem__("algo", "dqn")),
        ("env gains on a torque model", lambda d: d.__setitem__("env", "gains")),
    ]:
        d = json.loads(json.dumps(pj))
        change(d)
        folder = T / f"pol-{len(CASES)}"
        folder.mkdir()
        (folder / "model.zip").write_bytes(model.read_bytes())
        (folder / "policy.json").write_text(json.dumps(d))
        case(
            f"policy.json: {label}",
            lambda folder=folder: cli_ok(["rl", "evaluate", str(folder / "model.zip")], 2),
        )

# --- the library ---------------------------------------------------------------------------------
P = wmr_gym.PathReference
for label, fn in [
    ("PathReference waypoints as a string", lambda: P.from_waypoints("0,0;1,1", 1.0)),
    (
        "PathReference waypoints 3-d",
        lambda: P.from_waypoints([(0, 0, 0), (1, 1, 1), (2, 2, 2)], 1.0),
    ),
    ("PathReference speed complex", lambda: P.from_waypoints([(0, 0), (1, 0), (2, 1)], 1j)),
    ("PathReference speed bool", lambda: P.from_waypoints([(0, 0), (1, 0), (2, 1)], True)),
    (
        "PathReference samples mismatched lengths",
        lambda: P.from_samples([0, 1, 2, 3, 4, 5], [0] * 6, [0] * 5),
    ),
    (
        "PathReference samples knot spacing 0",
        lambda: P.from_samples(np.arange(20.0), np.arange(20.0), np.zeros(20), knot_spacing=0),
    ),
    ("PathReference from_dict junk", lambda: P.from_dict({"breakpoints": [0, 1], "x": 3})),
    ("PathReference pieces decreasing", lambda: P([1.0, 0.0], [[0] * 6], [[0] * 6])),
    (
        "Controller gains of the other controller",
        lambda: wmr_gym.Controller("pid", wmr_gym.BacksteppingGains.paper()),
    ),
    ("Controller reference not a reference", lambda: wmr_gym.Controller("pid", reference="circle")),
    ("Controller torque limit negative", lambda: wmr_gym.Controller("pid", torque_limit=-1)),
    (
        "Controller torques of a string",
        lambda: wmr_gym.Controller("pid").torques(0, "1", 0, 0, 0, 0),
    ),
    (
        "Controller torques of inf",
        lambda: wmr_gym.Controller("pid").torques(0, math.inf, 0, 0, 0, 0),
    ),
    (
        "simulate control period not a multiple",
        lambda: wmr_gym.simulate("circle", "pid", control_period=0.0025),
    ),
    (
        "simulate control period negative",
        lambda: wmr_gym.simulate("circle", "pid", control_period=-0.01),
    ),
    (
        "rollout gains object array",
        lambda: wmr_gym.rollout("circle", "pid", np.array([[None] * 9])),
    ),
    ("rollout gains nested lists", lambda: wmr_gym.rollout("circle", "pid", [[[1] * 9]])),
    ("RobotParams.from_file of a folder", lambda: wmr_gym.RobotParams.from_file(T)),
    ("load_robot of None", lambda: wmr_gym.load_robot(None)),
    ("ScenarioSet plant string", lambda: wmr_gym.ScenarioSet("nominal", plant="paper")),
    (
        "Scenario with NaN duration",
        lambda: wmr_gym.Scenario("x", wmr_gym.LineReference(), (0, 0, 0), duration=math.nan),
    ),
    ("CircleReference radius inf", lambda: wmr_gym.CircleReference(radius=math.inf)),
    ("SinusoidReference period nan", lambda: wmr_gym.SinusoidReference(period=math.nan)),
    (
        "FigureEightReference amplitude string",
        lambda: wmr_gym.FigureEightReference(amplitude_x="3"),
    ),
    ("LineReference start 3 numbers", lambda: wmr_gym.LineReference(start=(0, 0, 0))),
    ("env robot dict of junk", lambda: wmr_gym.envs.WMREnv("torque", robot={"x": 1})),
    ("env reset seed float", lambda: wmr_gym.envs.WMREnv("torque").reset(seed=1.5)),
    ("env reset seed huge", lambda: wmr_gym.envs.WMREnv("torque").reset(seed=2**40)),
    (
        "tune.run with a path scenario and nan torque limit",
        lambda: __import__("tune").run(
            [wmr_gym.get_scenario("circle")], controller="pid", budget=20, torque_limit=math.nan
        ),
    ),
    (
        "tune.run with duplicate scenario names",
        lambda: __import__("tune").run(
            ["circle", wmr_gym.get_scenario("circle").with_options(duration=5.0)],
            controller="pid",
            budget=20,
        ),
    ),
    (
        "tune.run bounds of an unknown gain",
        lambda: __import__("tune").run(
            ["circle"], controller="pid", budget=20, bounds={"k9": (1, 2)}
        ),
    ),
    ("cost of a list", lambda: wmr_gym.cost_from_metrics([1, 2, 3])),
]:
    case(f"library: {label}", lambda fn=fn: lib_ok(fn))


def run() -> int:
    broken = 0
    for name, check in CASES:
        problem = check()
        if problem:
            broken += 1
            print(f"BROKEN  {name}: {problem}")
    print(f"{len(CASES)} inputs, {len(CASES) - broken} handled as promised, {broken} not")
    return 1 if broken else 0


if __name__ == "__main__":
    os.chdir(T)
    sys.exit(run())
