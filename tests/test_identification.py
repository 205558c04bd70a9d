"""System identification (wmr_gym.identification, wmr_gym.excitation, python -m tune identify and
excite): recovery of parameters the test chose, from logs of an independent integrator of eq. (9)
with the friction of docs/model.md written out here; the unexcited parameters reported, bad logs
refused."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wmr_gym import Realism, Robot, RobotParams, load_robot
from wmr_gym.excitation import excitation
from wmr_gym.identification import identify
from wmr_gym.robot_file import robot_toml
from wmr_gym.robot_log import RobotLog

TRUTH = RobotParams(mass=0.8, inertia=9e-4, wheel_radius=0.025, track_width=0.3, com_offset=0.04)
GUESS = RobotParams(
    mass=1.04, inertia=6.3e-4, wheel_radius=0.025, track_width=0.3, com_offset=0.028
)
FRICTION = {"none": (0.0, 0.0), "viscous": (6e-5, 0.0), "coulomb": (5e-5, 3e-3)}
NOISE = (0.004, 0.004, 0.01, 0.02, 0.04)  # the realistic set's base level: x, y, theta, v, omega
SMOOTHING = 0.1  # rad/s


def simulate_log(params, friction, torques, dt=1e-3):
    """States (n + 1, 5) of eq. (9) with wheel friction b omega_w + c tanh(omega_w / omega_s),
    RK4 under each row's held torques: numpy, independent of wmr_gym's kernel."""
    m, inertia, r, L, a = (
        params.mass,
        params.inertia,
        params.wheel_radius,
        params.track_width,
        params.com_offset,
    )
    j = inertia + m * a * a
    b, c = friction

    def rates(s, tr, tl):
        x, y, th, v, w = s
        wr, wl = (v + 0.5 * L * w) / r, (v - 0.5 * L * w) / r
        fr = b * wr + c * math.tanh(wr / SMOOTHING)
        fl = b * wl + c * math.tanh(wl / SMOOTHING)
        er, el = tr - fr, tl - fl
        return np.array(
            [
                v * math.cos(th) - a * w * math.sin(th),
                v * math.sin(th) + a * w * math.cos(th),
                w,
                a * w * w + (er + el) / (m * r),
                -(m * a / j) * v * w + L * (er - el) / (2 * r * j),
            ]
        )

    s = np.zeros(5)
    out = [s]
    for tr, tl in torques:
        k1 = rates(s, tr, tl)
        k2 = rates(s + 0.5 * dt * k1, tr, tl)
        k3 = rates(s + 0.5 * dt * k2, tr, tl)
        k4 = rates(s + dt * k3, tr, tl)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(s)
    return np.array(out)


@pytest.fixture(scope="module")
def sequence():
    """30 s at 1 kHz designed on a guess 30 % off the truth."""
    return excitation(Robot(params=GUESS), 30.0, seed=0, torque_limit=0.3)


_logs: dict = {}


def make_log(sequence, friction="coulomb", noise=False, turning=True, seed=1):
    key = (friction, noise, turning, seed)
    if key not in _logs:
        tau = (
            sequence.torques
            if turning
            else np.repeat(sequence.torques.mean(1, keepdims=True), 2, 1)
        )
        states = simulate_log(TRUTH, FRICTION[friction], tau)[:-1]
        if noise:
            rng = np.random.default_rng(seed)
            states = states + rng.standard_normal(states.shape) * np.array(NOISE)
        _logs[key] = {
            "t": sequence.t,
            "tau_r": tau[:, 0],
            "tau_l": tau[:, 1],
            "x": states[:, 0],
            "y": states[:, 1],
            "theta": states[:, 2],
            "v": states[:, 3],
            "omega": states[:, 4],
        }
    return dict(_logs[key])


def truth_values(friction):
    b, c = FRICTION[friction]
    return {
        "mass": TRUTH.mass,
        "inertia": TRUTH.inertia,
        "com_offset": TRUTH.com_offset,
        "viscous": b,
        "coulomb": c,
    }


def run_identify(log, friction="coulomb", **kw):
    return identify(
        log,
        wheel_radius=TRUTH.wheel_radius,
        track_width=TRUTH.track_width,
        friction=friction,
        smoothing=SMOOTHING,
        **kw,
    )


@pytest.mark.parametrize("friction", ["none", "viscous", "coulomb"])
def test_noise_free_recovery_within_one_percent(sequence, friction):
    result = run_identify(make_log(sequence, friction), friction)
    truth = truth_values(friction)
    assert result.unidentifiable == ()
    for name, value in result.estimates.items():
        if truth[name] == 0:
            assert value == 0.0  # not in the model fitted
        else:
            assert abs(value / truth[name] - 1) < 0.01, (name, value, truth[name])
    assert result.fit["v"] > 99 and result.fit["omega"] > 99


@pytest.mark.parametrize("seed", [1, 2])
def test_noisy_recovery_within_three_percent_and_three_standard_errors(sequence, seed):
    result = run_identify(make_log(sequence, "coulomb", noise=True, seed=seed))
    truth = truth_values("coulomb")
    assert result.unidentifiable == ()
    for name, value in result.estimates.items():
        assert abs(value / truth[name] - 1) < 0.03, (name, value, truth[name])
        assert abs(value - truth[name]) < 3 * result.stderr[name], (name, value, result.stderr)
    assert result.fit["v"] >= 95 and result.fit["omega"] >= 95, result.fit
    # the noise estimate is the noise the test added, on every channel, and the identified
    # robot's sensors have it
    for j, name in enumerate(("x", "y", "theta", "v", "omega")):
        assert result.noise[name] == pytest.approx(NOISE[j], rel=0.1), name
        assert result.realism.sensor_noise[j] == result.noise[name]


def test_the_equation_error_alone_is_biased_on_friction(sequence):
    # why the output error is the estimate: on a noise-free log the first step's filtered
    # derivatives miss the friction by more than the output error misses anything
    result = run_identify(make_log(sequence, "coulomb"))
    truth = truth_values("coulomb")
    first = max(abs(result.equation_error[p] / truth[p] - 1) for p in ("viscous", "coulomb"))
    final = max(abs(result.estimates[p] / truth[p] - 1) for p in truth)
    assert first > 0.01 and final < 0.1 * first, (first, final)


def test_a_wrapped_heading_reads_as_the_unwrapped_one(sequence):
    log = make_log(sequence, "none")
    wrapped = dict(log, theta=np.angle(np.exp(1j * log["theta"])))
    assert np.max(np.abs(log["theta"])) > math.pi  # the log turns more than half a turn
    a, b = run_identify(log, "none"), run_identify(wrapped, "none")
    assert b.fit["theta"] == pytest.approx(a.fit["theta"], rel=1e-9)
    assert b.estimates == a.estimates


def test_wheel_speeds_give_the_same_estimate(sequence):
    log = make_log(sequence, "viscous")
    r, L = TRUTH.wheel_radius, TRUTH.track_width
    v, w = log.pop("v"), log.pop("omega")
    log["wheel_r"], log["wheel_l"] = (v + 0.5 * L * w) / r, (v - 0.5 * L * w) / r
    by_wheels = run_identify(log, "viscous")
    direct = run_identify(make_log(sequence, "viscous"), "viscous")
    for name in ("mass", "inertia", "com_offset", "viscous"):
        assert by_wheels.estimates[name] == pytest.approx(direct.estimates[name], rel=1e-6)


@pytest.mark.parametrize("noise", [False, True])
def test_a_log_that_never_turns_does_not_tell_the_inertia(sequence, noise):
    log = make_log(sequence, "coulomb", noise=noise, turning=False)
    result = run_identify(log)
    assert "inertia" in result.unidentifiable and "com_offset" in result.unidentifiable
    assert result.estimates["inertia"] is None and result.stderr["inertia"] is None
    assert result.params is None
    assert abs(result.estimates["mass"] / TRUTH.mass - 1) < 0.03
    with pytest.raises(ValueError, match="does not identify inertia"):
        result.robot()
    guessed = run_identify(log, guess=GUESS)
    assert set(guessed.from_guess) >= {"inertia", "com_offset"}
    assert guessed.params.inertia == GUESS.inertia
    assert guessed.params.com_offset == GUESS.com_offset


def test_the_excitation_respects_the_limit_and_stays_bounded(sequence):
    assert np.max(np.abs(sequence.torques)) <= 0.3
    assert sequence.peak_torque == pytest.approx(np.max(np.abs(sequence.torques)))
    # both wheels together and apart: the sum and the difference both vary, uncorrelated
    u1 = sequence.torques.sum(1)
    u2 = sequence.torques[:, 0] - sequence.torques[:, 1]
    assert np.std(u1) > 0 and np.std(u2) > 0
    assert abs(np.corrcoef(u1, u2)[0, 1]) < 0.2
    e = sequence.expected
    assert all(math.isfinite(x) for x in e.values())
    assert e["max_distance"] < 10.0 and e["max_speed"] < 5.0
    again = excitation(Robot(params=GUESS), 30.0, seed=0, torque_limit=0.3)
    assert np.array_equal(again.torques, sequence.torques)
    other = excitation(Robot(params=GUESS), 30.0, seed=1, torque_limit=0.3)
    assert not np.array_equal(other.torques, sequence.torques)
    small = excitation(Robot(params=GUESS), 10.0, amplitude=0.02, torque_limit=0.3)
    assert small.peak_torque == pytest.approx(0.02, rel=1e-9)


def test_excitation_refuses_bad_options():
    with pytest.raises(ValueError, match="amplitude must be at most the torque limit 0.3"):
        excitation(GUESS, 30.0, amplitude=0.5)
    with pytest.raises(ValueError, match="duration must be 5 to 3600 s"):
        excitation(GUESS, 1.0)


def good_log():
    rng = np.random.default_rng(0)
    n = 200
    return {
        "t": np.arange(n) * 1e-3,
        "tau_r": rng.normal(size=n) * 0.01,
        "tau_l": rng.normal(size=n) * 0.01,
        "v": np.zeros(n),
        "omega": np.zeros(n),
    }


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("tau_l"), "missing column tau_l"),
        (lambda d: d.pop("omega"), "missing column v,omega or wheel_r,wheel_l"),
        (lambda d: d["v"].__setitem__(7, np.nan), "sample 7, v is nan"),
        (lambda d: d["t"].__setitem__(5, d["t"][4]), "sample 5, t = 0.004 s does not increase"),
        (
            lambda d: d.update({k: v[:50] for k, v in d.items()}),
            "has 50 samples; identification needs at least 100",
        ),
        (
            lambda d: d.update(tau_r=np.full(200, 0.1), tau_l=np.full(200, 0.1)),
            "the torques never change",
        ),
        (lambda d: d["v"].__setitem__(slice(100, None), 1000.0), "sample 100, v jumps by 1000 m/s"),
        (lambda d: d["t"].__setitem__(slice(100, None), d["t"][100:] + 5e-4), "the sample period"),
        (lambda d: d.update(x=np.zeros(200)), "the posture columns come together"),
    ],
)
def test_bad_logs_are_refused_naming_the_fault(change, message):
    log = good_log()
    change(log)
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        RobotLog.from_columns(log, wheel_radius=0.02, track_width=0.25)


def test_a_log_that_excites_nothing_is_refused():
    log = good_log()
    log["v"] = np.random.default_rng(1).normal(size=200) * 0.01  # noise about rest
    with pytest.raises(ValueError, match="excites nothing"):
        identify(log, wheel_radius=0.02, track_width=0.25)


def test_identify_refuses_bad_options(sequence):
    log = make_log(sequence, "none")
    with pytest.raises(ValueError, match="unknown friction 'dry'"):
        identify(log, wheel_radius=0.025, track_width=0.3, friction="dry")
    with pytest.raises(ValueError, match=r"holdout must be a fraction in \(0, 0.5\]"):
        identify(log, wheel_radius=0.025, track_width=0.3, holdout=0.9)


def write_log_csv(path, log):
    names = list(log)
    rows = np.column_stack([log[n] for n in names])
    np.savetxt(path, rows, delimiter=",", header=",".join(names), comments="", fmt="%.17g")


def identify_cli(log_file, *options: str) -> int:
    """``python -m tune identify`` on a log of the test robot (r = 0.025 m, L = 0.3 m)."""
    from tune.commands import main

    return main(
        ["identify", str(log_file), "--wheel-radius", "0.025", "--track-width", "0.3", *options]
    )


def test_the_command_line_round_trip_into_tune(sequence, tmp_path, capsys):
    from tune.commands import main

    log_file = tmp_path / "log.csv"
    write_log_csv(log_file, make_log(sequence, "coulomb", noise=True))
    robot_file = tmp_path / "identified.toml"
    rc = identify_cli(log_file, "--robot-out", str(robot_file), "--json")
    assert rc == 0
    record = json.loads(capsys.readouterr().out)
    assert set(record) >= {"params", "friction", "stderr", "unidentifiable", "fit"}
    assert record["params"]["mass"] == pytest.approx(TRUTH.mass, rel=0.03)
    robot = load_robot(robot_file)
    assert robot.params.mass == record["params"]["mass"]
    assert robot.realism.coulomb == record["friction"]["coulomb"]
    assert robot.realism.viscous == record["friction"]["viscous"]
    out = tmp_path / "tuned"
    rc = main(
        [
            "tune",
            "--controller",
            "pid",
            "--robot",
            str(robot_file),
            "--budget",
            "20",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["robot"]["mass"] == record["params"]["mass"]


def nan_cell(line, index):
    cells = line.split(",")
    cells[index] = "nan"
    return ",".join(cells)


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (lambda lines: lines[:50], "has 49 rows; identification needs at least 100"),
        (
            lambda lines: (
                [lines[0], nan_cell(lines[1], lines[0].split(",").index("v"))] + lines[2:]
            ),
            "line 2, column v is nan, not a finite number",
        ),
        (lambda lines: [lines[0].replace("omega", "yaw")] + lines[1:], "unknown column yaw"),
        (
            lambda lines: [lines[0]] + [lines[1]] * 2 + lines[3:],
            "line 3, t = 0.0 s does not increase",
        ),
    ],
)
def test_the_command_line_refuses_a_bad_log_file(sequence, tmp_path, capsys, edit, fragment):

    log_file = tmp_path / "log.csv"
    write_log_csv(log_file, make_log(sequence, "none"))
    lines = log_file.read_text().splitlines()
    log_file.write_text("\n".join(edit(lines)) + "\n")
    out = tmp_path / "robot.toml"
    rc = identify_cli(log_file, "--robot-out", str(out))
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err, err
    assert not out.exists()


def test_excite_writes_a_sequence_within_the_limit(tmp_path, capsys):
    from tune.commands import main

    guess = tmp_path / "guess.toml"
    guess.write_text(robot_toml(Robot(params=GUESS, torque_limit=0.2, torque_limit_given=True)))
    out = tmp_path / "torques.csv"
    assert main(["excite", "--robot", str(guess), "--duration", "10", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "torque limit 0.2 N m" in printed and "from the start" in printed
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "t,tau_r,tau_l"
    assert data.shape == (10000, 3) and np.max(np.abs(data[:, 1:])) <= 0.2
    assert (
        main(
            ["excite", "--duration", "10", "--amplitude", "0.5", "--out", str(tmp_path / "no.csv")]
        )
        == 2
    )
    assert "amplitude must be at most the torque limit 0.3" in capsys.readouterr().err
    assert not (tmp_path / "no.csv").exists()


def test_robot_file_round_trip():
    robot = Robot(params=TRUTH, realism=Realism(viscous=5e-5, coulomb=3e-3, smoothing=0.5))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "r.toml"
        path.write_text(robot_toml(robot, "a comment"))
        back = load_robot(path)
    assert back.params == robot.params and back.realism == robot.realism


def test_the_study_runs_and_writes_its_report(tmp_path, capsys):
    import wmr_gym
    from tune.commands import main
    from tune.studies import identification as study

    out = tmp_path / "results"
    assert main(["identification", "--budget", "20", "--out", str(out), "--no-progress"]) == 0
    doc = json.loads((out / "identification.json").read_text())
    for row in doc["parameters"]:  # the target with the realistic set's noise
        assert abs(row["error_percent"]) < 3 and abs(row["error_stderrs"]) < 3, row
    assert doc["identification"]["fit"]["v"] >= 95 and doc["identification"]["fit"]["omega"] >= 95
    # the paper's gains' costs, against a rollout of the same deployment computed here
    identified = RobotParams(
        **doc["identification"]["params"],
        wheel_radius=study.TRUTH.wheel_radius,
        track_width=study.TRUTH.track_width,
    )
    realism = Realism(**study.FRICTION, sensor_noise=study.NOISE, seed=study.SCORING_SEED)
    for scenario in study.tasks(identified, realism, study.TRUTH):
        gains = wmr_gym.PIDGains.paper()
        run = wmr_gym.simulate(scenario, "pid", gains, torque_limit=0.3)
        expected = float(wmr_gym.cost_from_metrics(run.metrics))
        assert doc["costs"]["pid"]["paper's gains"][scenario.name] == pytest.approx(
            expected, rel=1e-9
        )
    report = (out / "identification.md").read_text()
    assert "python -m tune identification --budget 20" in report
    assert (out / "figures" / "identification.png").stat().st_size > 0
    assert main(["identification", "--budget", "5", "--out", str(tmp_path / "no")]) == 2
    assert not (tmp_path / "no").exists()


def test_the_readme_table_is_the_committed_study():
    """The README's identification table quotes results/identification.json, to the digits
    shown."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    doc = json.loads((root / "results" / "identification.json").read_text())
    readme = (root / "README.md").read_text()
    for controller in ("backstepping", "pid"):
        means = doc["mean_costs"][controller]
        row = next(line for line in readme.splitlines() if line.startswith(f"| {controller} |"))
        cells = [c.strip() for c in row.split("|")[2:7]]
        sets = (
            "paper's gains",
            "tuned on the identified robot",
            "tuned on the true robot",
            "tuned on the identified robot without its noise",
        )
        assert cells == [f"{means[k]:.3g}" for k in sets] + [
            f"{doc['ratio_identified_to_truth'][controller]:.3f}x"
        ], row
