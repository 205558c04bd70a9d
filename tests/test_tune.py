"""The gain search: objective, optimisers, determinism, checkpoint/resume, SIGINT, outputs, errors."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import wmr_gym
from tune.commands import build_parser, main
from tune.commands.tune import config_from_args
from tune.search.checkpoint import CHECKPOINT, load_checkpoint
from tune.search.loop import run_search
from tune.search.objective import Objective
from tune.search.optimizers import CMAES, OPTIMIZERS, make_optimizer
from tune.search.pareto import non_dominated
from tune.search.settings import SearchConfig
from tune.studies import reproduce

SCENARIOS = ("paper-origin", "paper-offset")


def config(controller="backstepping", optimizer="cmaes", budget=60, popsize=10, seed=0, **kw):
    cls = wmr_gym.controllers.gains_class(controller)
    return SearchConfig(
        controller=controller,
        optimizer=optimizer,
        scenarios=kw.pop("scenarios", ("paper-origin",)),
        torque_limit=kw.pop("torque_limit", 0.3),
        budget=budget,
        popsize=popsize,
        seed=seed,
        start=cls.paper().to_dict(),
        **kw,
    )


def history_without_time(history):
    return [{k: v for k, v in h.items() if k != "wall_time_s"} for h in history]


def two_objectives(x, cost):
    """(P, 2) objectives for NSGA-II: the cost and a second, conflicting one."""
    return np.stack([cost, np.sum((x - 0.5) ** 2, axis=1)], axis=1)


def read_history(path):
    with open(path) as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(f)]


def run_cli(*args, cwd=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "tune", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
    )


# --- objective -----------------------------------------------------------------------------------


def test_objective_equals_direct_rollout_and_shared_cost():
    obj = Objective("backstepping", SCENARIOS, torque_limit=0.3)
    x = np.random.default_rng(1).uniform(-1, 1, (4, 5))
    ev = obj.evaluate(x)
    gains = wmr_gym.BacksteppingGains.denormalize(x)
    np.testing.assert_array_equal(ev.gains, gains)
    per_scenario = [
        wmr_gym.cost_from_metrics(wmr_gym.rollout(s, "backstepping", gains, torque_limit=0.3))
        for s in SCENARIOS
    ]
    np.testing.assert_allclose(ev.cost, np.mean(per_scenario, axis=0), rtol=1e-12)
    np.testing.assert_allclose(obj(x), ev.cost, rtol=0)


def test_nsga2_objectives_split_the_cost_into_tracking_and_energy():
    obj = Objective("pid", SCENARIOS, torque_limit=0.3)
    ev = obj.evaluate(np.random.default_rng(2).uniform(-1, 1, (6, 9)))
    ok = ~np.any(ev.metrics["diverged"], axis=1) & np.all(ev.scenario_cost < 5000, axis=1)
    np.testing.assert_allclose(ev.objectives[ok].sum(axis=1), ev.cost[ok], rtol=1e-12)


def test_frozen_gains_keep_their_start_values_exactly():
    obj = Objective("pid", ("paper-origin",), freeze=("k1", "k2", "k3", "kd1", "kd2"))
    assert obj.free_names == ("kp1", "ki1", "kp2", "ki2")
    g = obj.gains(np.random.default_rng(3).uniform(-1, 1, (5, 4)))
    paper = wmr_gym.PIDGains.paper().to_array()
    frozen = [0, 1, 2, 5, 8]
    np.testing.assert_array_equal(g[:, frozen], np.tile(paper[frozen], (5, 1)))
    assert np.all(g[:, 5] == 0.0)  # kd1 = 0 stays 0, below its log-coordinate box
    assert len(np.unique(g[:, 3])) == 5


def test_start_point_is_the_normalised_start_clipped_into_the_box():
    obj = Objective("pid", ("paper-origin",))
    x0 = obj.x0
    assert np.all((x0 >= -1) & (x0 <= 1))
    assert x0[5] == -1.0 and x0[8] == -1.0  # kd1 = kd2 = 0 start at the low bound
    paper = wmr_gym.PIDGains.paper().to_array()
    np.testing.assert_allclose(
        obj.gains(x0)[0, [0, 1, 2, 3, 4, 6, 7]], paper[[0, 1, 2, 3, 4, 6, 7]]
    )


# --- optimisers and the search loop --------------------------------------------------------------


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_every_optimizer_stays_in_the_box_and_within_budget(name):
    opt = make_optimizer(name, np.zeros(5), 10, 0)
    for _ in range(3):
        x = opt.ask()
        assert x.shape[1] == 5 and len(x) <= 10
        assert np.all((x >= -1) & (x <= 1))
        cost = np.sum(x**2, axis=1)
        opt.tell(x, cost, two_objectives(x, cost))
    result = run_search(config(optimizer=name, budget=65), None, progress=False)
    assert result.status == "complete"
    assert result.state.generation == 6 and len(result.state.history) == 6
    assert result.state.evaluations <= 65
    assert np.isfinite(result.state.best_cost)
    assert result.summary["best"]["metrics"]["cost"] == result.state.best_cost
    best_row = result.config.objective().gains(result.state.best_x)[0]  # the optimiser's best x
    np.testing.assert_array_equal(best_row, result.state.best.gains[0])
    assert result.best_gains == result.summary["best"]["gains"]


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_result_is_the_best_candidate_told_and_counts_every_evaluation(name):
    opt = make_optimizer(name, np.zeros(3), 10, 0)
    assert opt.result.best_x is None and opt.result.best_cost == math.inf
    assert opt.result.evaluations == 0
    told = 0.5 * opt.ask()  # not what was asked
    cost = np.arange(len(told), 0, -1.0)  # the last candidate is the best, at cost 1
    opt.tell(told, cost, two_objectives(told, cost))
    np.testing.assert_array_equal(opt.result.best_x, told[-1])
    assert opt.result.best_cost == 1.0 and opt.result.evaluations == len(told)
    worse = opt.ask()
    opt.tell(worse, np.full(len(worse), 2.0), two_objectives(worse, np.full(len(worse), 2.0)))
    np.testing.assert_array_equal(opt.result.best_x, told[-1])
    assert opt.result.best_cost == 1.0 and opt.result.evaluations == len(told) + len(worse)


def test_cmaes_learns_from_the_candidates_told_not_those_asked():
    opt = make_optimizer("cmaes", np.zeros(4), 10, 0)
    asked = opt.ask()
    told = np.full_like(asked, 0.25)
    opt.tell(told, np.arange(10.0))
    np.testing.assert_allclose(opt.es.mean, told[0], rtol=0, atol=1e-15)
    assert not np.allclose(np.mean(asked, axis=0), 0.25, atol=1e-3)


@pytest.mark.parametrize("name", ["ga", "nsga2"])
def test_pymoo_keeps_the_candidates_told_as_its_population(name):
    opt = make_optimizer(name, np.zeros(3), 10, 0)
    told = 0.5 * opt.ask()
    cost = np.arange(len(told), dtype=float)
    opt.tell(told, cost, two_objectives(told, cost))
    np.testing.assert_array_equal(
        np.sort(opt.algorithm.pop.get("X"), axis=0), np.sort(told, axis=0)
    )


def test_tell_refuses_candidates_and_costs_that_do_not_fit():
    opt = make_optimizer("random", np.zeros(3), 10, 0)
    x = opt.ask()
    with pytest.raises(ValueError, match=r"x must have shape \(P, 3\), got \(10, 2\)"):
        opt.tell(x[:, :2], np.ones(10))
    with pytest.raises(ValueError, match=r"cost must have shape \(10,\), got \(9,\)"):
        opt.tell(x, np.ones(9))
    nsga2 = make_optimizer("nsga2", np.zeros(3), 10, 0)
    x = nsga2.ask()
    with pytest.raises(ValueError, match="nsga2 needs objectives of shape"):
        nsga2.tell(x, np.ones(len(x)))
    with pytest.raises(ValueError, match="one asked generation of 10 candidates, got 4"):
        nsga2.tell(x[:4], np.ones(4), np.ones((4, 2)))


def test_cmaes_stops_when_pycma_says_so_and_random_search_never_does():
    cmaes, random = (make_optimizer(n, np.zeros(4), 10, 0) for n in ("cmaes", "random"))
    assert not cmaes.stop() and not random.stop()
    for _ in range(100):  # the same population every generation: the mean stagnates
        for opt in (cmaes, random):
            opt.ask()
            opt.tell(np.full((10, 4), 0.25), np.arange(10.0))
        if cmaes.stop():
            break
    assert cmaes.stop() and "tolxstagnation" in cmaes.es.stop()
    assert not random.stop()


def test_search_ends_when_the_optimizer_stops(monkeypatch):
    monkeypatch.setattr(CMAES, "stop", lambda self: self.result.evaluations >= 30)
    result = run_search(config(budget=100), None, progress=False)
    assert result.status == "complete"
    assert result.state.generation == 3 and result.state.evaluations == 30
    assert result.summary["generations"] == 3


@pytest.mark.parametrize("name", ["cmaes", "ga", "nsga2"])
def test_optimizers_improve_on_the_hand_tuned_gains(name):
    result = run_search(config(optimizer=name, budget=100), None, progress=False)
    assert result.state.best_cost < result.summary["hand_tuned"]["metrics"]["cost"]


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_same_seed_same_result_other_seed_other_result(name):
    a, b = (run_search(config(optimizer=name, seed=4), None, progress=False) for _ in range(2))
    c = run_search(config(optimizer=name, seed=5), None, progress=False)
    assert history_without_time(a.state.history) == history_without_time(b.state.history)
    assert a.best_gains == b.best_gains
    assert history_without_time(a.state.history) != history_without_time(c.state.history)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_resume_ends_exactly_like_an_uninterrupted_run(tmp_path, name):
    cfg = config(optimizer=name, budget=80, scenarios=SCENARIOS)
    whole = run_search(cfg, tmp_path / "whole", progress=False)
    part = run_search(
        cfg, tmp_path / "part", progress=False, should_stop=lambda s: s.generation == 3
    )
    assert part.status == "interrupted" and part.state.generation == 3
    assert json.loads((tmp_path / "part" / "summary.json").read_text())["status"] == "interrupted"
    resumed = run_search(cfg, tmp_path / "part", resume=True, progress=False)
    assert resumed.status == "complete" and resumed.state.generation == 8
    assert resumed.best_gains == whole.best_gains
    assert history_without_time(resumed.state.history) == history_without_time(whole.state.history)
    assert read_history(tmp_path / "part" / "history.csv") == read_history(
        tmp_path / "whole" / "history.csv"
    )
    for name_ in ("best_gains.json", *(["pareto.csv"] if name == "nsga2" else [])):
        assert (tmp_path / "part" / name_).read_text() == (tmp_path / "whole" / name_).read_text()


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_resume_twice_from_the_data_only_checkpoint_ends_bit_identical(tmp_path, name):
    """Interrupted at generation 2 and again at 5, resumed each time from the checkpoint (the
    optimiser rebuilt by replaying its told log): the same history, best gains and front."""
    cfg = config(optimizer=name, budget=80)
    whole = run_search(cfg, tmp_path / "whole", progress=False)
    out = tmp_path / "part"
    for stop_at in (2, 5):
        part = run_search(
            cfg, out, resume=stop_at != 2, progress=False,
            should_stop=lambda s, n=stop_at: s.generation == n,
        )  # fmt: skip
        assert part.status == "interrupted" and part.state.generation == stop_at
        loaded = load_checkpoint(out, cfg)
        np.testing.assert_array_equal(loaded.best_x, part.state.best_x)
        assert (loaded.best_cost, loaded.evaluations) == (
            part.state.best_cost,
            part.state.evaluations,
        )
        np.testing.assert_array_equal(loaded.optimizer.ask(), part.state.optimizer.ask())
    resumed = run_search(cfg, out, resume=True, progress=False)
    assert resumed.status == "complete" and resumed.state.generation == 8
    assert resumed.best_gains == whole.best_gains
    assert history_without_time(resumed.state.history) == history_without_time(whole.state.history)
    if name == "nsga2":
        assert (out / "pareto.csv").read_text() == (tmp_path / "whole" / "pareto.csv").read_text()


def test_outputs_of_a_run(tmp_path):
    out = tmp_path / "run"
    args = ["tune", "--controller", "pid", "--optimizer", "nsga2", "--budget", "60",
            "--popsize", "12", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"best_gains.json", "history.csv", "summary.json", "convergence.png",
                     "pareto.csv", "pareto.png", CHECKPOINT}  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= {"settings", "best", "hand_tuned"}
    assert summary["settings"]["scenarios"] == list(SCENARIOS)
    assert summary["settings"]["torque_limit"] == 0.3
    assert summary["hand_tuned"]["gains"] == wmr_gym.PIDGains.paper().to_dict()
    for key in ("best", "hand_tuned"):
        assert set(summary[key]["metrics"]["scenarios"]) == set(SCENARIOS)
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert len(rows) == 5 and [int(r["evaluations"]) for r in rows][-1] <= 60
    assert all(float(r["best_cost"]) <= float(r["median_cost"]) for r in rows)
    pareto = np.loadtxt(out / "pareto.csv", delimiter=",", skiprows=1, ndmin=2)
    objectives = pareto[:, 9:11]
    assert len(non_dominated(objectives)) == len(objectives)
    cfg = config_from_args(build_parser().parse_args(args))
    assert load_checkpoint(out, cfg).generation == 5


def test_non_dominated_keeps_the_front_once():
    points = np.array([[1, 5], [2, 2], [3, 3], [5, 1], [2, 2], [1, 6]], dtype=float)
    assert non_dominated(points).tolist() == [0, 1, 3]


def test_best_gains_load_in_evaluate_and_gains_from_dict(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["tune", "--controller", "backstepping", "--scenario", "paper-offset",
               "--budget", "40", "--out", str(out), "--no-progress", "--json"])  # fmt: skip
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["timing"]["evaluations_this_run"] == 40
    gains_doc = json.loads((out / "best_gains.json").read_text())
    record = wmr_gym.BacksteppingGains.from_dict(gains_doc["gains"])
    assert record.to_dict() == doc["best"]["gains"]
    rc = main(["evaluate", "--controller", "backstepping", "--gains", str(out / "best_gains.json"),
               "--scenario", "paper-offset", "--torque-limit", "0.3", "--json"])  # fmt: skip
    assert rc == 0
    metrics = json.loads(capsys.readouterr().out)["metrics"]
    expected = doc["best"]["metrics"]["scenarios"]["paper-offset"]
    assert metrics == {k: v for k, v in expected.items() if k != "cost"}


def test_resume_with_other_settings_is_refused(tmp_path, capsys):
    out = str(tmp_path / "run")
    base = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--out", out,
            "--no-progress"]  # fmt: skip
    assert main([*base, "--budget", "20"]) == 0
    capsys.readouterr()
    assert main([*base, "--budget", "30", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "budget" in err


# --- bad input -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--controller", "lqr"], "invalid choice: 'lqr'"),
        (["--controller", "pid", "--optimizer", "pso"], "invalid choice: 'pso'"),
        (["--controller", "pid", "--scenario", "moon"], "invalid choice: 'moon'"),
        (["--controller", "pid", "--freeze", "k1,kx"], "unknown pid gain(s) kx"),
        (["--controller", "pid", "--budget", "9"], "below one generation"),
        (["--controller", "pid", "--popsize", "30", "--budget", "29"], "below one generation"),
        (["--controller", "pid", "--torque-limit", "0"], "--torque-limit must be finite and > 0"),
        (
            ["--controller", "pid", "--torque-limit", "-0.3"],
            "--torque-limit must be finite and > 0",
        ),
        (["--controller", "pid", "--start", "START"], "missing pid gain(s)"),
        (["--controller", "pid", "--resume"], "no checkpoint"),
    ],
)
def test_bad_input_is_one_line_status_2_and_writes_nothing(tmp_path, capsys, args, fragment):
    (tmp_path / "start.json").write_text('{"controller": "pid", "gains": {"k1": 1.0}}')
    out = tmp_path / "out"
    args = [str(tmp_path / "start.json") if a == "START" else a for a in args]
    assert main(["tune", *args, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and fragment in captured.err
    assert not out.exists()


def test_malformed_start_file_from_the_command_line(tmp_path):
    (tmp_path / "start.json").write_text("{not json")
    proc = run_cli("tune", "--controller", "backstepping", "--start", "start.json", "--out", "o",
                   cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stdout == "" and proc.stderr.count("\n") == 1
    assert "start.json" in proc.stderr and "not valid JSON" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["start.json"]


# --- interrupt -----------------------------------------------------------------------------------


def test_sigint_writes_checkpoint_and_best_so_far_and_exits_130(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tune", "tune", "--controller", "backstepping",
         "--scenario", "paper-origin", "--budget", "20000", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not (out / CHECKPOINT).exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "--resume" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    args = ["tune", "--controller", "backstepping", "--scenario", "paper-origin", "--budget",
            "20000", "--out", str(out)]  # fmt: skip
    state = load_checkpoint(out, config_from_args(build_parser().parse_args(args)))
    assert 1 <= state.generation < 2000 and state.generation == summary["generations"]
    for name in ("best_gains.json", "history.csv", "convergence.png"):
        assert (out / name).exists()
    assert len(read_history(out / "history.csv")) == state.generation


# --- reproduce -----------------------------------------------------------------------------------


def test_reproduce_report_text_follows_the_gains_and_the_run():
    gains = wmr_gym.BacksteppingGains(k3=30.0, k5=80.0)
    case = reproduce.Case("paper-origin", "backstepping", "test", gains, 1e-3)
    traj = wmr_gym.simulate("paper-origin", "backstepping", gains)
    text = reproduce.backstepping_origin(case, traj)
    # robot at the origin facing +x, the line at 45 deg and 1.4 m/s: omega_c(0) = K3 v_r sin(e3)
    assert f"asks for {30.0 * 1.4 * np.sin(np.pi / 4):.1f} rad/s at once" in text
    assert "faces 45 deg away from the line" in text
    assert "K5 = 80 1/s" in text and "yaw loop (K5 = 80)" in text
    assert f"The peak torque is {traj.metrics['peak_torque']:.3g} N m, above" in text


# --- optimiser comparison -----------------------------------------------------------------------


def test_bench_optimizers_writes_its_table(tmp_path, capsys):
    out = tmp_path / "cmp.md"
    rc = main(["bench-optimizers", "--controller", "backstepping", "--seeds", "2", "--budget", "20",
               "--scenario", "paper-origin", "--out", str(out)])  # fmt: skip
    assert rc == 0
    text = out.read_text()
    for name in ("cmaes", "ga", "random", "median best cost"):
        assert name in text


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["backstepping", "pid"])
def test_cmaes_and_ga_beat_random_at_equal_budget(controller):
    def median(name):
        costs = [
            run_search(config(controller, name, budget=300, popsize=20, seed=s,
                              scenarios=SCENARIOS), None, progress=False).state.best_cost
            for s in range(3)
        ]  # fmt: skip
        return np.median(costs)

    floor = median("random")
    assert median("cmaes") < floor
    assert median("ga") < floor
