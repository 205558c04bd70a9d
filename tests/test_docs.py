"""The Python examples of the README and of docs/ do what they say they do, .ci/run runs the
README's test command, the README's benchmark headline is the committed one, and no file of the
repository points outside it.

Each ```python block is executed into a namespace as written; a checker per block then asserts the
page's claims about the names it defined (comments such as ``# eq. (12)`` and ``# == ...``, shapes,
and the numbers the prose quotes for the same runs).
"""

from __future__ import annotations

import json
import math
import re
import subprocess
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import wmr_gym
from wmr_gym.envs import WMRVectorEnv

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
PAGES = ["README.md", *sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))]
SNIPPETS = {
    (page, i): code
    for page in PAGES
    for i, code in enumerate(re.findall(r"```python\n(.*?)```", (ROOT / page).read_text(), re.S))
}

# The metric names the model page lists, read off its Metrics bullet.
_MODEL = (ROOT / "docs" / "model.md").read_text()
_METRICS_BULLET = re.search(r"^- Metrics \(SI units.*?(?=^- )", _MODEL, re.S | re.M).group(0)
DOCUMENTED_METRICS = set(re.findall(r"`([a-z_]+)`", _METRICS_BULLET)) - {"wmr_gym"}


def run_snippet(key: tuple[str, int]) -> dict:
    namespace: dict = {"__name__": f"doc_snippet_{key[1]}"}
    exec(compile(SNIPPETS[key], f"{key[0]} python block {key[1]}", "exec"), namespace)
    return namespace


def check_library_example(ns: dict, printed: str, made: list) -> None:
    # A, B = linearize(params, v=1.4, omega=0.0)  # eq. (12): the paper's printed numbers
    np.testing.assert_allclose(ns["A"], [[0.0, 0.0], [0.0, -23.3]], atol=0.05)
    np.testing.assert_allclose(ns["B"], [[103.0, 103.0], [7159.0, -7159.0]], rtol=1e-3)
    # design_pid(...)  # eq. (15)-(16), in the README's sign convention
    pid = ns["pid"]
    assert pid.kp1 == pytest.approx(2 / 103, rel=2e-3)
    assert pid.ki1 == pytest.approx(1.5625 / 103, rel=2e-3)
    assert pid.kp2 == pytest.approx(-(23.3 - 2) / 7159, rel=2e-3)
    assert pid.ki2 == pytest.approx(1.5625 / 7159, rel=2e-3)
    assert pid.kd1 == pid.kd2 == 0.0
    # traj: paper-origin is 20 s, simulated at dt = 1 ms with unbounded torque
    traj = ns["traj"]
    assert traj.scenario == "paper-origin" and traj.controller == "backstepping"
    assert traj.n_steps == 20_000 and traj.data.shape[0] == 20_001 and not traj.diverged
    # print(traj.metrics)  # == wmr_gym.compute_metrics(traj)
    assert printed.strip() == str(wmr_gym.compute_metrics(traj))
    # README "Results": backstepping's velocity errors settle in about 0.07 s, peak torque 1.39 N m
    assert traj.metrics["settling_time_velocity"] == pytest.approx(0.07, abs=0.01)
    assert traj.metrics["peak_torque"] == pytest.approx(1.39, abs=0.005)
    # gains: (P, 9) in field order, the paper's hand-tuned PID in the README's sign convention
    gains = ns["gains"]
    assert gains.shape == (8, 9)
    paper = [45.0, 20.0, 50.0, 0.7596, 1.165, 0.0, 2.613e-5, 1.603e-3, 0.0]
    np.testing.assert_allclose(gains, np.tile(paper, (8, 1)), rtol=1e-12)
    # batch = rollout(...)  # {metric: (8,)}
    batch = ns["batch"]
    assert set(batch) == DOCUMENTED_METRICS
    assert all(np.shape(v) == (8,) for v in batch.values())
    for values in batch.values():  # eight copies of the same gains: eight equal runs
        assert np.all(values == values[0])
    assert np.all(batch["peak_torque"] <= 0.3)
    # README "Results": the paper's hand-tuned PID never settles (20 s horizon)
    np.testing.assert_array_equal(batch["settling_time_tracking"], 20.0)


def check_environment_example(ns: dict, printed: str, made: list) -> None:
    torque, gains_env, randomised = made
    # scenario_set="realistic": each reset draws a training variant with the env's seed
    randomised.reset(seed=1)
    variant = randomised.unwrapped.scenario
    assert variant.name.startswith("realistic-train-") and variant.realism.active
    assert torque.spec.id == "wmr_gym/WMRTorque-v0"
    assert torque.unwrapped.scenario.name == "circle"
    assert torque.action_space.shape == (2,) and torque.observation_space.shape == (8,)
    # torque_limit=1.0: action (1, 1) holds 1 N m on each wheel for 10 ms; from rest the robot
    # then drives straight at v_dot = 2 tau / (m r)
    torque.reset(seed=0)
    torque.step(np.ones(2, np.float32))
    assert torque.unwrapped.state[3] == pytest.approx(2 * 1.0 / (0.5 * 0.0194) * 0.01, rel=1e-9)
    env = ns["env"]
    assert env is gains_env and env.spec.id == "wmr_gym/WMRGains-v0"
    assert env.unwrapped.scenario.name == "paper-offset"
    assert env.action_space.shape == (9,) and env.observation_space.shape == (10,)
    # reset(options={"initial_posture": (1.0, -1.0, 0.3)}): the robot starts there, at rest
    np.testing.assert_array_equal(env.unwrapped.state, [1.0, -1.0, 0.3, 0.0, 0.0])
    obs = ns["obs"]
    assert obs.dtype == np.float32 and obs.shape == (10,)
    # e1, e2, sin e3, cos e3, v, omega, v_r, omega_r, z1, z2 against the 45 deg line from the
    # origin at 1.4 m/s, computed here, with the gains in force at reset (the box centre)
    x, y, th = 1.0, -1.0, 0.3
    e1 = math.cos(th) * (0.0 - x) + math.sin(th) * (0.0 - y)
    e2 = -math.sin(th) * (0.0 - x) + math.cos(th) * (0.0 - y)
    e3 = math.pi / 4 - th
    k1, k2, k3 = np.sqrt(np.prod(wmr_gym.PIDGains.bounds()[:3], axis=1))
    z1 = 1.4 * math.cos(e3) + k1 * e1
    z2 = k2 * 1.4 * e2 + k3 * 1.4 * math.sin(e3)
    expected = [e1, e2, math.sin(e3), math.cos(e3), 0.0, 0.0, 1.4, 0.0, z1, z2]
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-6)
    assert list(ns["info"]["gains"]) == list(wmr_gym.PIDGains.names())
    vec = ns["vec"]
    assert isinstance(vec, WMRVectorEnv) and vec.num_envs == 256
    assert vec.observation_space.shape == (256, 10) and vec.action_space.shape == (256, 5)
    for e in (*made, vec):
        e.close()


def check_policy_example(ns: dict, printed: str, made: list) -> None:
    # run.metrics == simulate("circle", "backstepping", "paper", torque_limit=0.3).metrics
    expected = wmr_gym.simulate("circle", "backstepping", "paper", torque_limit=0.3).metrics
    for name, value in expected.items():
        assert ns["run"].metrics[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
    assert float(printed) == pytest.approx(expected["itae_position"], rel=1e-12)


def check_python_tuning_example(ns: dict, printed: str, made: list) -> None:
    # print(result.best_gains, result.state.best_cost)  # below the paper's gains' cost
    result = ns["result"]
    assert result.status == "complete" and result.state.evaluations == 200
    assert result.state.best_cost < float(result.hand_tuned.cost[0])
    fresh = wmr_gym.simulate("paper-origin", "backstepping", result.best, torque_limit=0.3)
    assert float(wmr_gym.cost_from_metrics(fresh.metrics)) == pytest.approx(
        result.state.best_cost, rel=1e-12
    )
    assert printed.split()[-1] == repr(result.state.best_cost)


def check_evaluation_example(ns: dict, printed: str, made: list) -> None:
    # simulate("circle", ..., torque_limit=0.3): the metrics a batched rollout gives for it
    batch = wmr_gym.rollout("circle", "backstepping", ns["gains"].to_array(), torque_limit=0.3)
    assert ns["traj"].metrics["itae_position"] == float(batch["itae_position"][0])
    assert ns["traj"].metrics["peak_torque"] <= 0.3
    itae, cost = map(float, printed.split())
    assert itae == ns["traj"].metrics["itae_position"]
    assert cost == pytest.approx(float(wmr_gym.cost_from_metrics(ns["traj"].metrics)))


def check_sb3_example(ns: dict, printed: str, made: list) -> None:
    # PPO on WMRVecEnv, scored by run_policy on a scenario it never saw
    assert ns["model"].num_timesteps >= 4096
    assert set(ns["run"].metrics) == DOCUMENTED_METRICS
    assert float(printed) == ns["run"].metrics["final_position_error"]
    assert math.isfinite(float(printed))


def check_control_loop_example(ns: dict, printed: str, made: list) -> None:
    # the loop tracks: the 0.7 m start error is down to a few cm, as the kernel's own 10 ms loop
    state, scenario = ns["state"], ns["scenario"]
    x_r, y_r = scenario.reference(20.0)[:2]
    error = math.hypot(state[0] - x_r, state[1] - y_r)
    assert printed == f"position error after 20 s: {error:.4f} m\n"
    kernel_loop = wmr_gym.simulate(scenario, "backstepping", torque_limit=0.3, control_period=0.01)
    assert error < 0.15
    assert error == pytest.approx(kernel_loop.metrics["final_position_error"], abs=0.03)


def check_own_path_tuning_example(ns: dict, printed: str, made: list) -> None:
    # tune.run on a Scenario of one's own writes the CLI's outputs and records it as data
    from wmr_gym.scenario_records import scenario_from_dict

    result, scenario = ns["result"], ns["scenario"]
    hand, tuned = map(float, printed.split())
    assert result.status == "complete" and tuned < hand
    summary = json.loads(Path("mine", "summary.json").read_text())
    assert summary["best"]["metrics"]["cost"] == tuned
    assert scenario_from_dict(summary["settings"]["scenarios"][0]) == scenario
    fresh = wmr_gym.simulate(scenario, "backstepping", result.best, torque_limit=1.0)
    assert float(wmr_gym.cost_from_metrics(fresh.metrics)) == pytest.approx(tuned, rel=1e-12)


def check_identification_example(ns: dict, printed: str, made: list) -> None:
    # the robot the example chose is recovered, from the log of its excitation alone
    result = ns["result"]
    assert result.unidentifiable == ()
    assert result.params.mass == pytest.approx(0.6, rel=0.01)
    assert result.params.inertia == pytest.approx(5e-4, rel=0.01)
    assert result.params.com_offset == pytest.approx(0.03, rel=0.01)
    assert result.realism.viscous == pytest.approx(5e-5, rel=0.01)
    assert result.realism.coulomb == pytest.approx(2e-3, rel=0.01)
    assert 0 < result.stderr["inertia"] < 5e-6
    assert str(result.params) in printed


def check_mpc_example(ns: dict, printed: str, made: list) -> None:
    # NMPC on paper-origin: at most 1.5x the cached minimum-cost bound, and never below it (the
    # bound is a lower limit for every controller); every solve converged
    from tune.files import bound_cache

    cost, median_ms = map(float, printed.split())
    assert cost == float(wmr_gym.cost_from_metrics(ns["run"].metrics))
    bound = bound_cache.cached("paper-origin", 0.3, ROOT / "results" / "bounds")["minimum_cost"]
    assert bound <= cost <= 1.5 * bound
    stats = ns["mpc"].stats()
    assert stats.failures == 0 and stats.seconds.size == 1000
    assert median_ms == pytest.approx(1e3 * float(np.median(stats.seconds)))


CHECKS = {
    ("README.md", 0): check_python_tuning_example,
    ("README.md", 1): check_evaluation_example,
    ("README.md", 2): check_sb3_example,
    ("docs/library.md", 0): check_library_example,
    ("docs/envs.md", 0): check_environment_example,
    ("docs/own-robot.md", 0): check_control_loop_example,
    ("docs/own-robot.md", 1): check_own_path_tuning_example,
    ("docs/rl.md", 0): check_policy_example,
    ("docs/identification.md", 0): check_identification_example,
    ("docs/mpc.md", 0): check_mpc_example,
}
NEEDS_RL = {("README.md", 2)}
NEEDS_BOUNDS = {("docs/mpc.md", 0)}


def test_every_python_example_has_a_checker():
    assert set(SNIPPETS) == set(CHECKS)


@pytest.mark.parametrize("key", list(CHECKS), ids=[f"{p}:{i}" for p, i in CHECKS])
def test_python_example_does_what_its_page_says(key, capsys, monkeypatch, tmp_path):
    if key in NEEDS_RL:
        pytest.importorskip("stable_baselines3")
    if key in NEEDS_BOUNDS:
        pytest.importorskip("casadi")
    monkeypatch.chdir(tmp_path)  # an example that writes writes here
    made = []
    make = gym.make

    def recording_make(*args, **kwargs):
        env = make(*args, **kwargs)
        made.append(env)
        return env

    monkeypatch.setattr(gym, "make", recording_make)
    ns = run_snippet(key)
    CHECKS[key](ns, capsys.readouterr().out, made)


def test_ci_runs_the_readme_test_command_verbatim():
    bash_blocks = re.findall(r"```bash\n(.*?)```", README, re.S)
    test_command = next(b.strip() for b in bash_blocks if "pytest" in b)
    ci_lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_command in ci_lines


def test_the_benchmark_headline_in_the_readme_is_the_committed_one():
    """The README's headline table is results/benchmark.md's, as `python -m tune benchmark`
    wrote it: no number in it is typed in by hand."""
    committed = (ROOT / "results" / "benchmark.md").read_text()
    table = re.search(r"## Headline \(0\.3 N m per wheel\)\n\n(\|.*?\n)\n", committed, re.S)
    shown = re.search(
        r"<!-- headline: results/benchmark.md -->\n(.*?)<!-- /headline -->", README, re.S
    )
    assert table is not None and shown is not None
    assert shown.group(1) == table.group(1)


def test_no_file_of_the_repository_points_outside_it():
    """The repository stands alone: no tracked file names a path above its root."""
    tracked = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    outside = re.compile(r"\.\./shared|shared/(DESIGN|paper)|DESIGN\.md|paper\.txt")
    found = [
        name
        for name in tracked
        if (ROOT / name).is_file()
        and outside.search((ROOT / name).read_text(errors="replace"))
        and name != "tests/test_docs.py"
    ]
    assert not found, found


def test_every_local_link_of_the_documentation_resolves():
    for page in PAGES:
        text = (ROOT / page).read_text()
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
            if "://" not in target:
                assert (ROOT / page).parent.joinpath(target).exists(), (page, target)
