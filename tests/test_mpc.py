"""Nonlinear MPC (wmr_gym.mpc.NMPC): its plan on a straight line against the closed-form optimum
of its own problem, the hard torque limit, the warm start's iterations, the measured state it
rebuilds from the env's observation, and ``python -m tune mpc``'s refusals. (Its cost on
paper-origin against the bound: the example of docs/mpc.md, checked in tests/test_docs.py.)"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

import wmr_gym
from tune.commands import main

pytest.importorskip("casadi")

from wmr_gym.mpc import NMPC  # noqa: E402
from wmr_gym.policies import run_policy  # noqa: E402

LIMIT = 0.3  # N m per wheel


def _ahead(distance: float = 1.0, speed: float = 0.5) -> wmr_gym.Scenario:
    """The robot at rest at the origin facing +x, the reference along +x ``distance`` [m] ahead."""
    line = wmr_gym.LineReference(heading=0.0, speed=speed, start=(distance, 0.0))
    return wmr_gym.Scenario("ahead", line, (0.0, 0.0, 0.0), duration=2.0)


def test_on_a_straight_line_the_plan_is_the_closed_form_optimum_of_its_problem():
    # With equal wheel torques theta, omega and e2 stay 0, and eq. (9) is x' = v,
    # v' = (tau_R + tau_L) / (m r) = 2 c tau: held torques integrate exactly (RK4 is exact on
    # this polynomial motion), x_k = x_0 + v_0 k h + 2 c h^2 sum_{j<k} (k - j - 1/2) tau_j. With the
    # reference ahead (e1 > 0 at every node) the cost sum_k h t_k e1_k + w_e h sum_j 2 tau_j^2 is
    # a convex quadratic in tau, whose minimum is tau_j = g_j / (4 w_e h),
    # g_j = 2 c h^2 sum_{k > j} h t_k (k - j - 1/2) (position weight 1).
    sc = _ahead()
    limit = 10.0  # far above the optimum's torques: no bound is active
    h, n = 0.02, 5
    mpc = NMPC(sc, torque_limit=limit, period=h, horizon=n * h)
    states, torques, stats = mpc.solve(sc, 0.0, sc.initial_state())
    assert stats["success"]
    w = wmr_gym.CostWeights()
    c = sc.plant.v_gain
    k = np.arange(1, n + 1)
    tw = h * (h * k)
    g = np.array([2 * c * h * h * np.sum(tw[k > j] * (k[k > j] - j - 0.5)) for j in range(n)])
    expected = w.position * g / (4 * w.energy * h)
    assert np.max(np.abs(torques)) < 0.5 * limit
    np.testing.assert_allclose(torques[:, 0], expected, rtol=1e-4)
    np.testing.assert_allclose(torques[:, 1], expected, rtol=1e-4)
    assert np.all(sc.reference(h * k)[:, 0] - states[1:, 0] > 0)  # e1 > 0: the cost is smooth


def _plans(mpc: NMPC, scenario, **env) -> list[np.ndarray]:
    """Every solve's planned torques over one episode of ``mpc`` in the torque-mode env."""
    plans = []
    solve = mpc.solve

    def recording(*args, **kwargs):
        out = solve(*args, **kwargs)
        plans.append(out[1])
        return out

    mpc.solve = recording
    run_policy(mpc, scenario, "torque", **mpc.env_kwargs(), **env)
    return plans


def test_the_torque_limit_holds_at_every_sample_of_every_plan():
    sc = wmr_gym.get_scenario("paper-offset", duration=0.4)  # 18 m away: the limit is active
    mpc = NMPC(sc, torque_limit=LIMIT, period=0.02, horizon=0.4)
    plans = np.array(_plans(mpc, sc))
    assert plans.shape == (20, 20, 2)
    assert np.max(np.abs(plans)) <= LIMIT
    assert np.max(np.abs(plans[:, 0])) > 0.999 * LIMIT  # the limit is reached, not just obeyed


def test_the_warm_start_takes_fewer_iterations_than_a_cold_start():
    sc = wmr_gym.get_scenario("paper-origin", duration=1.0)
    runs = {}
    for warm in (True, False):
        mpc = NMPC(sc, period=0.02, horizon=1.0, warm_start=warm)
        run_policy(mpc, sc, "torque", **mpc.env_kwargs())
        runs[warm] = mpc.stats()
    assert runs[True].iterations.size == runs[False].iterations.size == 50
    assert runs[True].iterations[0] == runs[False].iterations[0]  # the first solve is cold
    warm, cold = runs[True].iterations[1:].mean(), runs[False].iterations[1:].mean()
    assert warm < 0.7 * cold, (warm, cold)  # measured: about 5 against 13


def test_the_measured_state_is_rebuilt_from_the_observation_and_the_order_is_checked():
    from wmr_gym.envs import WMRVectorEnv

    names = ["circle", "figure-eight"]
    env = WMRVectorEnv(2, "torque", names, torque_limit=LIMIT)
    obs, _ = env.reset(seed=[0, 0])
    rng = np.random.default_rng(3)
    for _ in range(7):
        obs, *_ = env.step(rng.uniform(-1, 1, (2, 2)))
    mpc = NMPC(names, torque_limit=LIMIT, period=0.01)
    for i, name in enumerate(names):
        rebuilt = mpc.measured_state(wmr_gym.get_scenario(name), float(env.times[i]), obs[i])
        np.testing.assert_allclose(rebuilt, env.states[i], rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="order of the scenarios"):
        mpc.measured_state(wmr_gym.get_scenario("circle"), float(env.times[1]), obs[1])
    env.close()


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--period", "0"], "--period"),
        (["--period", "-0.02"], "--period"),
        (["--period", "0.02", "--horizon", "0.01"], "shorter than --period"),
        (["--period", "0.02", "--horizon", "0.03"], "whole number of --period"),
        (["--period", "0.0105"], "whole number of steps"),
        (["--scenario", "nowhere"], "nowhere"),
    ],
)
def test_bad_options_exit_2_with_one_line(tmp_path, monkeypatch, capsys, argv, fragment):
    monkeypatch.chdir(tmp_path)
    assert main(["mpc", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1, captured.err
    assert fragment in captured.err
    assert list(tmp_path.iterdir()) == []


def test_without_casadi_one_line_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, "casadi", None)
    assert main(["mpc", "--scenario", "paper-origin"]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and 'pip install "wmr-gym[bounds]"' in captured.err


def test_the_plan_follows_the_reference_heading_through_its_wrap_at_pi():
    # a 0.5 m circle at 1 m/s: the reference heading 2 t wraps from +pi to -pi at t = pi / 2;
    # the measured heading rebuilt from it must stay on the plan's branch, or the solves there
    # stop at the iteration limit (on circle their iterates spun the robot round)
    ref = wmr_gym.CircleReference(radius=0.5, speed=1.0)
    start = tuple(float(v) for v in ref(np.array([0.0]))[0, :3])
    sc = wmr_gym.Scenario("tight-circle", ref, start, duration=2.0)
    mpc = NMPC(sc, torque_limit=LIMIT, period=0.02, horizon=0.4)
    run = run_policy(mpc, sc, "torque", record=True, **mpc.env_kwargs())
    assert mpc.stats().failures == 0
    t, theta = run.trajectory[:, 0], run.trajectory[:, run.columns.index("theta")]
    e3 = np.angle(np.exp(1j * (sc.reference(t)[:, 2] - theta)))
    after = t > 1.0  # the wrap at 1.57 s and after
    # on a circle the tracked point, a ahead of the axle, is on the reference with the body
    # turned in by atan(a / R) (0.06 rad here), as the kinematics (eq. 5) require
    offset = math.atan(sc.plant.com_offset / 0.5)
    assert np.max(np.abs(e3[after] - offset)) < 0.005


def test_the_command_prints_the_run_its_ratio_to_the_bound_and_its_solves(monkeypatch, capsys):
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    monkeypatch.chdir(root)  # the committed bound cache, read only
    argv = ["mpc", "--scenario", "paper-origin", "--period", "0.1", "--horizon", "0.2", "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["cost"] == pytest.approx(float(wmr_gym.cost_from_metrics(doc["metrics"])))
    assert doc["cost_ratio"] == pytest.approx(doc["cost"] / doc["bound"])
    assert doc["cost"] >= doc["bound"]  # the bound is below every controller
    assert doc["solves"]["solves"] == 200  # 20 s at 0.1 s
    assert doc["solves"]["median_ms"] <= doc["solves"]["p99_ms"] <= doc["solves"]["max_ms"]
